"""How long a process of the set goes unscheduled on a loaded host, and whether the Zenoh lease
survives it: what `timeouts.lease_s` is chosen from (docs/reliability.md, The lease).

Starts `--busy` busy-loop processes, then `--runs` times `holostep up FILE --secure` at the given
lease, with `--probes` stall probes beside each run: processes that sleep 1 ms at a time and
record how much later than asked each wake-up came (the longest such gap is the longest time a
ready process of this priority waited for a core). A lost liveliness token ends a run with
`fault.node_lost`; the run's hash says whether the lockstep trajectory was still the same.
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE_SLEEP_S = 0.001


def busy() -> None:
    while True:
        pass


def probe(stop, out) -> None:
    worst = 0.0
    while not stop.is_set():
        asked = time.monotonic()
        time.sleep(PROBE_SLEEP_S)
        worst = max(worst, time.monotonic() - asked - PROBE_SLEEP_S)
    out.put(worst)


def one_run(file: str, lease_s: float, probes: int, run_dir: Path) -> dict:
    stop, out = mp.Event(), mp.Queue()
    watchers = [mp.Process(target=probe, args=(stop, out), daemon=True) for _ in range(probes)]
    for w in watchers:
        w.start()
    cmd = [sys.executable, "-m", "stack.cli", "up", file, "--secure", "--run-dir", str(run_dir)]
    cmd += ["--set", f"timeouts.lease_s={lease_s:g}"]
    started = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - started
    stop.set()
    stalls = [out.get(timeout=30) for _ in watchers]
    for w in watchers:
        w.join(timeout=10)
    summary = run_dir / "summary.json"
    lost = [line for line in proc.stdout.splitlines() if "lost liveliness" in line]
    return {
        "rc": proc.returncode,
        "wall_s": round(wall, 1),
        "trajectory_hash": json.loads(summary.read_text())["trajectory_hash"] if summary.is_file() else None,
        "lost_tokens": len(lost),
        "lost": lost[:1],
        "max_stall_ms": round(1000 * max(stalls), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--file", default="compose/step125.yaml")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes beside the runs")
    ap.add_argument("--lease", type=float, default=None, help="timeouts.lease_s (default: the compose file's)")
    ap.add_argument("--probes", type=int, default=2)
    args = ap.parse_args()
    if args.lease is None:
        sys.path.insert(0, str(ROOT))
        from stack.compose import load

        args.lease = load(str(ROOT / args.file)).timeouts.lease_s
    loops = [mp.Process(target=busy, daemon=True) for _ in range(args.busy)]
    for p in loops:
        p.start()
    runs = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.runs):
                runs.append(one_run(args.file, args.lease, args.probes, Path(tmp) / f"run{i}"))
                print(f"run {i + 1}/{args.runs}: {runs[-1]}", file=sys.stderr)
    finally:
        for p in loops:
            p.terminate()
    hashes = {r["trajectory_hash"] for r in runs}
    print(
        json.dumps(
            {
                "file": args.file,
                "busy": args.busy,
                "lease_s": args.lease,
                "runs": len(runs),
                "ok": sum(r["rc"] == 0 for r in runs),
                "lost_tokens": sum(r["lost_tokens"] for r in runs),
                "hashes": sorted(h or "none" for h in hashes),
                "max_stall_ms": max(r["max_stall_ms"] for r in runs),
                "median_max_stall_ms": sorted(r["max_stall_ms"] for r in runs)[len(runs) // 2],
                "per_run": runs,
            }
        )
    )


if __name__ == "__main__":
    main()
