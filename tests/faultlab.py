"""Fault latencies of a real run: when a kill was seen, and when every wheel's torque reached zero.

Two sources give the same shape of data: the run's recording read back with Rerun's
reader (its `wall_time` timeline), and a probe, a Zenoh client of the run's router that
stamps what it hears with its own wall clock. The recording is the measure; the probe
stands in only where the recorder is the process that was killed.

"Torque" is the plant's `WheelStates.load`, the torque it actually applied after the
motor's limits: measured at the last hop, not at what a drive meant to send.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import zenoh

from lab.inspect import Recording
from schemas.codec import decode
from schemas.messages import Event, WheelStates
from services.dataflow import WHEEL_STATES
from stack.session import open_client
from tests.helpers import ROUTES

FAULT_LEVELS = ("error", "critical")
# "moving before the kill" looks at this many ticks (1 s at 200 Hz): on a loaded machine the drives'
# deadman zeroes a late wheel now and then, so the last few ticks alone may all be zero
BEFORE_TICKS = 200


@dataclass
class Timeline:
    """loads[tick][wheel] = (wall s, applied torque N m); events: (wall s, level, "source: kind text")."""

    loads: dict[int, dict[int, tuple[float, float]]] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)


def from_recording(rec: Recording, n_wheels: int) -> Timeline:
    tl = Timeline()
    for i in range(n_wheels):
        values, walls = rec.scalar(f"/wheels/{i}/load"), rec.walls.get(f"/wheels/{i}/load", {})
        for tick, (_, load) in values.items():
            if tick in walls:
                tl.loads.setdefault(tick, {})[i] = (walls[tick], load)
    for (level, text), wall in zip(rec.events, rec.event_walls, strict=True):
        if wall is not None:
            tl.events.append((wall, level.lower(), text))
    tl.events.sort()
    return tl


class Probe:
    """Wheel states and events of a run as a Zenoh client hears them, stamped on arrival."""

    def __init__(self, endpoints: list[str], robot: str) -> None:
        self.timeline = Timeline()
        self.lock = threading.Lock()
        self.session = open_client(endpoints)
        ns = f"holostep/{robot}"
        self.subs = [
            self.session.declare_subscriber(f"{ns}/{ROUTES.heard(WHEEL_STATES.key)}", self._state),
            self.session.declare_subscriber(f"{ns}/event/**", self._event),
        ]

    def _state(self, sample: zenoh.Sample) -> None:
        now = time.time()
        m = decode(sample.payload.to_bytes(), sample.encoding, WheelStates)
        with self.lock:
            row = self.timeline.loads.setdefault(m.tick, {})
            for i, load in enumerate(m.load):
                row.setdefault(i, (now, load))  # the first arrival: a lockstep re-send is a copy

    def _event(self, sample: zenoh.Sample) -> None:
        m = decode(sample.payload.to_bytes(), sample.encoding, Event)
        with self.lock:
            self.timeline.events.append((m.wall_time, m.level, f"{m.source}: {m.kind} {m.text}".rstrip()))

    def snapshot(self) -> Timeline:
        with self.lock:
            return Timeline({k: dict(v) for k, v in self.timeline.loads.items()}, sorted(self.timeline.events))

    def wait_for_event(self, needle: str, after: float, timeout: float) -> tuple[float, str, str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for ev in self.snapshot().events:
                if ev[0] >= after and needle in ev[2]:
                    return ev
            time.sleep(0.05)
        raise AssertionError(f"no event {needle!r} within {timeout} s; got {self.snapshot().events[-10:]}")

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()


@dataclass
class Latency:
    """Milliseconds from the kill; None where the thing never happened in the data."""

    detected_ms: float | None
    detected_by: str
    zero_ms: float | None  # first tick at which every wheel's applied torque is zero, and stays zero
    last_state_ms: float | None  # the plant's last wheel state: after a plant kill nothing applies torque
    moving_before: bool  # some wheel had nonzero torque just before the kill: the test is not vacuous
    ticks_after: int


def measure(tl: Timeline, kill_wall: float, n_wheels: int, until: float | None = None) -> Latency:
    """`until` cuts the data (a resume later lets torque flow again, on purpose)."""
    detected = next(((w, t) for w, lv, t in tl.events if w >= kill_wall and lv in FAULT_LEVELS), None)
    rows = sorted(
        (tick, max(w for w, _ in wheels.values()), [load for _, load in wheels.values()])
        for tick, wheels in tl.loads.items()
        if len(wheels) == n_wheels
    )
    if until is not None:
        rows = [r for r in rows if r[1] <= until]
    before = [r for r in rows if r[1] < kill_wall][-BEFORE_TICKS:]
    after = [r for r in rows if r[1] >= kill_wall]
    zero = None
    for j, (_, wall, loads) in enumerate(after):
        if all(v == 0.0 for v in loads) and all(v == 0.0 for r in after[j:] for v in r[2]):
            zero = wall
            break
    last = max((r[1] for r in rows), default=None)
    return Latency(
        detected_ms=_ms(detected[0], kill_wall) if detected else None,
        detected_by=detected[1][:160] if detected else "",
        zero_ms=_ms(zero, kill_wall) if zero is not None else None,
        last_state_ms=_ms(last, kill_wall) if last is not None else None,
        moving_before=any(v != 0.0 for r in before for v in r[2]),
        ticks_after=len(after),
    )


def _ms(wall: float, kill_wall: float) -> float:
    return round(1000.0 * (wall - kill_wall), 1)


@dataclass
class Row:
    """One line of docs/reliability.md's table."""

    fault: str
    mode: str
    source: str  # "recording" or "probe"
    latency: Latency
    outcome: str
    exit_code: int | None
    probe: Latency | None = None  # the probe's view of the same run, as a cross-check

    def as_dict(self) -> dict:
        return asdict(self)


def fmt(ms: float | None) -> str:
    return "-" if ms is None else f"{ms:.0f} ms"


def table(rows: list[dict]) -> str:
    head = (
        "| fault | mode | detected | by | every wheel's torque zero | probe: detected, zero | outcome | exit "
        "| measured on |"
    )
    lines = [head, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lat = r["latency"]
        zero = fmt(lat["zero_ms"])
        if lat["zero_ms"] is None and lat["last_state_ms"] is not None:
            zero = f"no plant tick after the stop (last {fmt(lat['last_state_ms'])})"
        by = lat["detected_by"].split(":")[0] + ": " + (lat["detected_by"].split(" ")[1:2] or [""])[0]
        probe = r.get("probe") or {}
        cross = f"{fmt(probe.get('detected_ms'))}, {fmt(probe.get('zero_ms'))}"
        lines.append(
            f"| {r['fault']} | {r['mode']} | {fmt(lat['detected_ms'])} | {by} | {zero} | {cross} | {r['outcome']} "
            f"| {r['exit_code']} | {r['source']} |"
        )
    return "\n".join(lines)


def write_report(rows: list[dict], path: Path) -> None:
    path.write_text(json.dumps(rows, indent=2) + "\n")
