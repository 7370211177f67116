"""A Node on Zenoh: subscriptions, publishers, liveliness, the tick loop, shutdown.

Lockstep traffic uses reliable delivery with blocking congestion control: with
`drop`, one lost message stalls the whole run. Outputs go to the nodes that take them
tick by tick, and to the recorder in batches of `telemetry_ticks` ticks: CPU per delivered
message is what limits a run, and the recorder need not see a tick as it happens.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import struct
import threading
import time
from typing import Any

import zenoh

from schemas.base import Message
from schemas.codec import SchemaError, decode, decode_batch, encode, encode_batch, type_of_encoding
from schemas.messages import Event, RunInfo
from stack import keys
from stack.dataflow import Routes, Topic, foreign_entry, refused_event
from stack.gate import TickGate
from stack.inbox import Inbox
from stack.latency import LoopLatency
from stack.node import (
    EventBudget,
    Input,
    Node,
    Outputs,
    SeqStamper,
    Stats,
    forged,
    make_event,
    output_keys,
    routed,
)

log = logging.getLogger("holostep.runner")

SEQ = struct.Struct("<Q")
REJECT_EVENTS = EventBudget(in_full=100)
SHUTDOWN_GRACE_S = 3.0
# Lockstep: a tick waited this long puts the last tick's outputs again (a tick takes milliseconds).
RESEND_S = 0.5
RESEND_EVENTS = EventBudget(in_full=20)
SIGNAL_CHECK_S = 0.25  # the longest wait of the main thread, which alone runs Python's signal handlers
EXIT_STOP_TIMEOUT = 3


class NodeRunner:
    """What both loops share: the wiring, publishing, telemetry, events and shutdown. The loop itself
    is `LockstepRunner` or `RealtimeRunner` (`runner_for(mode)`)."""

    def __init__(
        self,
        node: Node,
        session: zenoh.Session,
        robot: str,
        mode: str,
        control_hz: float,
        timeout_s: float,
        first_timeout_s: float,
        telemetry_ticks: int = 1,
        owned: dict[str, dict[str, Topic] | None] | None = None,
        finishers: set[str] | None = None,
        routes: Routes | None = None,
        role: str | None = None,
    ) -> None:
        """`owned`: each node's own output keys, what a telemetry batch may carry (None: no declared
        dataflow); `finishers`: the node ids whose run.finished ends the run (stack.compose);
        `routes` and `role`: where its outputs go and what its one subscription hears (no routes:
        a set without a declared dataflow)."""
        self.node = node
        self.session = session
        self.robot = robot
        self.mode = mode
        self.period = 1.0 / control_hz
        self.timeout_s = timeout_s
        self.first_timeout_s = first_timeout_s
        self.node_id = node.ctx.node_id
        self.gate = TickGate(node.inputs, lockstep=mode == "lockstep")
        self.stats = Stats()
        self.cond = threading.Condition()
        self.stop = threading.Event()
        self.started = threading.Event()
        self.triggered = 0
        self._stamp = SeqStamper()
        self.telemetry_ticks = telemetry_ticks
        self._telemetry: list[tuple[str, int, float, type[Message], bytes]] = []
        self._unflushed_steps = 0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._last_puts: list[tuple[str, bytes, zenoh.Encoding, int]] = []  # for _resend
        self._stalls = 0  # lockstep ticks that needed a re-send
        self._events: queue.Queue[Event | None] = queue.Queue()
        self._entities: list[Any] = []
        self._watch_lock = threading.Lock()
        self._out_keys = output_keys(node)
        self.routes = routes or Routes()
        self.role = role
        self._wire = {rel: keys.absolute(robot, self.routes.wire(rel)) for rel in self._out_keys.values()}
        self._patterns = [(inp, inp.key.format(i=node.ctx.index)) for inp in node.inputs]  # {i} filled
        self._heard: dict[str, Input] = {}  # a routed key -> the input it is
        self._inbox: Inbox | None = None
        self._owned = owned
        self._finishers = finishers
        fan_in = [inp for inp in node.inputs if inp.count > 1]
        clocked = mode == "realtime" and not any(inp.trigger for inp in node.inputs)
        # the plant in realtime: how long until every reply to its tick is back
        self.clocked = clocked
        self.loop = LoopLatency(fan_in[0].count, self.period) if clocked and fan_in else None
        self.loop_input = fan_in[0].name if fan_in else None
        node.emit = self.emit

    # ---- wiring -------------------------------------------------------------------------
    def declare(self) -> None:
        """Subscribers first, the liveliness token last: a visible token means ready to receive.
        Every input comes on one subscription, taken on the loop's thread, or for a loop that keeps
        a clock on one thread of its own (stack.inbox); what is not on the tick's path (events,
        the run's start, tokens) comes by callback."""
        if self.node.inputs:
            inbox = self.routes.inbox(self.role)
            for inp, pattern in self._patterns:
                if not keys.matches(inbox, self.routes.wire(pattern)):
                    raise ValueError(f"{self.node_id}: input {inp.name} ({inp.key}) is not routed to {self.role}")
            wake = keys.absolute(self.robot, self.routes.wake(self.role, self.node_id))
            self._inbox = Inbox(self.session, keys.absolute(self.robot, inbox), wake)
            if self.clocked:
                self._inbox.pump(self._on_input, "inputs")
            self._entities.append(self._inbox)
        for pattern in self.node.watch:
            key = keys.absolute(self.robot, self.routes.heard(pattern))
            self._entities.append(self.session.declare_subscriber(key, self._on_watch))
        if self.node.watches_telemetry:
            key = keys.absolute(self.robot, f"{keys.TELEMETRY}/*")
            batches = Inbox(self.session, key)
            batches.pump(self._on_telemetry, "telemetry")
            self._entities.append(batches)
        self._entities.append(
            self.session.declare_subscriber(keys.absolute(self.robot, keys.RUN_START), self._on_start)
        )
        if self.node.watches_liveliness:
            tokens = keys.absolute(self.robot, f"{keys.NODE_TOKENS}/**")
            self._entities.append(self.session.liveliness().declare_subscriber(tokens, self._on_token))
        self._event_thread = threading.Thread(target=self._send_events, name="events", daemon=True)
        self._event_thread.start()
        token_key = keys.absolute(self.robot, f"{keys.NODE_TOKENS}/{self.node_id}")
        self._entities.append(self.session.liveliness().declare_token(token_key))

    def _input_of(self, wire: str) -> tuple[str, Input | None]:
        """The key as its node names it, and the input it is (None: routed to the role, not to this replica)."""
        rel = keys.unroute(keys.relative(self.robot, wire))
        inp = self._heard.get(wire)
        if inp is None:  # only what is this node's is kept: a flood of made-up keys must not grow it
            inp = next((i for i, pattern in self._patterns if keys.matches(pattern, rel)), None)
            if inp is not None:
                self._heard[wire] = inp
        return rel, inp

    def _on_input(self, sample: zenoh.Sample) -> None:
        rel, inp = self._input_of(str(sample.key_expr))
        if inp is None:
            return
        key = keys.absolute(self.robot, rel)
        try:
            msg = decode(sample.payload.to_bytes(), sample.encoding, inp.type)
        except SchemaError as exc:
            self._reject(key, str(exc))
            return
        if inp.origin is not None and (claim := forged(inp, rel, msg)) is not None:
            self._reject(key, f"forged origin: {claim}", kind="input.forged")
            return
        with self.cond:  # a clocked loop shares the gate with the thread that pumps its inputs
            self.stats.received[key] = self.stats.received.get(key, 0) + 1
            if self.loop is not None and inp.name == self.loop_input:
                self.loop.arrived(msg.tick, time.perf_counter())
            if self.gate.offer(inp.name, key, msg):
                self.triggered += 1

    def _on_watch(self, sample: zenoh.Sample) -> None:
        key = keys.absolute(self.robot, keys.unroute(keys.relative(self.robot, str(sample.key_expr))))
        try:
            cls = type_of_encoding(sample.encoding)
            msg = decode(sample.payload.to_bytes(), sample.encoding, cls)
        except SchemaError as exc:
            self._reject(key, str(exc))
            return
        if isinstance(msg, Event) and (why := self._forged_event(key, msg)) is not None:
            self._reject(key, why, kind="input.forged")
            return
        raw = sample.attachment.to_bytes() if sample.attachment is not None else b""
        seq = SEQ.unpack(raw)[0] if len(raw) == SEQ.size else None
        stamp = sample.timestamp
        wall = stamp.get_time().timestamp() if stamp is not None else None
        with self._watch_lock:  # Zenoh may call back from several threads; observers need not be thread-safe
            self.node.on_message(keys.relative(self.robot, key), msg, seq, wall)

    def _forged_event(self, key: str, msg: Event) -> str | None:
        rel = keys.relative(self.robot, key)
        if not rel.startswith(f"{keys.EVENTS}/"):
            return None
        return refused_event(rel.rsplit("/", 1)[-1], msg.source, msg.kind, self._finishers)

    def _on_telemetry(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            entries, refused = decode_batch(sample.payload.to_bytes(), sample.encoding, key.rsplit("/", 1)[-1])
        except SchemaError as exc:
            self._reject(key, str(exc))
            return
        for why in refused:
            self._reject(key, why)
        source = key.rsplit("/", 1)[-1]
        mine = self._owned.get(source, {}) if self._owned is not None else None  # no node: nothing is its own
        forged_entries = []
        with self._watch_lock:
            for rel, seq, wall, msg in entries:
                if (why := foreign_entry(mine, rel, msg)) is not None:
                    forged_entries.append(why)
                    continue
                self.node.on_message(rel, msg, seq, wall)
        for why in forged_entries:
            self._reject(key, f"forged entry from {source}: {why}", kind="input.forged")

    def _on_token(self, sample: zenoh.Sample) -> None:
        node_id = str(sample.key_expr).rsplit("/", 1)[-1]
        if node_id != self.node_id and not self.stop.is_set():
            with self.cond:
                self.node.on_liveliness(node_id, sample.kind == zenoh.SampleKind.PUT)

    def _on_start(self, sample: zenoh.Sample) -> None:
        try:
            decode(sample.payload.to_bytes(), sample.encoding, RunInfo)
        except SchemaError as exc:
            self._reject(str(sample.key_expr), str(exc))
            return
        self.started.set()
        if self._inbox is not None:
            self._inbox.wake_soon()
        with self.cond:
            self.cond.notify_all()

    def _reject(self, key: str, why: str, kind: str = "input.rejected") -> None:
        with self.cond:
            n = self.stats.rejected.get(key, 0) + 1
            self.stats.rejected[key] = n
        if REJECT_EVENTS.allows(n):
            self.emit(kind, f"{key}: {why}", level="warning", key=key, count=n)

    # ---- publishing ---------------------------------------------------------------------
    def emit(self, kind: str, text: str = "", level: str = "info", tick: int | None = None, **data: Any) -> None:
        event = make_event(self.node_id, kind, text, level, tick, **data)
        # Events travel to the launcher and the recorder; the log keeps only what needs a person.
        log.log(logging.WARNING if level in ("warning", "error", "critical") else logging.DEBUG, "%s %s", kind, text)
        self._events.put(event)

    def _send_events(self) -> None:
        key = keys.absolute(self.robot, f"{keys.EVENTS}/{self.node_id}")
        while (event := self._events.get()) is not None:
            self._put(key, event)

    def _publisher(self, key: str) -> zenoh.Publisher:
        pub = self._publishers.get(key)
        if pub is None:
            pub = self.session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._publishers[key] = pub
        return pub

    def _put(self, key: str, msg: Message) -> tuple[bytes, zenoh.Encoding, int]:
        payload, encoding = encode(msg)
        seq = self._stamp(key)
        self._publisher(key).put(payload, encoding=encoding, attachment=SEQ.pack(seq))
        return payload, encoding, seq

    def publish(self, outputs: Outputs, flush: bool = False) -> None:
        """Only the loop thread publishes (steps and a fault's safe outputs alike), so the
        telemetry buffer needs no lock; events go out on their own thread, unbatched."""
        puts = []
        for rel, msg in routed(self._out_keys, outputs):
            key = self._wire[rel]
            payload, encoding, seq = self._put(key, msg)
            puts.append((key, payload, encoding, seq))
            self._telemetry.append((rel, seq, time.time(), type(msg), payload))
        if puts:  # a fault's empty safe outputs leave the last real ones to re-send
            self._last_puts = puts
        self._unflushed_steps += 1
        if flush or self._unflushed_steps >= self.telemetry_ticks:
            self._flush_telemetry()

    def _flush_telemetry(self) -> None:
        self._unflushed_steps = 0
        if not self._telemetry:
            return
        key = keys.absolute(self.robot, f"{keys.TELEMETRY}/{self.node_id}")
        payload, encoding = encode_batch(self.node_id, self._telemetry)
        self._telemetry = []
        self._publisher(key).put(payload, encoding=encoding, attachment=SEQ.pack(self._stamp(key)))

    # ---- the loop -----------------------------------------------------------------------
    def run(self) -> None:
        if not self.node.inputs and not self.node.outputs:
            while not self.stop.wait(SIGNAL_CHECK_S):  # an observer (the recorder) has no ticks of its own
                pass
            return
        self._wait_start()
        if self.stop.is_set():
            return
        self.node.activate()
        self._loop()

    def _loop(self) -> None:
        raise NotImplementedError

    def _hear(self, until: float) -> None:
        """Take what has come, waiting for it until about `until`: on the loop's thread, no lock held
        (the callbacks of events and tokens take it)."""
        if self._inbox is None:
            self.stop.wait(max(0.0, until - time.monotonic()))
        else:
            self._inbox.take(self._on_input, until)

    def _wait_start(self) -> None:
        """Inputs that come meanwhile are taken too: a queue left full would hold Zenoh's receive
        thread, and with it the run's start (a flood before it, tests/test_security.py)."""
        while not self.started.is_set() and not self.stop.is_set():
            if self._inbox is not None and not self.clocked:
                self._hear(time.monotonic() + SIGNAL_CHECK_S)
                continue
            with self.cond:
                self.cond.wait_for(lambda: self.started.is_set() or self.stop.is_set(), SIGNAL_CHECK_S)

    # ---- shutdown -----------------------------------------------------------------------
    def request_stop(self, *_: Any) -> None:
        if not self.stop.is_set():
            # With its router gone (a SIGKILLed launcher) a Zenoh undeclare or close can block;
            # a node asked to stop must stop all the same.
            watchdog = threading.Timer(SHUTDOWN_GRACE_S, os._exit, (EXIT_STOP_TIMEOUT,))
            watchdog.daemon = True
            watchdog.start()
        self.stop.set()
        if self._inbox is not None:
            self._inbox.wake_soon()
        with self.cond:
            self.cond.notify_all()

    def install_signals(self) -> None:
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)

    def close(self) -> None:
        self._flush_telemetry()  # first: a node.close() that fails (a bus gone) must not lose it
        try:
            try:
                self.node.deactivate()
            finally:
                self.node.close()
        finally:
            stats = self.stats
            self.emit(
                "node.stopped",
                "",
                steps=stats.steps,
                rejected=stats.rejected,
                faults=stats.faults,
                resent=stats.resent,
                missed=stats.missed,
                skipped=stats.skipped,
            )
            self._events.put(None)
            self._event_thread.join(timeout=2.0)
            for entity in reversed(self._entities):
                entity.undeclare()
            for pub in self._publishers.values():
                pub.undeclare()


