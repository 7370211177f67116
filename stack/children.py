"""Child processes that cannot outlive the process that started them, however it dies."""

from __future__ import annotations

import ctypes
import os
import signal

PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL("libc.so.6", use_errno=True)  # loaded here: a preexec_fn must not dlopen in a forked child


def die_with_parent() -> None:
    """SIGTERM when the parent dies, even by SIGKILL: a `preexec_fn`, and again after a change of
    user, which clears it (prctl(2))."""
    _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def start_child() -> None:
    """A worker's `preexec_fn`: it dies with the launcher, and it starts on the default scheduler
    whatever the launcher's (`router.priority`), so that its start-up does not run at the router's
    FIFO priority; the worker then takes its own (stack.realtime)."""
    die_with_parent()
    if os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def worker_env() -> dict[str, str]:
    """A worker's environment: this one, with the project (the launcher's cwd) first on PYTHONPATH,
    since compose files name modules of the project they live in."""
    path = os.pathsep.join(filter(None, [os.getcwd(), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path}
