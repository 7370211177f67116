"""A process set's dataflow, declared once: every key's message type, producer, consumers, period and delay.

The declarations name roles, not services: a compose file maps its services onto roles (each
service module says which one it plays, `ROLE`), so the same flow covers the sim and the hardware
bridge in the plant's place. Nodes build their `Input`s and `Output`s from these declarations, and
`holostep graph` draws the process set from them without starting anything; a consumer whose
producer is missing is a compose error before a process starts. Anchors: dora's dataflow YAML,
Drake's `DiagramBuilder.Connect`. The stack knows nothing of what the keys carry.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from schemas.base import Message
from stack import keys

OPERATOR = "operator"  # a person's tool (holostep estop, resume), always there to produce


@dataclass(frozen=True)
class Topic:
    """One key. `{i}` in the key is the producer's replica index."""

    key: str
    type: type[Message]
    producer: str  # role
    period: int | None = 1  # control ticks between messages; None: whenever a person sends one
    origin: str | None = None  # a message field naming its producer's replica: it must equal the key's {i}
    about: str = ""

    @property
    def pattern(self) -> str:
        """The key a consumer subscribes to: every replica's, for a per-replica key."""
        return self.key.replace("{i}", "*")


@dataclass(frozen=True)
class Use:
    """A consumer of a topic. `delay` is in ticks: lockstep's tick k reads the message of tick k - delay.
    A `latest` use is a side channel (an e-stop, a status): the newest message, never waited for."""

    topic: Topic
    consumer: str  # role
    delay: int = 0
    latest: bool = False


@dataclass(frozen=True)
class Dataflow:
    topics: tuple[Topic, ...]
    uses: tuple[Use, ...]
    watchers: tuple[str, ...] = ()  # roles that see every node's outputs as telemetry instead of edges
    finisher: str | None = None  # the role whose run.finished event ends a run: the mission's owner
    every_tick: tuple[str, ...] = ()  # roles that must step every control tick (period 1)

    def __post_init__(self) -> None:
        keys = [t.key for t in self.topics]
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        if dupes:
            raise ValueError(f"dataflow declares {', '.join(dupes)} more than once")
        stray = [u.topic.key for u in self.uses if u.topic not in self.topics]
        if stray:
            raise ValueError(f"dataflow uses undeclared topics: {', '.join(stray)}")

    def use(self, topic: Topic, consumer: str) -> Use:
        """The declared use of `topic` by `consumer`; a node reading an undeclared edge is a bug."""
        for u in self.uses:
            if u.topic == topic and u.consumer == consumer:
                return u
        raise KeyError(f"{consumer} does not consume {topic.key} in the declared dataflow")

    def roles(self) -> set[str]:
        named = {self.finisher} if self.finisher else set()
        return {t.producer for t in self.topics} | {u.consumer for u in self.uses} | set(self.watchers) | named


@dataclass(frozen=True)
class Node:
    id: str
    service: str
    role: str | None  # None: a module outside the declared flow (a test's toy node)


@dataclass(frozen=True)
class Edge:
    source: str  # node id
    target: str
    key: str
    type: str
    period: int | None
    delay: int
    latest: bool


@dataclass(frozen=True)
class Graph:
    nodes: list[Node]
    edges: list[Edge]
    missing: list[str]  # one line per consumed topic that no service of the set produces

    def as_json(self) -> dict[str, Any]:
        return {
            "nodes": [vars(n) for n in self.nodes],
            "edges": [vars(e) for e in self.edges],
            "missing": list(self.missing),
        }


def refused_event(node: str, source: str, kind: str, finishers: set[str] | None) -> str | None:
    """Why an event that came on event/<node> must not count, or None: its source must be the node
    whose key it came on, and only the mission's owner may end the run (None: no owner declared)."""
    if source != node:
        return f"an event from {source!r} on {node}'s key"
    if kind == "run.finished" and finishers is not None and node not in finishers:
        return f"run.finished from {node}: only {', '.join(sorted(finishers)) or 'no node'} ends the run"
    return None


def owned_keys(flow: Dataflow, services: dict[str, tuple[str | None, int]]) -> dict[str, dict[str, Topic] | None]:
    """Each node's own keys (its `{i}` filled) and their topics: all its telemetry may carry.
    None for a node outside the declared flow (a test's toy node), whose entries go unchecked."""
    owned: dict[str, dict[str, Topic] | None] = {}
    for name, (role, replicas) in services.items():
        for i in range(replicas):
            node_id = name if replicas == 1 else f"{name}.{i}"
            mine = {t.key.replace("{i}", str(i)): t for t in flow.topics if t.producer == role}
            owned[node_id] = None if role is None else mine
    return owned


