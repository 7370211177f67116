"""`holostep experiment paper`: the paper's two experiments for every estimator method, and the report.

Run A: the 125 mm step at 0.25 m/s, K seeded starts per method: peak and overall slip
while passing the step (medians over the starts). Run B: the highest step each method
climbs, sweeping the height in 5 mm steps from 125 mm (up while it climbs, until two
heights in a row fail; down if 125 mm already fails); a height counts as climbed when
at least two thirds of its K runs end on top, upright, within the time limit.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import shlex
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args

from services.estimator.core import Method
from services.experiment.trials import Trial, compose_for, measure, run_trial
from stack.compose import load

METHODS: tuple[str, ...] = get_args(Method)  # every estimator method, in the order they are reported
PAPER = {
    "standard": {"peak_slip": 1.0, "mean_slip": None, "max_step_m": 0.125},
    "proposed": {"peak_slip": 0.68, "mean_slip": 0.37, "max_step_m": 0.182},
}
WHEEL_DIAMETER_M = 0.132
RUN_A_HEIGHT = 0.125
SWEEP_STEP = 0.005
SWEEP_MIN, SWEEP_MAX = 0.050, 0.300


@dataclass
class Progress:
    """A one-line progress bar on stderr; the sweep's total is not known ahead, so it grows."""

    total: int = 0
    done: int = 0
    started: float = field(default_factory=time.monotonic)
    label: str = ""

    def add(self, n: int) -> None:
        self.total += n
        self.show()

    def tick(self, label: str) -> None:
        self.done += 1
        self.label = label
        self.show()

    def show(self) -> None:
        width = 30
        filled = int(width * self.done / self.total) if self.total else 0
        elapsed = time.monotonic() - self.started
        line = (
            f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs  {elapsed:5.0f} s  {self.label}"
        )
        print(line[:120].ljust(120), end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        print(file=sys.stderr)


class Runner:
    """Runs trials in-process on a pool (one worker per core) or as distributed runs, one at a time."""

    def __init__(self, compose_file: Path, out: Path, inprocess: bool, jobs: int, progress: Progress) -> None:
        self.compose_file = compose_file
        self.out = out
        self.inprocess = inprocess
        self.progress = progress
        ctx = multiprocessing.get_context("spawn")
        self.pool = ctx.Pool(jobs) if inprocess and jobs > 1 else None
        self.cache: dict[Trial, dict[str, Any]] = {}

    def run(self, trials: list[Trial]) -> list[dict[str, Any]]:
        todo = [t for t in dict.fromkeys(trials) if t not in self.cache]
        self.progress.add(len(todo))
        if self.inprocess:
            jobs = [(self.compose_file, self.out, t, []) for t in todo]
            results = self.pool.imap(run_trial, jobs) if self.pool else map(run_trial, jobs)
        else:
            results = (self.distributed(t, self.out / "runs" / t.name) for t in todo)
        for trial, result in zip(todo, results, strict=True):
            self.cache[trial] = result
            self.progress.tick(f"{trial.name}: {'climbed' if result['climbed'] else 'failed'}")
        return [self.cache[t] for t in trials]

    def distributed(self, trial: Trial, run_dir: Path) -> dict[str, Any]:
        cmd = [sys.executable, "-m", "stack.cli", "up", str(self.compose_file), "--run-dir", str(run_dir)]
        for s in trial.sets():
            cmd += ["--set", s]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if not (run_dir / "summary.json").is_file():
            raise RuntimeError(
                f"distributed run {trial.name} left no summary (exit {res.returncode}): {res.stdout[-500:]}"
            )
        return measure(trial, compose_for(self.compose_file, trial), run_dir)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool.join()


def climbed_at(results: list[dict[str, Any]]) -> bool:
    return sum(r["climbed"] for r in results) >= math.ceil(2 * len(results) / 3)


def sweep(runner: Runner, methods: list[str], runs: int, direction: str) -> dict[str, dict[str, Any]]:
    """All methods' sweeps advance together, so each round fills the pool."""
    state = {m: {"h": RUN_A_HEIGHT, "dir": 0, "best": None, "fails": 0, "heights": {}} for m in methods}
    while active := [m for m, s in state.items() if s["dir"] is not None]:
        trials = {
            m: [Trial(m, round(state[m]["h"], 3), seed, direction) for seed in range(1, runs + 1)] for m in active
        }
        results = runner.run([t for ts in trials.values() for t in ts])
        by_trial = dict(zip([t for ts in trials.values() for t in ts], results, strict=True))
        for m in active:
            s = state[m]
            ok = climbed_at([by_trial[t] for t in trials[m]])
            s["heights"][s["h"]] = [by_trial[t]["climbed"] for t in trials[m]]
            if s["dir"] == 0:
                s["dir"] = 1 if ok else -1
            if s["dir"] == 1:
                if ok:
                    s["best"], s["fails"] = s["h"], 0
                else:
                    s["fails"] += 1
                if s["fails"] >= 2 or s["h"] + SWEEP_STEP > SWEEP_MAX + 1e-9:
                    s["dir"] = None
            elif ok or s["h"] - SWEEP_STEP < SWEEP_MIN - 1e-9:
                s["best"] = s["h"] if ok else None
                s["dir"] = None
            if s["dir"] is not None:
                s["h"] = round(s["h"] + s["dir"] * SWEEP_STEP, 3)
    return {m: {"max_step_m": s["best"], "heights": dict(sorted(s["heights"].items()))} for m, s in state.items()}


def experiment(
    compose_file: Path,
    out: Path,
    runs: int,
    methods: list[str],
    inprocess: bool,
    direction: str,
    jobs: int,
    command: str,
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress()
    runner = Runner(compose_file, out, inprocess, jobs, progress)
    try:
        run_a = {
            m: runner.run([Trial(m, RUN_A_HEIGHT, seed, direction) for seed in range(1, runs + 1)]) for m in methods
        }
        run_b = sweep(runner, methods, runs, direction)
        twins = distributed_twins(runner, compose_file, out, methods, direction) if inprocess else {}
    finally:
        runner.close()
        progress.close()
    table = {
        m: {
            "peak_slip": statistics.median(r["peak_slip"] for r in run_a[m]),
            "mean_slip": statistics.median(r["mean_slip"] for r in run_a[m]),
            "max_step_m": run_b[m]["max_step_m"],
            "climbed_125mm": sum(r["climbed"] for r in run_a[m]),
            "runs": runs,
        }
        for m in methods
    }
    result = {
        "table": table,
        "run_a": run_a,
        "run_b": run_b,
        "twins": twins,
        "command": command,
        "direction": direction,
        "runs": runs,
        "inprocess": inprocess,
        "step_distance": float(load(compose_file).scene.get("step_distance", 0.6)),
    }
    (out / "results.json").write_text(json.dumps(strip_figures(result), indent=2, sort_keys=True) + "\n")
    from services.experiment.report import write_report

    write_report(out, result)
    return result


def distributed_twins(runner: Runner, compose_file: Path, out: Path, methods: list[str], direction: str) -> dict:
    """One distributed run per method beside its in-process twin: the hashes must match."""
    twins = {}
    for m in methods:
        trial = Trial(m, RUN_A_HEIGHT, 1, direction)
        dist = runner.distributed(trial, out / "runs" / f"{trial.name}-distributed")
        inproc = runner.cache[trial]
        twins[m] = {
            "trial": trial.name,
            "inprocess_hash": inproc["trajectory_hash"],
            "distributed_hash": dist["trajectory_hash"],
            "equal": inproc["trajectory_hash"] == dist["trajectory_hash"],
        }
    return twins


def strip_figures(result: dict[str, Any]) -> dict[str, Any]:
    def clean(r: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in r.items() if k != "figure"}

    return {**result, "run_a": {m: [clean(r) for r in rs] for m, rs in result["run_a"].items()}}


def command_line(argv: list[str]) -> str:
    return "holostep " + " ".join(shlex.quote(a) for a in argv)
