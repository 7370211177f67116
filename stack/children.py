"""Child processes that cannot outlive the process that started them, however it dies."""

from __future__ import annotations

import ctypes
import signal

PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL("libc.so.6", use_errno=True)  # loaded here: a preexec_fn must not dlopen in a forked child


def die_with_parent() -> None:
    """SIGTERM when the parent dies, even by SIGKILL: a `preexec_fn`, and again after a change of
    user, which clears it (prctl(2))."""
    _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
