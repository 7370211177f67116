"""Bad input refused: 10,000 generated payloads at every key the default set subscribes to, mid-run.

A real run (realtime, so rogue commands meet a plant that applies the newest one), a real
router, a Zenoh client that puts the payloads reliably (none lost on the way, so every one
must be counted). No node may crash; every refusal is counted per key in the nodes'
`node.stopped` events; no applied torque is ever non-finite or beyond the motor limit, and
each clamp is logged by the plant.

A node tells its refusals per key in full up to 100, then every 100th, so a count between
two told ones is silent. The burst is padded per key until every node's count on it is one
it tells: hearing that count proves the node has been through the whole burst, however
slow the host, and the run is stopped only then (never after a quiet spell).

A burst's absurd command is applied only if it is the newest for its wheel when the plant
samples, and the wheel's own drive answers every state: whether any of them wins that race is
timing. So after the burst the test holds absurd commands on every wheel, far faster than the
drives answer, until the plant logs a clamp.
"""

from __future__ import annotations

import contextlib
import json
import math
import random
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest
import zenoh

from schemas.codec import SchemaError, decode, encode, encoding_of
from schemas.messages import Event, RunInfo, TelemetryBatch, WheelCommand, WheelStates
from services.dataflow import WHEEL_STATES
from services.recorder.service import Recorder
from services.vehicle import load_vehicle
from stack.runner import REJECT_EVENTS
from stack.session import open_client
from tests.fuzz import (
    WRONG_TYPES,
    Payload,
    accepted_as,
    accepted_by_recorder,
    generate,
    keys_of_default_set,
    sample_of,
)
from tests.helpers import ROOT, ROUTES, alive, pids, start_holostep, wait_for_line

pytestmark = pytest.mark.slow

COUNT = 10_000
RECORDER_WATCH = set(Recorder.watch)
ROBOT = "step125"
NS = f"holostep/{ROBOT}"
CATCH_UP_S = 180.0
# Liveness is test_faults' subject, not this one's: beside two CPU hogs, 1 run in 8 of the burst's
# 1-10 MB payloads starved a node past the default 0.5 s lease, and the run stopped, safely.
LEASE_S = 5.0
HOLD_S = 20.0  # the longest the absurd commands are held for a clamp
HOLD_PERIOD_S = 0.0005  # ten puts per wheel to each drive's one at 200 Hz


def subscribers(rel: str) -> list[str]:
    """Node ids of compose/step125.yaml that subscribe to a key (besides the recorder: recorder_refuses)."""
    parts = rel.split("/")
    if rel == "run/start":
        return ["sim", *(f"drive.{i}" for i in range(7)), "estimator", "supervisor"]
    if parts[0] == "wheel":  # wheel/{i}/command
        return {"command": ["sim", "estimator"]}[parts[2]]
    return {
        "wheels/state": [f"drive.{i}" for i in range(7)],
        "wheels/ref": [f"drive.{i}" for i in range(7)],
        "slip/estimate": [f"drive.{i}" for i in range(7)],
        "supervisor/status": ["sim"],
        "body/state": ["supervisor"],
        "body/command": ["supervisor"],
        "estop": ["sim", "supervisor"],
        "resume": ["supervisor"],
        "event/fuzz": [],
        "telemetry/fuzz": [],  # the recorder's
    }[rel]


def expected_refusals(payloads, types, children) -> dict[str, Counter]:
    """Per node, per absolute key: how many of the payloads it must refuse."""
    want: dict[str, Counter] = {node: Counter() for node in children}
    for p in payloads:
        key = f"{NS}/{p.key}"
        ok = accepted_as(p, types[p.key])
        for node in subscribers(p.key):
            want[node][key] += not ok
        want["recorder"][key] += recorder_refuses(p)
    return {node: +c for node, c in want.items()}


def recorder_refuses(p) -> int:
    """What the recorder counts for a payload: it hears the keys it watches, taking any type the
    encoding names, and telemetry batches, which must be batches."""
    if p.key.startswith("telemetry/"):
        return not accepted_as(p, TelemetryBatch)
    if p.key in RECORDER_WATCH or p.key.startswith("event/"):
        return (not accepted_by_recorder(p)) + (p.key == "run/start" and not accepted_as(p, RunInfo))
    return 0


