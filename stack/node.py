"""What a service is: declared inputs and outputs and a `step` per tick.

The same Node runs in its own process on Zenoh (stack.runner) and beside the others
in one process (stack.inprocess); only the delivery differs, so the two runs agree
bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, Field

from schemas.base import Message
from schemas.messages import Event
from stack.dataflow import OPERATOR, Dataflow, Topic, origin_claim

Outputs = dict[str, Message]
EmitEvent = Callable[..., None]


class NodeStartError(RuntimeError):
    """A node that cannot start for a reason its operator can act on (a device that refuses a setting,
    a bus that is not there): the worker reports it in one line, without a traceback, and exits 1."""


@dataclass(frozen=True)
class Input:
    """An input key. `key` is relative to the namespace; `{i}` is the replica index.

    lockstep: tick k waits for this input's message of tick k - delay (count of them
    for a wildcard fan-in); `waited=False` inputs are side channels (e-stop, operator
    commands) that are used as latest and never waited for.
    realtime: the node steps when a `trigger` input arrives; an input older than
    `max_age` seconds counts as missing (None); a fan-in is None until complete, unless it
    is `partial`, when it is the list of the fresh ones.
    `operator=True`: a person's tool (`holostep estop`), not a node, puts it.
    """

    name: str
    type: type[Message]
    key: str
    delay: int = 0
    count: int = 1
    trigger: bool = False
    waited: bool = True
    max_age: float | None = None
    partial: bool = False
    operator: bool = False  # put by a person's tool (e-stop, resume), never by a node: --secure's operator user
    template: str | None = None  # the producer's key with its {i}, where `origin` is checked against it
    origin: str | None = None  # the message field that must equal the {i} of the key it arrived on
    producer: str | None = None  # the producing role, from the declared dataflow
    period: int = 1  # lockstep: the producer steps every this many ticks (set by the runtime, stack.compose)

    @classmethod
    def of(cls, flow: Dataflow, topic: Topic, consumer: str, name: str, **runtime: Any) -> Input:
        """The input of a declared edge: key, type, delay and whether a person puts it come from the
        declaration; `runtime` takes what only the running node knows (trigger, count, max_age, ...)."""
        use = flow.use(topic, consumer)
        operator = topic.producer == OPERATOR
        origin = {"template": topic.key, "origin": topic.origin} if topic.origin else {}
        return cls(
            name,
            topic.type,
            topic.pattern,
            delay=use.delay,
            waited=not use.latest,
            operator=operator,
            producer=topic.producer,
            **origin,
            **runtime,
        )


@dataclass(frozen=True)
class Output:
    """An output key, relative to the namespace; `{i}` is the replica index."""

    name: str
    type: type[Message]
    key: str

    @classmethod
    def of(cls, topic: Topic, name: str) -> Output:
        return cls(name, topic.type, topic.key)


@dataclass(frozen=True)
class NodeContext:
    """A node's own slice of the process set: its validated settings and the run's facts it acts on.
    Never the whole compose file: what a node may depend on is listed here (stack.compose.build_node)."""

    service: str
    index: int
    replicas: int
    settings: BaseModel
    run_dir: Path
    mode: str = "lockstep"
    control_hz: float = 200.0
    physics_hz: float = 1000.0
    seed: int = 0
    vehicle: str | None = None  # the vehicle file, resolved; its model is the robot's (services.vehicle)
    scene: Mapping[str, Any] = field(default_factory=dict)  # opaque here, validated by the robot's Scene
    restarted: frozenset[str] = frozenset()  # services the launcher restarts when they fail
    period: int = 1  # control ticks between this node's steps (stack.gate, Multi-rate in docs/runtime.md)

    @property
    def node_id(self) -> str:
        return self.service if self.replicas == 1 else f"{self.service}.{self.index}"

    @property
    def dt(self) -> float:
        """The control period, s."""
        return 1.0 / self.control_hz

    @property
    def step_dt(self) -> float:
        """The time between this node's steps, s: what a node that integrates or filters steps by."""
        return self.dt * self.period

    def seconds(self, periods: float) -> float:
        return periods / self.control_hz


# One name for every node's realtime deadman, in control periods, so that it reads the same in each file.
MaxAgePeriods = Annotated[
    float, Field(gt=0, description="realtime deadman: an input older than this many control periods counts as missing")
]


