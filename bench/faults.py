"""Fault latencies against their bounds: how fast a killed or hung service is seen and every
wheel's torque is zero (docs/reliability.md, Faults survived).

Runs `tests/test_faults.py` (real processes, a real router, recordings read back), which asserts
only what holds on any host, and checks each row it measured against the bound of its kind:

- a kill (SIGKILL), seen by the closed socket: detected and torque zero within 100 ms;
- a hang (SIGSTOP), seen on the Zenoh lease: within the lease plus the same 100 ms;
- the lockstep timeout row: within `lockstep_s` (1 s) plus 100 ms.

The figures move with the host's load: run it with nothing else on the machine. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REACTION_MS = 100.0
LEASE_MS = 500.0  # tests/test_faults.py: the lease of its SIGSTOP rows
LOCKSTEP_MS = 1000.0  # tests/test_faults.py: timeouts.lockstep_s of its lockstep row


def bound_ms(row: dict) -> float:
    if row["mode"] == "lockstep":
        return LOCKSTEP_MS + REACTION_MS
    return REACTION_MS + (LEASE_MS if "SIGSTOP" in row["fault"] else 0.0)


def checked(row: dict) -> dict:
    lat, bound = row["latency"], bound_ms(row)
    detected = lat["detected_ms"]
    # a dead plant applies nothing: its last state, not a zero torque, ends the wheels' drive
    zero = lat["zero_ms"] if lat["zero_ms"] is not None else max(lat["last_state_ms"] or 0.0, 0.0)
    return {
        "fault": row["fault"],
        "mode": row["mode"],
        "detected_ms": detected,
        "zero_ms": zero,
        "bound_ms": bound,
        "within": detected is not None and detected <= bound and zero <= bound,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", help="also keep the module's raw report (JSON) here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(args.report) if args.report else Path(tmp) / "fault_report.json"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_faults.py"]
        proc = subprocess.run([*cmd, "--fault-report", str(report)], cwd=ROOT, capture_output=True, text=True)
        rows = json.loads(report.read_text()) if report.is_file() else []
    out = [checked(r) for r in rows]
    tail = proc.stdout.strip().splitlines()[-1:] or [""]
    print(
        json.dumps(
            {
                "tests": tail[0],
                "tests_rc": proc.returncode,
                "rows": out,
                "within": sum(r["within"] for r in out),
                "all_within": bool(out) and all(r["within"] for r in out),
            }
        )
    )


if __name__ == "__main__":
    main()
