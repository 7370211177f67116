"""Realtime scheduling (SCHED_FIFO) for a process of the run: `services.X.priority`, `router.priority`.

A node on a realtime loop's critical path must answer within a control period; under a loaded
desktop scheduler a Python process can sleep for hundreds of milliseconds (measured here: a 580 ms
worst case of the hardware bridge at 200 Hz on two shared cores, 55 ms with SCHED_FIFO; what it buys
the default loop is in docs/performance.md). Such a node sleeps in waits most of the time, so a FIFO
priority costs the rest of the machine little, and the kernel's RT throttling
(sched_rt_runtime_us) bounds the damage of a bug.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("holostep.realtime")


def raise_priority(priority: int | None) -> None:
    """SCHED_FIFO at `priority` for the calling thread and every thread it starts later (the Zenoh
    runtime, a CAN notifier, heartbeat timers): called before a process opens its session or builds
    its node, and before it drops to its own user, which may not raise it."""
    if priority is None:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        log.warning("realtime priority %d refused (%s): running with the default scheduler", priority, exc)


def set_priority(priority: int | None) -> None:
    """A worker's own policy: FIFO at `priority`, or with None no realtime policy. One inherited from
    a FIFO launcher (router.priority) is dropped, since a recorder at the router's priority would
    preempt the drives; a policy someone chose below the default (`chrt -b`, `-i`) is theirs."""
    if priority is not None:
        raise_priority(priority)
    elif os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError as exc:
            log.warning("could not leave the inherited realtime policy (%s)", exc)