class LockstepRunner(NodeRunner):
    """Tick k steps once every waited input of tick k - delay is in (stack.gate); a missing one past
    the timeout is one fault and the node's safe action, and the last outputs are put again every
    RESEND_S while it waits."""

    def _loop(self) -> None:
        k = 0
        while (inputs := self._await_tick(k)) is not None:
            self.publish(self.node.step(k, inputs))
            self.stats.steps += 1
            k += self.node.ctx.period

    def _await_tick(self, k: int) -> dict[str, Any] | None:
        """Inputs of tick k, or None once stopped. Past the timeout: one fault, then keep waiting
        in the safe state; the launcher decides the run's fate, the node never hangs silently.
        Every RESEND_S of waiting, the last tick's outputs go out again (see `_resend`)."""
        deadline = time.monotonic() + (self.first_timeout_s if k == 0 else self.timeout_s)
        faulted = False
        resends = 0
        while True:
            until = time.monotonic() + RESEND_S
            while not self.gate.ready(k):
                now = time.monotonic()
                if self.stop.is_set():
                    return None
                if now >= until or (now >= deadline and not faulted):
                    missing = self.gate.missing(k)
                    break
                wake = until if faulted else min(until, deadline)
                self._hear(min(wake, now + SIGNAL_CHECK_S))
            else:
                return self.gate.take(k)
            if not faulted and time.monotonic() >= deadline:
                self._fault(k, missing)
                faulted = True
            else:
                self._resend(k, missing, first=resends == 0)
                resends += 1

    def _resend(self, k: int, missing: list[str], first: bool) -> None:
        """Put the last tick's outputs again, the same bytes and sequence numbers: a put made before this
        node knew of a consumer's subscription is lost for good (docs/reliability.md, The runtime's
        timings). A consumer that has it drops the copy: the gate keeps one message per key and tick."""
        if not self._last_puts:
            return
        for key, payload, encoding, seq in self._last_puts:
            self._publisher(key).put(payload, encoding=encoding, attachment=SEQ.pack(seq))
        self.stats.resent += 1
        if not first:
            return  # one event per stalled tick: a hang is the timeout's to report
        self._stalls += 1
        if RESEND_EVENTS.allows(self._stalls):
            self.emit(
                "lockstep.resent",
                f"tick {k}: no {', '.join(missing)} after {RESEND_S:g} s; the last outputs put again",
                level="warning",
                tick=k,
                count=self._stalls,
            )

    def _fault(self, k: int, missing: list[str]) -> None:
        self.stats.faults += 1
        reason = f"tick {k}: no {', '.join(missing)} within {self.timeout_s:g} s"
        self.emit("fault.timeout", reason, level="critical", tick=k, missing=missing)
        self.publish(self.node.on_fault(k, reason), flush=True)  # the recording shows the safe state now