def padded(payloads: list[Payload], types: dict, children) -> list[Payload]:
    """The burst with invalid payloads added per key so that every node's refusal count on every
    key is a told one. Two pads: junk bytes, refused by every subscriber, and a valid message of
    another type, refused by the typed subscribers and taken by the recorder (it records any type),
    so that two counts on one key can be set apart; the fewest of both that do it."""
    rng = random.Random(2)
    want = expected_refusals(payloads, types, children)
    out = list(payloads)
    for rel, cls in types.items():
        other = next(t for t in WRONG_TYPES if t is not cls)
        junk = Payload(rel, "pad", rng.randbytes(16), "application/octet-stream")
        wrong = Payload(rel, "pad", sample_of(other, rng).model_dump_json().encode(), str(encoding_of(other)))
        key = f"{NS}/{rel}"
        dj, dw = (expected_refusals([pad], types, children) for pad in (junk, wrong))
        counts = [(want[n][key], dj[n][key], dw[n][key]) for n in children if dj[n][key] or dw[n][key]]
        a, b = min(
            (
                (a, b)
                for a in range(200)
                for b in range(200)
                if all(REJECT_EVENTS.allows(n + a * j + b * w) for n, j, w in counts)
            ),
            key=sum,
        )
        out += [junk] * a + [wrong] * b
    return out


def hold_absurd_commands(pubs: dict, clamped: list[Event]) -> int:
    """Put valid commands with an absurd torque on every wheel until the plant logs a clamp;
    the number of puts it took (0: the burst's own were clamped already)."""
    puts = 0
    deadline = time.monotonic() + HOLD_S
    while not clamped and time.monotonic() < deadline:
        for w in range(7):
            data, enc = encode(WheelCommand(tick=0, wheel=w, torque=1e30, v_ref=0.0, v=0.0, tau=0.0))
            pubs[f"wheel/{w}/command"].put(data, encoding=enc)
            puts += 1
        time.sleep(HOLD_PERIOD_S)
    return puts


@dataclass
class Watch:
    """What the stack tells during the fuzz, heard on its event keys and the plant's states."""

    stopped: dict[str, Event] = field(default_factory=dict)
    crashed: list[Event] = field(default_factory=list)
    clamped: list[Event] = field(default_factory=list)
    loads: list[float] = field(default_factory=list)
    last_count: dict[tuple[str, str], int] = field(default_factory=dict)  # (node, key): highest refusal count told

    def on_event(self, sample: zenoh.Sample) -> None:
        if str(sample.key_expr).endswith("/fuzz"):
            return  # the burst's own, mostly invalid
        ev = decode(sample.payload.to_bytes(), sample.encoding, Event)
        if ev.kind == "node.stopped":
            self.stopped[ev.source] = ev
        elif ev.kind == "node.crashed":
            self.crashed.append(ev)
        elif ev.kind == "input.rejected":
            where = (ev.source, ev.data["key"])
            self.last_count[where] = max(self.last_count.get(where, 0), ev.data["count"])
        elif ev.kind == "command.clamped":
            self.clamped.append(ev)

    def on_state(self, sample: zenoh.Sample) -> None:
        """The plant's states, and the fuzz's own that parse (small values: they cannot hide a breach)."""
        with contextlib.suppress(SchemaError):
            self.loads.extend(decode(sample.payload.to_bytes(), sample.encoding, WheelStates).load)

    def told_all(self, want: dict[str, Counter]) -> bool:
        """Every node has told its final refusal count on every key (the padding makes each one told)."""
        return all(self.last_count.get((node, key), 0) >= n for node, c in want.items() for key, n in c.items())


@dataclass
class Burst:
    sent_s: float  # the burst's own duration
    caught_up_s: float  # from its start until every node had told every refusal
    held_puts: int  # absurd commands put after it, until the plant logged a clamp
    running: list[str]  # the nodes alive at the end of it


