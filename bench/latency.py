"""Realtime loop latency of the whole default set: from the plant publishing a tick to every drive
command for that tick arriving back at the plant, p50 / p99 / max, and missed deadlines (a tick
whose commands were not all back within one control period, or never came).

`holostep up compose/flat.yaml --set mode=realtime` at each rate for --seconds of wall time; the
plant's runner measures each tick (stack/latency.py) and writes `stats/sim.json` in the run dir,
which this script reads. `--variant NAME=KEY=VALUE,...` adds a set of overrides measured beside the
default, alternating, `--reps` times each (e.g. the slower supervisor and estimator of
docs/performance.md). Prints one JSON line per rate and variant: medians over the reps, and each rep.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose/flat.yaml"


def one_run(hz: int, seconds: float, run_dir: Path, extra: list[str]) -> dict:
    sets = [
        "mode=realtime",
        f"rates.control_hz={hz}",
        f"supervisor.duration_s={seconds}",
        "supervisor.ramp_s=0.2",
        *extra,
    ]
    cmd = [sys.executable, "-m", "stack.cli", "up", str(COMPOSE), "--run-dir", str(run_dir)]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=seconds + 120)
    stats = json.loads((run_dir / "stats" / "sim.json").read_text())
    out = {"control_hz": hz, "seconds": seconds, **stats["loop_latency"]}
    if proc.returncode != 0:  # a run that stopped on a fault is a result too: say why, keep its figures
        why = [line for line in proc.stdout.splitlines() if line.startswith("holostep:")]
        out.update(exit=proc.returncode, why=why[-2:])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="200,500", help="control rates, Hz")
    ap.add_argument("--seconds", type=float, default=60.0, help="wall-clock seconds per run")
    ap.add_argument("--reps", type=int, default=1, help="runs per rate and variant, alternating")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=SETS", help="comma-separated --sets")
    args = ap.parse_args()
    variants = {"default": []}
    for v in args.variant:
        name, _, sets = v.partition("=")
        variants[name] = [s for s in sets.split(",") if s]
    with tempfile.TemporaryDirectory() as tmp:
        for hz in (int(r) for r in args.rates.split(",")):
            runs: dict[str, list[dict]] = {name: [] for name in variants}
            for rep in range(args.reps):
                for name, extra in variants.items():
                    runs[name].append(one_run(hz, args.seconds, Path(tmp) / f"rt-{hz}-{name}-{rep}", extra))
            for name, got in runs.items():
                med = {
                    k: statistics.median(r[k] for r in got) for k in ("missed_deadlines", "p50_us", "p99_us", "max_us")
                }
                med["failed_runs"] = sum("exit" in r for r in got)
                out = {**got[0], **med} if len(got) == 1 else {"control_hz": hz, **med, "runs": got}
                print(json.dumps({"variant": name, "sets": variants[name], **out}), flush=True)


if __name__ == "__main__":
    main()