class RealtimeRunner(NodeRunner):
    """The wall clock: the plant steps every period, the others on their trigger, each with the newest inputs."""

    def _loop(self) -> None:
        """Triggered nodes step on their trigger and carry its tick, so a fan-in downstream can
        match one tick's set; untriggered nodes (the plant) run on the clock and count ticks."""
        has_trigger = any(inp.trigger for inp in self.node.inputs)
        period, last = self.node.ctx.period, None
        k = 0
        next_at = time.monotonic()
        seen = 0
        while not self.stop.is_set():
            while has_trigger and self.triggered == seen and not self.stop.is_set():
                self._hear(time.monotonic() + SIGNAL_CHECK_S)  # the trigger and what is queued behind it
            with self.cond:
                if has_trigger:
                    self.stats.skipped += max(0, self.triggered - seen - 1)  # newest inputs only, no backlog
                    seen = self.triggered
                    k = self.gate.trigger_tick if self.gate.trigger_tick is not None else k
                    if period > 1 and last is not None and k < last + period:
                        continue  # a slower node steps at least its period apart, on the newest inputs
                    last = k
                else:
                    next_at += self.period * period
                    delay = next_at - time.monotonic()
                    if delay > 0:
                        self.cond.wait_for(self.stop.is_set, delay)
                    else:
                        self.stats.missed += 1
                        next_at = time.monotonic()  # overran: do not try to catch up in a burst
                if self.stop.is_set():
                    return
                inputs = self.gate.latest()
            outputs = self.node.step(k, inputs)
            if self.loop is not None:
                with self.cond:  # before the puts: a reply may be back before the last put returns
                    self.loop.sent_at(k, time.perf_counter())
            self.publish(outputs)
            self.stats.steps += 1
            if not has_trigger:
                k += period


def runner_for(mode: str) -> type[NodeRunner]:
    return LockstepRunner if mode == "lockstep" else RealtimeRunner
