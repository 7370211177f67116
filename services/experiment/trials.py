"""One trial of the paper's experiment: a compose run with a method, a step height and a seeded start,
and the figures the paper reports, measured while the vehicle passes the step.

The passing window runs from the tick the leading wheel's rim reaches the step face to
the tick the trailing wheel's rim is past it (or the run's end, if it never gets there),
from ground truth. Peak slip is the highest eq. (6) slip of any wheel in the window;
overall slip is the mean over the window of the mean over the wheels.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from services.recorder.inspect import Recording, read
from services.vehicle import load_vehicle, wheel_positions
from stack import inprocess
from stack.compose import Compose, load

START_POSITION_SIGMA = 0.01  # m: seeded start offsets, since outcomes near the limit are chaotic
START_YAW_SIGMA = 0.02  # rad
TIME_LIMIT_S = 20.0  # s: a climb that works takes under 10 s at 0.25 m/s
FIGURE_EVERY = 4  # ticks between the points kept for figures


@dataclass(frozen=True)
class Trial:
    method: str
    height: float  # m
    seed: int
    direction: str = "forward"

    @property
    def name(self) -> str:
        return f"{self.method}-{round(self.height * 1000)}mm-{self.direction}-seed{self.seed}"

    def sets(self) -> list[str]:
        return [
            f"estimator.method={self.method}",
            f"scene.step_height={self.height}",
            f"scene.direction={self.direction}",
            f"seed={self.seed}",
            f"scene.start.position_sigma={START_POSITION_SIGMA}",
            f"scene.start.yaw_sigma={START_YAW_SIGMA}",
            f"supervisor.time_limit_s={TIME_LIMIT_S}",
        ]


def compose_for(compose_file: Path, trial: Trial, extra: list[str] = ()) -> Compose:
    return load(compose_file, [*trial.sets(), *extra])


def run_trial(job: tuple[Path, Path, Trial, list[str]]) -> dict[str, Any]:
    """In-process run of one trial (a top-level function, so a process pool can call it)."""
    compose_file, out, trial, extra = job
    compose = compose_for(compose_file, trial, extra)
    run_dir = out / "runs" / trial.name
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "compose.json").write_text(compose.model_dump_json(indent=2))
    inprocess.run(compose, run_dir)
    return measure(trial, compose, run_dir)


def measure(trial: Trial, compose: Compose, run_dir: Path) -> dict[str, Any]:
    summary = json.loads((run_dir / "summary.json").read_text())
    rec = read(run_dir / "recording.rrd")
    lo, hi = passing_window(rec, compose)
    n = len(summary["wheels"])
    slips = [rec.scalar(f"/wheels/{i}/slip") for i in range(n)]
    ticks = [k for k in sorted(slips[0]) if lo <= k <= hi and all(k in s for s in slips)]
    peaks = [max((s[k][1] for k in ticks), default=0.0) for s in slips]
    overall = sum(sum(s[k][1] for s in slips) / n for k in ticks) / len(ticks) if ticks else 0.0
    xs, zs = rec.scalar("/body/x"), rec.scalar("/body/z")
    keep = sorted(slips[0])[::FIGURE_EVERY]
    return {
        "trial": asdict(trial),
        "name": trial.name,
        "run_dir": str(run_dir),
        "climbed": summary["climbed"],
        "time_s": summary["duration_s"],
        "trajectory_hash": summary["trajectory_hash"],
        "window_ticks": [lo, hi],
        "peak_slip": max(peaks),
        "peak_slip_per_wheel": peaks,
        "mean_slip": overall,
        "c_mean": summary["c"]["mean"],
        "c_min": summary["c"]["min"],
        "figure": {
            "t": [slips[0][k][0] for k in keep],
            "slip": [[s[k][1] if k in s else 0.0 for k in keep] for s in slips],
            "track": track(xs, zs),
        },
    }


def passing_window(rec: Recording, compose: Compose) -> tuple[int, int]:
    vehicle = load_vehicle(compose.vehicle)
    scene = compose.scene
    sign = -1.0 if scene.get("direction") == "backward" else 1.0
    face = float(scene.get("step_distance", 0.6))
    radius = max(w.radius for w in vehicle.wheels)
    along = [sign * p[0] for p in wheel_positions(vehicle)]
    lead, trail = max(along) + radius, min(along) - radius
    xs = rec.scalar("/body/x")
    ticks = sorted(xs)
    if not ticks:
        return 0, -1
    travel = {k: sign * xs[k][1] for k in ticks}
    start = next((k for k in ticks if travel[k] + lead >= face), ticks[-1])
    end = next((k for k in ticks if k >= start and travel[k] + trail >= face), ticks[-1])
    return start, end


def track(xs: dict[int, tuple[float, float]], zs: dict[int, tuple[float, float]], every_s: float = 0.3) -> list:
    """The body's (x, z) every 0.3 s, as in the paper's Fig. 4."""
    out, next_t = [], 0.0
    for k in sorted(xs):
        t = xs[k][0]
        if t + 1e-9 >= next_t and k in zs:
            out.append([xs[k][1], zs[k][1]])
            next_t += every_s
    return out