def fuzz(
    endpoints: list[str],
    types: dict,
    payloads: list[Payload],
    children: dict[str, int],
    watch: Watch,
    stop: Callable[[], None],
) -> Burst:
    """Send the burst, wait on the nodes' own counts until each has told all of it, hold absurd
    commands on every wheel until the plant has clamped one, then `stop` the run while still
    listening: each node's final counts come in its node.stopped."""
    want = expected_refusals(payloads, types, children)
    session = open_client(endpoints)
    subs = [
        session.declare_subscriber(f"{NS}/event/**", watch.on_event),
        session.declare_subscriber(f"{NS}/{ROUTES.heard(WHEEL_STATES.key)}", watch.on_state),
    ]
    pubs = {
        rel: session.declare_publisher(
            f"{NS}/{ROUTES.wire(rel)}",
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        for rel in types
    }
    try:
        time.sleep(1.0)
        started = time.monotonic()
        for p in payloads:
            pubs[p.key].put(p.data, encoding=zenoh.Encoding(p.encoding))
        sent_s = time.monotonic() - started
        # the recorder works through the burst seconds after it was sent, behind every node's events about it
        while not watch.told_all(want) and time.monotonic() - started < CATCH_UP_S:
            time.sleep(0.1)
        caught_up_s = time.monotonic() - started
        held_puts = hold_absurd_commands(pubs, watch.clamped)
        running = [n for n, pid in children.items() if alive(pid)]
        stop()
    finally:
        for sub in subs:
            sub.undeclare()
        for pub in pubs.values():
            pub.undeclare()
        session.close()
    return Burst(sent_s, caught_up_s, held_puts, running)


def test_ten_thousand_bad_payloads_crash_nothing_are_counted_and_never_reach_a_motor(tmp_path, reap):
    limit = load_vehicle(ROOT / "compose/vehicles/default.yaml").motor.torque_limit
    types = keys_of_default_set()
    proc = start_holostep(
        "up", "compose/step125.yaml", "--set", "mode=realtime", "--set", "supervisor.time_limit_s=300",
        "--set", "supervisor.speed=0",  # standing still: no climb ends the run while the burst is worked through
        "--set", f"timeouts.lease_s={LEASE_S}",
        "--run-dir", str(tmp_path),
    )  # fmt: skip
    reap.append(proc)
    wait_for_line(proc, "run started", timeout=120)
    # the launcher prints every refusal event: read its output all along, or a full pipe stalls it
    lines: list[str] = []
    pump = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    pump.start()
    children = pids(tmp_path)
    payloads = padded(generate(COUNT), types, children)
    endpoints = json.loads((tmp_path / "router.json").read_text())["endpoints"]
    watch = Watch()

    def stop() -> None:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        pump.join(timeout=10)

    burst = fuzz(endpoints, types, payloads, children, watch, stop)
    out = "".join(lines)
    assert burst.running == list(children), (
        f"died during the fuzz: {set(children) - set(burst.running)}; "
        + "".join(line for line in lines if "holostep:" in line or "critical" in line)[-3000:]
    )
    assert proc.returncode == 130, out[-3000:]
    assert watch.crashed == [], watch.crashed
    assert set(watch.stopped) == set(children), f"no node.stopped from {set(children) - set(watch.stopped)}"

    kinds = Counter(p.kind for p in payloads)
    refused = sum(not accepted_as(p, types[p.key]) for p in payloads)
    want = expected_refusals(payloads, types, children)
    got = {node: Counter(ev.data["rejected"]) for node, ev in watch.stopped.items()}
    wrong = {node: (sum(got[node].values()), sum(want[node].values())) for node in children if got[node] != want[node]}
    assert not wrong, (  # every node's, so that one lagging node is told from a burst that reached no one
        f"refusals counted / sent per node: {wrong}; caught up {burst.caught_up_s:.1f} s after the burst; "
        + "; ".join(f"{node}: counted {dict(got[node])}, sent {dict(want[node])}" for node in wrong)
    )

    loads, clamped = watch.loads, watch.clamped
    assert all(math.isfinite(v) and abs(v) <= limit for v in loads), "a torque beyond the motor limit was applied"
    extreme_cmds = [p for p in payloads if p.kind == "extreme" and p.key.endswith("/command")]
    assert extreme_cmds, "the burst sent no absurd torque command"
    assert clamped, f"absurd torques held on every wheel for {HOLD_S:g} s ({burst.held_puts} puts); no clamp logged"
    assert all(abs(ev.data["applied"]) in (0.0, limit) for ev in clamped)
    total = {node: sum(c.values()) for node, c in got.items()}
    print(
        f"\nfuzz: {len(payloads)} payloads ({COUNT} and the padding) sent in {burst.sent_s:.1f} s, "
        f"every node through them {burst.caught_up_s:.1f} s after; "
        f"over {len(types)} keys, {refused} invalid for their key's type; "
        f"by class {dict(kinds)}\nrefusals counted per node {total}\n"
        f"plant clamps logged: {len(clamped)} (last count {clamped[-1].data['count']}; "
        f"{burst.held_puts} held absurd commands after the burst); "
        f"{len(loads)} wheel states heard, max |applied torque| {max(map(abs, loads)):.3f} N m (limit {limit:g})"
    )