class Node:
    """Base of every service. Subclasses set `inputs`/`outputs` and implement `step`."""

    inputs: list[Input]
    outputs: list[Output]
    watch: tuple[str, ...] = ()  # key patterns to observe as they come: events, operator keys
    watches_telemetry: bool = False  # also observe every node's outputs (on Zenoh: in batches)
    watches_liveliness: bool = False  # get on_liveliness for every node of the run
    writes: tuple[Path, ...] = ()  # files it writes once running: handed to its OS user (stack.privileges)

    def __init__(self, ctx: NodeContext) -> None:
        self.ctx = ctx
        self.emit: EmitEvent = lambda *a, **k: None  # bound by the runtime
        self.inputs = []
        self.outputs = []

    # Lifecycle, in ros2_control's SystemInterface order, driven by the runtime (stack.worker and
    # stack.runner, or stack.inprocess): configure before the node is declared ready, activate once
    # the run has started and just before the first step, deactivate after the last; then close.
    def configure(self) -> None:
        """Acquire and check what the node drives (a plant's world or bus); a NodeStartError refuses the start."""

    def activate(self) -> None:
        """Start acting: a plant enables its drives only now, when steps follow at once."""

    def deactivate(self) -> None:
        """Stop acting safely; also called for a node configured but never activated."""

    def step(self, tick: int, inputs: dict[str, Any]) -> Outputs:
        raise NotImplementedError

    def on_fault(self, tick: int, reason: str) -> Outputs:
        """The safe action when an input is missing past its timeout; default: publish nothing."""
        return {}

    def on_message(self, key: str, msg: Message, seq: int | None, wall: float | None = None) -> None:
        """Called for every message on `watch` keys and, if `watches_telemetry`, every output of every
        node, with the publisher's per-key sequence number and, where the transport stamps it, the
        publisher's wall clock at the put (s since the epoch)."""

    def on_liveliness(self, node_id: str, alive: bool) -> None:
        """A node's liveliness token appeared or vanished (crash, hang past the lease, shutdown)."""

    def close(self) -> None:
        """Release resources; called once on shutdown, in lockstep after the last step."""


@dataclass(frozen=True)
class EventBudget:
    """An event for each of the first `in_full` times something happens, then for one in `every`:
    a flood of bad input (a rogue, a broken peer) must not become a flood of events about it."""

    in_full: int
    every: int = 100

    def allows(self, n: int) -> bool:
        return n <= self.in_full or n % self.every == 0


def make_event(
    source: str, kind: str, text: str = "", level: str = "info", tick: int | None = None, **data: Any
) -> Event:
    """What `Node.emit` sends, built the same way by both runtimes."""
    return Event(source=source, kind=kind, level=level, text=text, wall_time=time.time(), tick=tick, data=data)


def forged(inp: Input, key: str, msg: Message) -> str | None:
    """Why a message's claim about its producer disagrees with the key it came on (relative), or None.

    Drive 6 may put on wheel/6/command only; what it says inside (wheel=3) must agree, or a
    compromised drive could command another wheel while the ACL lets its put through."""
    return None if inp.template is None else origin_claim(inp.template, inp.origin, key, msg)


def output_keys(node: Node) -> dict[str, str]:
    """Each output's relative key, its `{i}` filled with the node's replica index."""
    return {out.name: out.key.replace("{i}", str(node.ctx.index)) for out in node.outputs}


def routed(out_keys: dict[str, str], outputs: Outputs) -> Iterator[tuple[str, Message]]:
    """(relative key, message) for each message a step returned."""
    for name, msg in outputs.items():
        yield out_keys[name], msg


class SeqStamper:
    """Per-key sequence numbers in the attachment, so a recorder can count gaps."""

    def __init__(self) -> None:
        self._next: dict[str, int] = {}

    def __call__(self, key: str) -> int:
        n = self._next.get(key, 0)
        self._next[key] = n + 1
        return n


@dataclass
class Stats:
    steps: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)  # accepted inputs per key: who really got what
    faults: int = 0
    resent: int = 0  # lockstep: times the last tick's outputs were put again (stack.runner._resend)
    missed: int = 0  # realtime, clocked (the plant): periods whose step started past its deadline
    skipped: int = 0  # realtime, triggered: triggers that came while a step ran, never stepped on