def foreign_entry(mine: dict[str, Topic] | None, key: str, msg: Message) -> str | None:
    """Why a telemetry entry is not its batch's node's to report, or None. A node's batch is its
    outputs as it put them; an entry on another node's key, of another type, or claiming another
    replica in its origin field would let one node forge the recording of another."""
    if mine is None:
        return None
    topic = mine.get(key)
    if topic is None:
        return f"{key} is not one of its outputs"
    if type(msg) is not topic.type:
        return f"{key} carries {type(msg).__name__}, declared {topic.type.__name__}"
    return origin_claim(topic.key, topic.origin, key, msg)


def origin_claim(template: str, origin: str | None, key: str, msg: Message) -> str | None:
    """Why the replica a message names in its `origin` field is not the one whose key (`template`
    with that `{i}`) it came on, or None."""
    if origin is None:
        return None
    claimed = getattr(msg, origin, None)
    return None if template.replace("{i}", str(claimed)) == key else f"{origin}={claimed} on {key}"


ANY = "any"  # the one route of a set with no declared dataflow: every node hears every key


@dataclass(frozen=True)
class Routes:
    """Where each key goes on the wire: `to.<consumer roles>./<key>`, so that every input of a node
    comes on one subscriber, `to$*.<role>.$*/**`, and one thread (docs/runtime.md, One receive path).
    The runtime's own keys (events, telemetry, run start, tokens) travel as they are. Without a
    declared dataflow every key goes to every node (`to.any.`), and each keeps what its inputs match."""

    flow: Dataflow | None = None

    def chunk(self, relative: str) -> str:
        """The route chunk of a topic's key or pattern; a key of no declared topic is a bug."""
        if self.flow is None:
            return f"{keys.ROUTE}.{ANY}."
        for topic in self.flow.topics:
            if keys.matches(topic.pattern, relative) or topic.pattern == relative:
                consumers = sorted({u.consumer for u in self.flow.uses if u.topic == topic})
                return keys.ROUTE + "".join(f".{c}" for c in consumers) + "."
        raise KeyError(f"{relative} is no topic of the declared dataflow")

    def wire(self, relative: str) -> str:
        """The key a producer puts (or a pattern of them), relative to the namespace."""
        return f"{self.chunk(relative)}/{relative}" if keys.is_routed(relative) else relative

    def heard(self, pattern: str) -> str:
        """What an observer subscribes to for a key pattern, whoever its consumers are."""
        return f"{keys.ROUTE}$*/{pattern}" if keys.is_routed(pattern) else pattern

    def inbox(self, role: str | None) -> str:
        """A node's one subscription: every key routed to its role."""
        return f"{keys.ROUTE}$*.{self._role(role)}.$*/**"

    def wake(self, role: str | None, node_id: str) -> str:
        """A key in a node's inbox that no topic uses: its loop's wait ends on a local put there."""
        return f"{keys.ROUTE}.{self._role(role)}./wake/{node_id}"

    def _role(self, role: str | None) -> str:
        name = ANY if self.flow is None else role
        if name is None:
            raise ValueError("a node outside the declared dataflow has no route: give it a role")
        return name


def load_flow(module: str) -> Dataflow:
    flow = getattr(importlib.import_module(module), "FLOW", None)
    if not isinstance(flow, Dataflow):
        raise ValueError(f"{module} has no FLOW (a stack.dataflow.Dataflow)")
    return flow


def graph(flow: Dataflow, services: dict[str, tuple[str | None, int]], periods: dict[str, int] | None = None) -> Graph:
    """The process set's nodes and edges. `services` maps each service to (its role, its replicas);
    `periods` gives a role's period where the set runs it slower than every tick."""
    nodes = []
    by_role: dict[str, list[tuple[str, int]]] = {}
    for name, (role, replicas) in services.items():
        for i in range(replicas):
            node_id = name if replicas == 1 else f"{name}.{i}"
            nodes.append(Node(node_id, name, role))
            if role is not None:
                by_role.setdefault(role, []).append((node_id, i))
    edges, missing = [], []
    for use in flow.uses:
        consumers = by_role.get(use.consumer, [])
        topic = use.topic
        if not consumers:
            continue
        producers = [(OPERATOR, 0)] if topic.producer == OPERATOR else by_role.get(topic.producer, [])
        if not producers:
            names = ", ".join(sorted({c.split(".")[0] for c, _ in consumers}))
            what = f"{topic.key} ({topic.type.__name__})"
            missing.append(f"services.{names} ({use.consumer}) consumes {what}, but no service is the {topic.producer}")
            continue
        period = topic.period if topic.period is None else (periods or {}).get(topic.producer, topic.period)
        for source, i in producers:
            key = topic.key.replace("{i}", str(i))
            for target, _ in consumers:
                edges.append(Edge(source, target, key, topic.type.__name__, period, use.delay, use.latest))
    if any(e.source == OPERATOR for e in edges):
        nodes.append(Node(OPERATOR, OPERATOR, OPERATOR))
    return Graph(nodes, edges, missing)
