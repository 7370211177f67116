"""`holostep inspect`: a recording read back with Rerun's own reader, summarised and plotted.

The slip figures and the trajectory hash are recomputed from the logged series, not
copied from the recorder's summary, so agreement with the launcher's printout checks
the recording itself.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from services.recorder.slip_metrics import WheelInfo
from services.recorder.summary import RunSummary, render

_WHEEL = re.compile(r"^/wheels/(\d+)/(\w+)$")


class RecordingError(Exception):
    """Not a readable holostep recording: a user-facing one-line error."""


@dataclass
class Recording:
    series: dict[str, dict[int, tuple[float, float]]] = field(default_factory=lambda: defaultdict(dict))
    texts: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    events: list[tuple[str, str]] = field(default_factory=list)  # (level, text)
    event_walls: list[float | None] = field(default_factory=list)  # wall time of each event, s since the epoch
    walls: dict[str, dict[int, float]] = field(default_factory=lambda: defaultdict(dict))  # entity -> tick -> s

    def scalar(self, entity: str) -> dict[int, tuple[float, float]]:
        """tick -> (sim_time s, value)."""
        return self.series.get(entity, {})


def read(path: Path) -> Recording:
    import rerun.chunk as rc

    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    try:
        reader = rc.RrdReader(path)
        chunks = list(reader.stream())
    except Exception as exc:  # the reader raises its own types for truncated or foreign files
        raise RecordingError(f"{path}: not a readable .rrd ({exc})") from None
    rec = Recording()
    for chunk in chunks:
        entity = chunk.entity_path
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" in names and "tick" in names:
            ticks = batch.column("tick").to_pylist()
            times = batch.column("sim_time").cast("int64").to_pylist() if "sim_time" in names else [0] * len(ticks)
            values = batch.column("Scalars:scalars").to_pylist()
            target = rec.series[entity]
            for tick, t_ns, v in zip(ticks, times, values, strict=True):
                target[tick] = (t_ns / 1e9, v[0])
            if "wall_time" in names:
                walls = rec.walls[entity]
                for tick, w_ns in zip(ticks, batch.column("wall_time").cast("int64").to_pylist(), strict=True):
                    walls[tick] = w_ns / 1e9
        elif "TextDocument:text" in names:
            rec.texts[entity].extend(t[0] for t in batch.column("TextDocument:text").to_pylist())
        elif "TextLog:text" in names:
            levels = batch.column("TextLog:level").to_pylist()
            n = len(levels)
            walls = batch.column("wall_time").cast("int64").to_pylist() if "wall_time" in names else [None] * n
            for level, text, w_ns in zip(levels, batch.column("TextLog:text").to_pylist(), walls, strict=True):
                rec.events.append(((level or [""])[0], text[0]))
                rec.event_walls.append(w_ns / 1e9 if w_ns is not None else None)
    return rec


def summarise(rec: Recording) -> dict[str, Any]:
    stored = json.loads(rec.texts["/summary"][-1]) if rec.texts.get("/summary") else {}
    stored_wheels = stored.get("wheels", [])
    names = [w["name"] for w in stored_wheels]
    n = len(names) or 1 + max((int(m.group(1)) for e in rec.series if (m := _WHEEL.match(e))), default=-1)
    info = None
    if stored_wheels and all("forward_ratio" in w for w in stored_wheels):
        info = [WheelInfo(w["name"], w["group"], w["radius"], w["forward_ratio"]) for w in stored_wheels]
    summary = RunSummary(n, names, wheel_info=info, peak_grip_slip=stored.get("peak_grip_slip"))
    for i in range(n):
        angle, omega, load = (rec.scalar(f"/wheels/{i}/{k}") for k in ("angle", "omega", "load"))
        for tick in sorted(angle):
            summary.wheel_state(tick, i, angle[tick][1], omega[tick][1], load[tick][1])
    slips = [rec.scalar(f"/wheels/{i}/slip") for i in range(n)]
    normals = [rec.scalar(f"/wheels/{i}/normal_force") for i in range(n)]
    vx = rec.scalar("/body/vx")
    xs, ys, yaws = (rec.scalar(f"/body/{k}") for k in ("x", "y", "yaw"))
    for tick, (t, _) in sorted(rec.scalar("/body/pitch").items()):  # one row per body state
        row = [s[tick][1] for s in slips if tick in s]
        forces = [f[tick][1] for f in normals if tick in f]
        place = (xs[tick][1], ys[tick][1], yaws[tick][1]) if tick in xs and tick in ys and tick in yaws else None
        summary.body(
            tick,
            t,
            row if len(row) == n else None,
            forces if len(forces) == n else None,
            vx.get(tick, (0, None))[1],
            place,
        )
    for tick, (_, c) in sorted(rec.scalar("/estimator/c").items()):
        summary.estimate(tick, c)
    for level, text in rec.events:
        if level in ("ERROR", "CRITICAL"):
            summary.faults.append(text)
    if rec.texts.get("/run/finished"):
        finished = json.loads(rec.texts["/run/finished"][-1])
        summary.finished_tick = finished.pop("tick")
        summary.finished = finished
    result = summary.result()
    result["messages"] = stored.get("messages", {})
    result["gaps"] = stored.get("gaps")
    result["gaps_per_key"] = stored.get("gaps_per_key", {})
    result["recorder_closed"] = bool(stored)
    return result


def table(result: dict[str, Any]) -> str:
    lines = [render(result)]
    gaps = result["gaps"]
    lines.append(f"gaps: {gaps if gaps is not None else 'unknown (the recorder did not close the file)'}")
    if result["messages"]:
        lines.append(f"{'key':<32}{'messages':>10}{'gaps':>6}")
        for key, count in result["messages"].items():
            lines.append(f"{key:<32}{count:>10}{result['gaps_per_key'].get(key, 0):>6}")
    return "\n".join(lines)


def pyplot() -> Any:
    """matplotlib without a display; imported late, since most commands draw nothing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path, dpi: int = 120) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def plot(rec: Recording, result: dict[str, Any], out: Path) -> list[Path]:
    """PNGs like the paper's Fig. 3 (slip per wheel over time) and Fig. 4 (the body's track)."""
    plt = pyplot()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, w in enumerate(result["wheels"]):
        s = rec.scalar(f"/wheels/{i}/slip")
        ticks = sorted(s)
        ax.plot([s[k][0] for k in ticks], [100 * s[k][1] for k in ticks], lw=0.9, label=w["name"])
    ax.set(xlabel="time (s)", ylabel="slip ratio (%)", title="Slip ratio per wheel (eq. 6)", ylim=(-20, 105))
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize=8)
    written.append(save(fig, out / "fig3_slip.png"))

    xs, zs = rec.scalar("/body/x"), rec.scalar("/body/z")
    if xs:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        ticks = sorted(xs)
        ax.plot([xs[k][1] for k in ticks], [zs[k][1] for k in ticks], color="0.6", lw=0.8)
        every, next_t, px, pz = 0.3, 0.0, [], []
        for k in ticks:
            if xs[k][0] + 1e-9 >= next_t:
                px.append(xs[k][1])
                pz.append(zs[k][1])
                next_t += every
        ax.plot(px, pz, "o", color="tab:red", ms=4, label="body, every 0.3 s")
        ax.set(xlabel="x (m)", ylabel="z (m)", title="Body track (Fig. 4)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        written.append(save(fig, out / "fig4_track.png"))
    return written
