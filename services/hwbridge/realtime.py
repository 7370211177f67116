"""Realtime scheduling for the processes on the bus.

A SYNC master and a drive must answer within a few milliseconds; under a loaded
desktop scheduler a Python process can sleep for hundreds (measured here: a 580 ms
worst case at 200 Hz on two shared cores, 55 ms with SCHED_FIFO). Both sleep in I/O
waits nearly all the time, so a FIFO priority costs the rest of the machine little,
and the kernel's RT throttling (sched_rt_runtime_us) bounds the damage of a bug.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("holostep.hwbridge")


def raise_priority(priority: int | None) -> None:
    """SCHED_FIFO at `priority` for the calling thread and every thread it starts later (the CAN
    notifier, heartbeat timers, the Zenoh runtime): call it first in build()."""
    if priority is None:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.warning("realtime priority %d refused (%s): running with the default scheduler", priority, exc)
