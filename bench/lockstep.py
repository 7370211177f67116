"""Control ticks per second of the whole default set in lockstep, beside its raw Zenoh twin and the
in-process composition, measured in one run, alternating, medians of --reps.

holostep: `holostep up compose/flat.yaml` (sim, 7 drives, estimator, supervisor, recorder: 11
processes and the launcher's router), timed from "run started" to "run finished" on its console,
ticks from its summary. raw: bench/raw_twin.py, the same 11 processes and messages per tick
(telemetry batched the same way, the same Zenoh session mode), no holostep code. in-process:
stack.inprocess on the same compose file.
Prints one JSON line per control rate.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stack import inprocess
from stack.compose import load
from stack.session import open_router

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose/flat.yaml"


def sets(control_hz: int, seconds: float, session: str) -> list[str]:
    return [
        f"rates.control_hz={control_hz}",
        f"supervisor.duration_s={seconds}",
        "supervisor.ramp_s=0.2",
        f"router.session={session}",
    ]


def holostep_rate(control_hz: int, seconds: float, session: str, tmp: Path) -> tuple[float, int]:
    ticks, started, finished, per_tick = holostep_run(control_hz, seconds, session, tmp)
    return ticks / (finished - started), per_tick


def holostep_run(control_hz: int, seconds: float, session: str, tmp: Path) -> tuple[int, float, float, int]:
    """Ticks, the perf_counter times of "run started" and "run finished", and messages per tick."""
    run_dir = tmp / f"up-{control_hz}-{time.monotonic_ns()}"
    cmd = [sys.executable, "-m", "stack.cli", "up", str(COMPOSE), "--run-dir", str(run_dir)]
    for s in sets(control_hz, seconds, session):
        cmd += ["--set", s]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    started = finished = None
    for line in proc.stdout:
        if "run started" in line:
            started = time.perf_counter()
        elif "run finished" in line and finished is None:
            finished = time.perf_counter()
    proc.wait()
    summary = json.loads((run_dir / "summary.json").read_text())
    per_tick = sum(summary["messages"].values()) / max(summary["ticks"], 1)
    return summary["ticks"], started, finished, round(per_tick)


def raw_rate(ticks: int, session: str, batch: int) -> float:
    done, started, finished = raw_run(ticks, session, batch)
    return done / (finished - started)


def raw_run(ticks: int, session: str, batch: int) -> tuple[int, float, float]:
    """Ticks, and a window as long as the twin plant's run from its first to its last tick,
    ending when the plant process exited (a moment after its last tick; this process hosts the
    twin's router)."""
    import zenoh

    router, endpoint = open_router()
    seen: set[str] = set()
    tok = router.liveliness().declare_subscriber(
        "rawtwin/node/**",
        lambda s: seen.add(str(s.key_expr)) if s.kind == zenoh.SampleKind.PUT else None,
        history=True,
    )
    roles = [("recorder", 0), ("supervisor", 0), ("estimator", 0)] + [("drive", i) for i in range(7)]
    procs = [
        subprocess.Popen(
            [sys.executable, str(ROOT / "bench/raw_twin.py"), r, str(i), endpoint, str(ticks), session, str(batch)]
        )
        for r, i in roles
    ]
    try:
        deadline = time.monotonic() + 60
        while len(seen) < len(roles) and time.monotonic() < deadline:
            time.sleep(0.05)
        plant = subprocess.run(
            [sys.executable, str(ROOT / "bench/raw_twin.py"), "plant", "0", endpoint, str(ticks), session, str(batch)],
            capture_output=True,
            text=True,
            timeout=600,
        )
        finished = time.perf_counter()  # the plant prints its result as it exits
        result = json.loads(plant.stdout.strip().splitlines()[-1])
    finally:
        for p in procs:
            p.kill()
            p.wait()
        tok.undeclare()
        router.close()
    return result["ticks"], finished - result["seconds"], finished


def inprocess_rate(control_hz: int, seconds: float, tmp: Path) -> float:
    compose = load(COMPOSE, sets(control_hz, seconds, "client"))
    marks: list[tuple[int, float]] = []
    run_dir = tmp / f"in-{control_hz}-{time.monotonic_ns()}"
    run_dir.mkdir()
    result = inprocess.run(compose, run_dir, lambda k: marks.append((k, time.perf_counter())))
    (k0, t0), (k1, t1) = marks[0], marks[-1]
    return (k1 - k0) / (t1 - t0) if result.ticks else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="1000,200", help="control rates to measure, Hz")
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per holostep run")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--session", choices=["client", "peer"], help="nodes' Zenoh mode; default: the compose file's")
    args = ap.parse_args()
    compose = load(COMPOSE)
    session = args.session or compose.router.session
    batch = compose.rates.telemetry_ticks
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        for hz in (int(r) for r in args.rates.split(",")):
            hs, raw, inp, per_tick = [], [], [], 0
            for _ in range(args.reps):
                rate, per_tick = holostep_rate(hz, args.seconds, session, tmp)
                hs.append(rate)
                raw.append(raw_rate(round(hz * args.seconds), session, batch))
                inp.append(inprocess_rate(hz, args.seconds, tmp))
            h, r, i = statistics.median(hs), statistics.median(raw), statistics.median(inp)
            print(
                json.dumps(
                    {
                        "control_hz": hz,
                        "physics_hz": 1000,
                        "processes": 11,
                        "session": session,
                        "telemetry_ticks": batch,
                        "messages_per_tick": per_tick,
                        "holostep_ticks_per_s": h,
                        "raw_zenoh_ticks_per_s": r,
                        "inprocess_ticks_per_s": i,
                        "holostep_over_raw": h / r,
                        "holostep_over_inprocess": h / i,
                        "real_time_factor": h / hz,
                        "reps": args.reps,
                        "all_holostep": hs,
                        "all_raw": raw,
                        "all_inprocess": inp,
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
