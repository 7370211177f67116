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
