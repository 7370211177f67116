"""A node's receive path: one subscriber whose samples wait in Zenoh's own queue and are handled, in
arrival order, by one thread of ours.

With a Python callback, Zenoh's receive threads take the GIL for every sample, decode it and
compete with the node's loop for the interpreter; here they only queue the sample, and the node's
inputs reach it in the order they came (docs/runtime.md, One receive path).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import zenoh

log = logging.getLogger("holostep.inbox")

# Samples queued before Zenoh's receive thread waits for ours: a tick's inputs are a handful, and
# waiting is the same backpressure a slow callback put on it.
DEPTH = 4096
JOIN_S = 2.0


class Inbox:
    def __init__(self, session: zenoh.Session, key: str, handle: Callable[[zenoh.Sample], None], name: str) -> None:
        self.key = key
        self._handle = handle
        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(DEPTH))
        self._queue = self._sub.handler  # read apart from the subscriber, which undeclare borrows
        self._thread = threading.Thread(target=self._pump, name=name, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while True:
            try:
                sample = self._queue.recv()
            except zenoh.ZError:
                return  # undeclared: the channel is closed and empty
            try:
                self._handle(sample)
            except Exception:  # one bad sample must not end the node's hearing; the handler rejects bad input
                log.exception("handling %s", sample.key_expr)

    def undeclare(self) -> None:
        self._sub.undeclare()
        if self._thread is not threading.current_thread():
            self._thread.join(JOIN_S)
