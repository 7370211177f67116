"""A node's receive path: one subscriber whose samples wait in Zenoh's own queue until the node
takes them, in arrival order, on its loop's thread (or, for a loop that keeps a clock, on one
thread of ours).

With a Python callback, Zenoh's receive threads take the GIL for every sample, decode it and
compete with the node's loop for the interpreter, and each sample costs a second thread's wake-up
to reach the loop; here Zenoh only queues it (docs/runtime.md, One receive path).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

log = logging.getLogger("holostep.inbox")

# Samples queued before Zenoh's receive thread waits for ours: a tick's inputs are a handful, and
# waiting is the same backpressure a slow callback put on it.
DEPTH = 4096
ALARM_S = 0.05  # how late a wait ends past its time: Zenoh's recv has no timeout, so a wake-up ends it
BATCH = 64  # samples one take hands over at most: a flood must not keep the loop from its tick
JOIN_S = 2.0

Handle = Callable[[zenoh.Sample], None]


class Inbox:
    """`take` on the loop's thread, or `pump` on a thread of its own; `wake` is a key only this
    session hears (a local put), which ends a wait whose time is up."""

    def __init__(self, session: zenoh.Session, key: str, wake: str | None = None) -> None:
        self._session = session
        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(DEPTH))
        self._queue = self._sub.handler  # read apart from the subscriber, which undeclare borrows
        self._wake = wake
        self._deadline: float | None = None  # the loop's wait ends about then
        self._asked = False  # a wake-up asked for before the wait began: the wait ends at once
        self._closed = threading.Event()
        self._threads: list[threading.Thread] = []
        self._pumped = False
        if wake is not None:
            self._start(self._ring, "inbox-alarm")

    def _start(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    # ---- on the loop's thread ---------------------------------------------------------
    def take(self, handle: Handle, until: float) -> int:
        """Hand `handle` the next sample, waiting for it until about `until` (monotonic), then those
        already queued behind it, up to BATCH; how many it handled (0: the time was up)."""
        self._deadline = 0.0 if self._asked else until
        try:
            sample = self._queue.recv()
        except zenoh.ZError:
            return 0  # closed
        finally:
            self._deadline = None
            self._asked = False  # the caller looks at why it was woken as soon as this returns
        handled = 0
        for n in range(BATCH):
            if str(sample.key_expr) != self._wake:
                _handle(handle, sample)
                handled += 1
            if n + 1 == BATCH or (sample := self._queue.try_recv()) is None:
                break
        return handled

    def wake_soon(self) -> None:
        """End the loop's wait (a stop, the run's start), or the next one if none is under way: safe
        from a signal handler, which runs inside recv."""
        self._asked = True
        self._deadline = 0.0

    def _ring(self) -> None:
        while not self._closed.wait(ALARM_S):
            deadline = self._deadline
            if deadline is not None and time.monotonic() >= deadline:
                self._deadline = None
                try:
                    self._session.put(self._wake, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
                except zenoh.ZError:
                    return  # the session is closing

    # ---- on a thread of its own -------------------------------------------------------
    def pump(self, handle: Handle, name: str) -> None:
        """Hand every sample to `handle` as it comes, on a thread of ours: for a loop that keeps a
        clock (the plant in realtime), which must not wait on its inputs."""
        self._pumped = True
        self._start(lambda: self._drain(handle), name)

    def _drain(self, handle: Handle | None) -> None:
        while True:
            try:
                sample = self._queue.recv()
            except zenoh.ZError:
                return  # undeclared: the channel is closed and empty
            if handle is not None:
                _handle(handle, sample)

    def undeclare(self) -> None:
        """Zenoh's receive thread may be waiting for room in a full queue (a flood the loop no
        longer takes), and undeclaring waits for it: what is left is read and dropped meanwhile."""
        self._closed.set()
        if not self._pumped:
            self._start(lambda: self._drain(None), "inbox-drain")
        self._sub.undeclare()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(JOIN_S)


def _handle(handle: Handle, sample: zenoh.Sample) -> None:
    try:
        handle(sample)
    except Exception:  # one bad sample must not end the node's hearing; the handler rejects bad input
        log.exception("handling %s", sample.key_expr)
