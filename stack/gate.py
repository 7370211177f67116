"""The lockstep and realtime tick rules as a pure buffer, shared by both runtimes."""

from __future__ import annotations

import time
from typing import Any

from schemas.base import Message
from stack.keys import natural
from stack.node import Input


class TickGate:
    """Holds arrived inputs and says when tick k may step.

    Tick k needs, for every waited input, its message(s) of tick k - delay, or for a producer that
    steps every `period` ticks its newest step at or before it (`wants`); for k - delay < 0 there is
    none to wait for and the node gets None (or []).
    """

    def __init__(self, inputs: list[Input], lockstep: bool = True) -> None:
        self.inputs = {inp.name: inp for inp in inputs}
        self.lockstep = lockstep  # realtime keeps only the latest: nothing is ever taken by tick
        self._by_tick: dict[str, dict[int, dict[str, Message]]] = {n: {} for n in self.inputs}
        self._latest: dict[str, dict[str, tuple[float, Message]]] = {n: {} for n in self.inputs}
        self.floor = 0  # ticks below this were consumed; late copies are dropped
        self.trigger_tick: int | None = None  # realtime: the tick of the newest trigger

    def offer(self, name: str, key: str, msg: Message) -> bool:
        """Store a message; True if a realtime trigger should react to it: a trigger input's
        message, and for a fan-in the one that completes its set for that tick."""
        inp = self.inputs[name]
        latest = self._latest[name]
        latest[key] = (time.monotonic(), msg)
        tick = getattr(msg, "tick", None)
        if self.lockstep and inp.waited and tick is not None and tick + inp.delay + inp.period > self.floor:
            self._by_tick[name].setdefault(tick, {})[key] = msg
        fires = inp.trigger and (
            inp.count == 1
            or (len(latest) >= inp.count and all(getattr(m, "tick", None) == tick for _, m in latest.values()))
        )
        if fires:
            self.trigger_tick = tick
        return fires

    @staticmethod
    def wants(inp: Input, k: int) -> int:
        """The producer's tick that tick k reads: k - delay, down to the producer's last step."""
        t = k - inp.delay
        return t - t % inp.period if t >= 0 else t

    def missing(self, k: int) -> list[str]:
        out = []
        for name, inp in self.inputs.items():
            want = self.wants(inp, k)
            if not inp.waited or want < 0:
                continue
            if len(self._by_tick[name].get(want, {})) < inp.count:
                out.append(name)
        return out

    def ready(self, k: int) -> bool:
        return not self.missing(k)

    def take(self, k: int) -> dict[str, Any]:
        """Inputs of tick k, removing what no later tick needs: a message of tick t serves the ticks
        from t + delay to t + delay + period - 1."""
        out: dict[str, Any] = {}
        for name, inp in self.inputs.items():
            if not inp.waited:
                out[name] = self._latest_value(inp)
                continue
            held = self._by_tick[name]
            out[name] = _shape(inp, held.get(self.wants(inp, k), {}))
            for old in [t for t in held if t + inp.delay + inp.period <= k + 1]:
                del held[old]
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
    """One message or None; for a fan-in the full list in index order, or None while incomplete
    (unless the input takes a partial set: the plant zeroes only the wheels that went stale)."""
    if inp.count == 1:
        return next(iter(got.values()), None)
    if len(got) < inp.count and not inp.partial:
        return None
    return [got[key] for key in sorted(got, key=natural)]
