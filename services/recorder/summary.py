"""A run's summary from its messages: climbed or not, slip per wheel (eq. 6), c, and a trajectory hash.

Pure, so the recorder, the in-process run and `holostep inspect` (reading the `.rrd`
back) compute it the same way. The hash is taken per wheel in tick order, so it does
not depend on how messages of different keys interleaved on the way.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

from services.pose import line_offset
from services.recorder.slip_metrics import EPISODE_SLIP, WheelInfo, slip_figures


def wheel_line(tick: int, angle: float, omega: float, load: float) -> bytes:
    return f"{tick}:{angle!r}:{omega!r}:{load!r};".encode()


def combine(per_wheel: list[str]) -> str:
    return hashlib.sha256("".join(per_wheel).encode()).hexdigest()[:16]


@dataclass
class RunSummary:
    """Kept per tick and cut at the tick the run finished on: a distributed run's nodes take a
    tick or two to stall after the finish, the in-process run none, and both must agree."""

    n_wheels: int
    wheel_names: list[str] = field(default_factory=list)
    wheel_info: list[WheelInfo] | None = None  # for the filtered slip figures; None: unfiltered only
    peak_grip_slip: float | None = None
    wheel_rows: list[dict[int, bytes]] = field(default_factory=list)
    omega_rows: list[dict[int, float]] = field(default_factory=list)
    body_rows: dict[int, tuple[float, list[float] | None]] = field(default_factory=dict)
    contact_rows: dict[int, tuple[list[float], float]] = field(default_factory=dict)  # normal forces, body vx
    c_rows: dict[int, float] = field(default_factory=dict)
    place_rows: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # x, y, yaw
    finished: dict[str, Any] | None = None
    finished_tick: int | None = None
    faults: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.wheel_rows = [{} for _ in range(self.n_wheels)]
        self.omega_rows = [{} for _ in range(self.n_wheels)]
        if self.wheel_info is not None:
            self.wheel_names = [w.name for w in self.wheel_info]
        if not self.wheel_names:
            self.wheel_names = [str(i) for i in range(self.n_wheels)]

    def wheel_state(self, tick: int, wheel: int, angle: float, omega: float, load: float) -> None:
        if 0 <= wheel < self.n_wheels:
            self.wheel_rows[wheel][tick] = wheel_line(tick, angle, omega, load)
            self.omega_rows[wheel][tick] = omega

    def body(
        self,
        tick: int,
        t: float,
        slip_ratio: list[float] | None,
        contact_forces: list[float] | None = None,
        vx: float | None = None,
        place: tuple[float, float, float] | None = None,
    ) -> None:
        """A plant tick; slip and place (x, y, yaw) only where there is ground truth (a sim; hardware has none)."""
        self.body_rows[tick] = (t, list(slip_ratio) if slip_ratio is not None else None)
        if place is not None:
            self.place_rows[tick] = place
        if contact_forces is not None and vx is not None and len(contact_forces) == self.n_wheels:
            self.contact_rows[tick] = (list(contact_forces), vx)

    def estimate(self, tick: int, c: float) -> None:
        self.c_rows[tick] = c

    def event(self, kind: str, level: str, source: str, text: str, tick: int | None, data: dict[str, Any]) -> None:
        if kind == "run.finished" and self.finished is None:
            self.finished = dict(data)
            self.finished_tick = tick
        if level in ("error", "critical"):
            self.faults.append(f"{source}: {kind} {text}".rstrip())

    def _kept(self, tick: int) -> bool:
        return self.finished_tick is None or tick <= self.finished_tick

    def result(self) -> dict[str, Any]:
        fin = self.finished or {}
        ticks = sorted(t for t in self.body_rows if self._kept(t))
        slips = [row for t in ticks if (row := self.body_rows[t][1]) is not None]
        peaks = [max((row[i] for row in slips), default=None) for i in range(self.n_wheels)]
        means = [sum(row[i] for row in slips) / len(slips) if slips else None for i in range(self.n_wheels)]
        cs = [self.c_rows[t] for t in sorted(self.c_rows) if self._kept(t)]
        wheels = [
            {"name": name, "peak_slip": peaks[i], "mean_slip": means[i]} for i, name in enumerate(self.wheel_names)
        ]
        if self.wheel_info is not None:
            for row, info in zip(wheels, self.wheel_info, strict=True):
                row.update(group=info.group, radius=info.radius, forward_ratio=info.forward_ratio)
        hashes = []
        for rows in self.wheel_rows:
            h = hashlib.sha256()
            for tick in sorted(rows):
                if self._kept(tick):
                    h.update(rows[tick])
            hashes.append(h.hexdigest())
        return {
            "climbed": bool(fin.get("climbed", False)),
            "ok": bool(fin.get("ok", False)),
            "finished": self.finished is not None,
            "duration_s": self.body_rows[ticks[-1]][0] if ticks else 0.0,
            "ticks": len(ticks),
            "faults": list(self.faults),
            "wheels": wheels,  # peak_slip, mean_slip: unfiltered, every tick of every wheel
            "peak_grip_slip": self.peak_grip_slip,
            "slip": self._filtered(ticks),
            "c": {
                "min": min(cs) if cs else None,
                "mean": sum(cs) / len(cs) if cs else None,
                "fraction_below_1": sum(c < 1.0 for c in cs) / len(cs) if cs else None,
            },
            "track": self._track(ticks),
            "trajectory_hash": combine(hashes),
        }

    def _track(self, ticks: list[int]) -> dict[str, float] | None:
        """How far the body left the line it started on: what decides a climb when the heading drifts."""
        places = [self.place_rows[t] for t in ticks if t in self.place_rows]
        if not places:
            return None
        x0, y0, psi0 = places[0]
        return {
            "max_offset_m": max(abs(line_offset((x0, y0), psi0, x, y)) for x, y, _ in places),
            "max_heading_error_rad": max(abs(math.remainder(psi - psi0, math.tau)) for _, _, psi in places),
        }

    def _filtered(self, ticks: list[int]) -> dict[str, Any] | None:
        """services.recorder.slip_metrics over the ticks that have every input it needs."""
        if self.wheel_info is None or self.peak_grip_slip is None:
            return None
        rows = [
            k
            for k in ticks
            if self.body_rows[k][1] is not None and k in self.contact_rows and all(k in o for o in self.omega_rows)
        ]
        return slip_figures(
            [self.body_rows[k][0] for k in rows],
            [self.body_rows[k][1] for k in rows],
            [self.contact_rows[k][0] for k in rows],
            [[o[k] for o in self.omega_rows] for k in rows],
            [self.contact_rows[k][1] for k in rows],
            self.wheel_info,
            self.peak_grip_slip,
        )


def render(result: dict[str, Any]) -> str:
    """The table a person reads at the end of a run."""
    c = result["c"]
    lines = [
        f"climbed: {'yes' if result['climbed'] else 'no'}   finished: {'yes' if result['finished'] else 'no'}"
        f"   time: {result['duration_s']:.3f} s   ticks: {result['ticks']}",
        f"{'wheel':<16}{'peak slip':>10}{'mean slip':>11}   (unfiltered)",
    ]
    for w in result["wheels"]:
        if w["peak_slip"] is None:
            lines.append(f"{w['name']:<16}{'n/a':>10}{'n/a':>11}   (no ground truth)")
        else:
            lines.append(f"{w['name']:<16}{100 * w['peak_slip']:>9.1f}%{100 * w['mean_slip']:>10.1f}%")
    if (slip := result.get("slip")) is not None:
        for name, label in (("contact", "contact-point v"), ("body", "body speed v, eq. (6)")):
            f = slip[name]
            groups = "  ".join(f"{g} {_pct(v)}" for g, v in f["per_group"].items())
            lines.append(
                f"slip, wheels in contact and turning, {label}: peak {_pct(f['peak_contact'])}  "
                f"mean |S| {_pct(f['mean_abs'])}  per group: {groups}"
            )
        peaks = ", ".join(f"{_pct(e['peak'])} at {e['peak_s']:.1f} s" for e in slip["contact"]["episodes"])
        lines.append(f"slip peaks above {_pct(EPISODE_SLIP)} (contact-point v): {len(slip['contact']['episodes'])}"
                     f"{': ' + peaks if peaks else ''}")  # fmt: skip
    if (track := result.get("track")) is not None:
        lines.append(
            f"off the start line: at most {100 * track['max_offset_m']:.1f} cm, "
            f"{math.degrees(track['max_heading_error_rad']):.1f} deg of heading"
        )
    if (rt := result.get("realtime")) is not None:
        late = {n: v["missed"] + v["skipped"] for n, v in rt["per_node"].items()}
        worst = ", ".join(f"{n} {k}" for n, k in late.items() if k)
        lines.append(
            f"realtime: {rt['missed']} periods started late (the plant's clock), {rt['skipped']} triggers skipped "
            f"for newer ones" + (f" ({worst})" if worst else "")
        )
    if c["min"] is not None:
        below = 100 * c["fraction_below_1"]
        lines.append(f"c: min {c['min']:.3f}  mean {c['mean']:.3f}  below 1 for {below:.1f}% of ticks")
    for fault in result["faults"]:
        lines.append(f"fault: {fault}")
    lines.append(f"trajectory_hash: {result['trajectory_hash']}")
    return "\n".join(lines)


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.1f}%"


def dumps(result: dict[str, Any]) -> str:
    return json.dumps(result, indent=2, sort_keys=True)
