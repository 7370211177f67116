"""One trial of the paper's experiment: the base process set with a method, a step height and a seeded
start, run in one process, and what it measured.

A trial is self-contained (the resolved compose and the vehicle file's text travel with it), so a
worker of a cluster on another machine needs only the code; its run directory is a temporary one,
removed after the summary is read, unless the trial is one whose figures the report draws.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from lab.inspect import read
from lab.methods import METHODS
from stack import inprocess
from stack.compose import Compose, load

START_POSITION_SIGMA = 0.01  # m: seeded start offsets, since outcomes near the limit are chaotic
START_YAW_SIGMA = 0.02  # rad
TIME_LIMIT_S = 15.0  # s: a climb that works takes under 10 s at 0.25 m/s
STALL_S = 3.0  # s without progress ends a trial as failed (supervisor.stall_s)
FIGURE_EVERY = 4  # ticks between the points kept for figures


IN_TRIAL = ("inspect.py", "methods.py", "trials.py")  # the lab's modules a trial runs and measures with


def _code_hash() -> bytes:
    """SHA-256 over every Python source a trial runs, in path order: the runtime, the services, the
    schemas and the lab's trial modules; the lab's planning and reporting run around the trials."""
    root = Path(__file__).resolve().parents[1]
    lab = [root / "lab" / name for name in IN_TRIAL]
    h = hashlib.sha256()
    for path in sorted([*(p for pkg in ("services", "stack", "schemas") for p in (root / pkg).rglob("*.py")), *lab]):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.digest()


CODE = _code_hash()


@dataclass(frozen=True)
class Trial:
    method: str
    height: float  # m
    seed: int
    direction: str = "forward"
    keep: bool = False  # keep the run's files and its figure data

    @property
    def name(self) -> str:
        return f"{self.method}-{round(self.height * 1000)}mm-{self.direction}-seed{self.seed}"

    def sets(self) -> list[str]:
        return [
            *METHODS[self.method].sets,
            f"scene.step_height={self.height}",
            f"scene.direction={self.direction}",
            f"seed={self.seed}",
            f"scene.start.position_sigma={START_POSITION_SIGMA}",
            f"scene.start.yaw_sigma={START_YAW_SIGMA}",
            f"supervisor.time_limit_s={TIME_LIMIT_S}",
            f"supervisor.stall_s={STALL_S}",
        ]


@dataclass(frozen=True)
class Job:
    """What a worker needs: the trial's resolved compose (vehicle path left out), the vehicle file's
    text, and where to keep the files of a kept trial."""

    trial: Trial
    compose_json: str
    vehicle_yaml: str
    keep_dir: str | None

    @property
    def key(self) -> str:
        """The trial's config hash, with the code's: its result is cached under it, and a change to any
        default or model in the code runs the trial again instead of reusing what older code measured."""
        h = hashlib.sha256(CODE + b"\0" + self.compose_json.encode() + b"\0" + self.vehicle_yaml.encode())
        return h.hexdigest()[:20]


def job_for(compose_file: Path, vehicle_file: Path | None, trial: Trial, out: Path) -> Job:
    compose = load(compose_file, [*trial.sets(), *([] if trial.keep else ["recorder.file=null"])])
    vehicle = Path(vehicle_file or compose.vehicle)
    bare = compose.model_copy(update={"vehicle": None})
    keep = str(out / "runs" / trial.name) if trial.keep else None
    return Job(trial, bare.model_dump_json(), vehicle.read_text(), keep)


def run_job(job: Job) -> dict[str, Any]:
    """Run one trial in this process (a top-level function, so a cluster's worker can call it)."""
    scratch = Path(tempfile.mkdtemp(prefix="holostep-trial-"))
    try:
        vehicle = scratch / "vehicle.yaml"
        vehicle.write_text(job.vehicle_yaml)
        compose = Compose.model_validate_json(job.compose_json).model_copy(update={"vehicle": str(vehicle)})
        run_dir = Path(job.keep_dir) if job.keep_dir else scratch / "run"
        run_dir.mkdir(parents=True, exist_ok=True)
        inprocess.run(compose, run_dir)
        return measure(job.trial, run_dir, figures=job.keep_dir is not None)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def measure(trial: Trial, run_dir: Path, figures: bool) -> dict[str, Any]:
    summary = json.loads((run_dir / "summary.json").read_text())
    out = {
        "trial": asdict(trial),
        "name": trial.name,
        "climbed": summary["climbed"],
        "time_s": summary["duration_s"],
        "trajectory_hash": summary["trajectory_hash"],
        "slip": summary["slip"],
        "track": summary.get("track"),
        "c_mean": summary["c"]["mean"],
        "c_min": summary["c"]["min"],
        "c_below_1": summary["c"]["fraction_below_1"],
    }
    if figures:
        out["run_dir"] = str(run_dir)
        out["figure"] = figure(run_dir, len(summary["wheels"]))
    return out


def figure(run_dir: Path, n: int) -> dict[str, Any]:
    """Per wheel slip over time and the body's track every 0.3 s: the paper's Fig. 3 and 4."""
    rec = read(run_dir / "recording.rrd")
    slips = [rec.scalar(f"/wheels/{i}/slip") for i in range(n)]
    keep = sorted(slips[0])[::FIGURE_EVERY]
    return {
        "t": [slips[0][k][0] for k in keep],
        "slip": [[s[k][1] if k in s else 0.0 for k in keep] for s in slips],
        "track": track(rec.scalar("/body/x"), rec.scalar("/body/z")),
    }


def track(xs: dict[int, tuple[float, float]], zs: dict[int, tuple[float, float]], every_s: float = 0.3) -> list:
    """The body's (x, z) every 0.3 s, as in the paper's Fig. 4."""
    out, next_t = [], 0.0
    for k in sorted(xs):
        t = xs[k][0]
        if t + 1e-9 >= next_t and k in zs:
            out.append([xs[k][1], zs[k][1]])
            next_t += every_s
    return out
