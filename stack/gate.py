"""The lockstep and realtime tick rules as a pure buffer, shared by both runtimes."""

from __future__ import annotations

import time
from typing import Any

from schemas.base import Message
from stack.keys import natural
from stack.node import Input


class TickGate:
    """Holds arrived inputs and says when tick k may step.

    Tick k needs, for every waited input, its message(s) of tick k - delay; for
    k - delay < 0 there is none to wait for and the node gets None (or []).
    """

    def __init__(self, inputs: list[Input]) -> None:
        self.inputs = {inp.name: inp for inp in inputs}
        self._by_tick: dict[str, dict[int, dict[str, Message]]] = {n: {} for n in self.inputs}
        self._latest: dict[str, dict[str, tuple[float, Message]]] = {n: {} for n in self.inputs}
        self.floor = 0  # ticks below this were consumed; late copies are dropped

    def offer(self, name: str, key: str, msg: Message) -> bool:
        """Store a message; True if it is one a realtime trigger should react to."""
        inp = self.inputs[name]
        self._latest[name][key] = (time.monotonic(), msg)
        tick = getattr(msg, "tick", None)
        if inp.waited and tick is not None and tick + inp.delay >= self.floor:
            self._by_tick[name].setdefault(tick, {})[key] = msg
        return inp.trigger

    def missing(self, k: int) -> list[str]:
        out = []
        for name, inp in self.inputs.items():
            want = k - inp.delay
            if not inp.waited or want < 0:
                continue
            if len(self._by_tick[name].get(want, {})) < inp.count:
                out.append(name)
        return out

    def ready(self, k: int) -> bool:
        return not self.missing(k)

    def take(self, k: int) -> dict[str, Any]:
        """Inputs of tick k, removing what no later tick needs."""
        out: dict[str, Any] = {}
        for name, inp in self.inputs.items():
            if not inp.waited:
                out[name] = self._latest_value(inp)
                continue
            got = self._by_tick[name].pop(k - inp.delay, {})
            out[name] = _shape(inp, got)
            for old in [t for t in self._by_tick[name] if t < k - inp.delay]:
                del self._by_tick[name][old]
        self.floor = k + 1
        return out

    def latest(self) -> dict[str, Any]:
        """Realtime view: the newest of every input, None where missing or too old."""
        return {name: self._latest_value(inp) for name, inp in self.inputs.items()}

    def _latest_value(self, inp: Input) -> Any:
        now = time.monotonic()
        fresh = {
            key: msg
            for key, (arrived, msg) in self._latest[inp.name].items()
            if inp.max_age is None or now - arrived <= inp.max_age
        }
        return _shape(inp, fresh)


def _shape(inp: Input, got: dict[str, Message]) -> Any:
    if inp.count == 1:
        return next(iter(got.values()), None)
    return [got[key] for key in sorted(got, key=natural)]
