"""Every node of a compose file in one process, no Zenoh: the reference a distributed run must equal.

Delivery is by the same key patterns and the same TickGate, so each node sees exactly
the inputs it would see on Zenoh; only the transport is gone.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas.base import Message
from schemas.messages import Event
from stack import keys
from stack.compose import Compose, build_node, finishers, owned_keys
from stack.dataflow import Topic, foreign_entry, refused_event
from stack.gate import TickGate
from stack.node import Node, Outputs, SeqStamper, forged, make_event, output_keys, routed


class InprocessError(RuntimeError):
    """No node can step: a wiring mistake (an input nobody publishes)."""


@dataclass
class _Slot:
    node: Node
    gate: TickGate
    patterns: list[tuple[str, str]]  # (input name, relative key pattern)
    out_keys: dict[str, str]  # output name -> relative key (stack.node.output_keys)
    tick: int = 0


@dataclass
class InprocessResult:
    ok: bool
    ticks: int
    events: list[Event] = field(default_factory=list)
    finished: Event | None = None


class Bus:
    """Zenoh's routing without Zenoh: a node's outputs reach the inputs whose patterns match and
    every telemetry watcher; other keys (events, run/start) reach the watchers that name them."""

    def __init__(
        self,
        slots: list[_Slot],
        finishers: set[str] | None = None,
        owned: dict[str, dict[str, Topic] | None] | None = None,
    ) -> None:
        self.slots = slots
        self.finishers = finishers
        self.owned = owned
        self.telemetry_watchers = [s.node for s in slots if s.node.watches_telemetry]
        self.stamp = SeqStamper()
        self.events: list[Event] = []
        self.finished: Event | None = None
        # a key's matching inputs and watchers, matched once: pattern matching per message was
        # the largest cost of an in-process run
        self._routes: dict[str, tuple[list[tuple[TickGate, str]], list[Node]]] = {}

    def _route(self, rel: str) -> tuple[list[tuple[TickGate, str]], list[Node]]:
        route = self._routes.get(rel)
        if route is None:
            inputs = [(s.gate, name) for s in self.slots for name, pattern in s.patterns if keys.matches(pattern, rel)]
            watchers = [s.node for s in self.slots if any(keys.matches(p, rel) for p in s.node.watch)]
            route = self._routes[rel] = (inputs, watchers)
        return route

    def deliver(self, rel: str, msg: Message, output: bool = False) -> None:
        inputs, watchers = self._route(rel)
        for gate, name in inputs:
            if forged(gate.inputs[name], rel, msg) is None:  # never in a run of honest nodes; kept for parity
                gate.offer(name, rel, msg)
        seq = self.stamp(rel)
        for node in (self.telemetry_watchers + watchers) if output else watchers:
            node.on_message(rel, msg, seq)

    def publish(self, slot: _Slot, outputs: Outputs) -> None:
        mine = self.owned.get(slot.node.ctx.node_id) if self.owned is not None else None
        for rel, msg in routed(slot.out_keys, outputs):
            # as the runner does with a telemetry batch: an entry not the node's own is not recorded
            self.deliver(rel, msg, output=foreign_entry(mine, rel, msg) is None)

    def emitter(self, node_id: str) -> Callable[..., None]:
        def emit(kind: str, text: str = "", level: str = "info", tick: int | None = None, **data: Any) -> None:
            event = make_event(node_id, kind, text, level, tick, **data)
            self.events.append(event)
            if refused_event(node_id, node_id, kind, self.finishers) is not None:
                return  # as the runner refuses it to the recorder: a finish from a node not the mission's owner
            if kind == "run.finished" and self.finished is None:
                self.finished = event
            self.deliver(f"{keys.EVENTS}/{node_id}", event)

        return emit


def run(compose: Compose, run_dir: Path, progress: Callable[[int], None] | None = None) -> InprocessResult:
    if compose.mode != "lockstep":
        raise InprocessError("in-process runs are lockstep only; use --set mode=lockstep")
    slots = []
    for service, index, _ in compose.node_ids():
        node = build_node(compose, service, index, run_dir)
        patterns = [(inp.name, inp.key.format(i=index)) for inp in node.inputs]
        out_keys = output_keys(node)
        slots.append(_Slot(node, TickGate(node.inputs), patterns, out_keys))
    bus = Bus(slots, finishers(compose), owned_keys(compose))
    for slot in slots:
        slot.node.emit = bus.emitter(slot.node.ctx.node_id)
    steppers = [s for s in slots if s.node.inputs or s.node.outputs]
    ticks = 0
    try:
        for slot in slots:  # the lifecycle in the distributed run's order (stack.worker, stack.runner)
            slot.node.configure()
        bus.deliver(keys.RUN_START, compose.run_info(run_dir))
        for slot in steppers:
            slot.node.activate()
        while bus.finished is None:
            stepped = False
            for slot in steppers:
                while bus.finished is None and slot.gate.ready(slot.tick):
                    bus.publish(slot, slot.node.step(slot.tick, slot.gate.take(slot.tick)))
                    slot.tick += slot.node.ctx.period
                    stepped = True
            if not stepped:
                stuck = {s.node.ctx.node_id: s.gate.missing(s.tick) for s in steppers}
                raise InprocessError(f"no node can step; waiting for {stuck}")
            low = min(s.tick for s in steppers)
            if progress is not None and low > ticks:
                progress(low)
            ticks = low
    finally:
        for slot in slots:
            slot.node.deactivate()
            slot.node.close()
    ok = bool(bus.finished.data.get("ok", True)) and not any(e.level == "critical" for e in bus.events)
    return InprocessResult(ok=ok, ticks=ticks, events=bus.events, finished=bus.finished)
