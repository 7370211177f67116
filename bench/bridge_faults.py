"""The hardware bridge's fault latencies against their bounds (docs/hardware.md, Safety).

Runs the four fault tests of `tests/test_hwbridge.py` (real processes, the CiA 402 drive emulator
on a virtual CAN bus), which assert the detector and the outcome on any host and print how long
each took, and checks each figure against the bound of its watchdog:

- the bridge SIGKILLed: the drives quick-stop on their own RPDO deadline (100 ms) or heartbeat
  consumer (150 ms), within 3 heartbeats + 100 ms;
- a silent drive: the bridge sees it within 3 heartbeats (150 ms);
- a cut bus: every drive quick-stops on its own within 3 heartbeats;
- a drive that resets: the bridge sees it leave OPERATIONAL within 2 heartbeats (100 ms).

The figures are line arrival times and move with the host's load: run it with nothing else on
the machine. Prints one JSON object.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEARTBEAT_MS = 50
BOUNDS_MS = {
    "bridge SIGKILL -> drives quick-stop": 3 * HEARTBEAT_MS + 100,
    "silent drive -> bridge fault": 3 * HEARTBEAT_MS,
    "bus cut -> drives quick-stop by themselves": 3 * HEARTBEAT_MS,
    "drive reset -> bridge fault": 2 * HEARTBEAT_MS,
}
TESTS = "killed or silent_drive or cut_bus or resets"
LINE = re.compile(r"^(?P<what>[^:]+ -> [^:]+): (?:(?P<lo>\d+)-)?(?P<hi>\d+) ms")


def main() -> None:
    cmd = [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "tests/test_hwbridge.py", "-k", TESTS]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    rows = []
    for line in proc.stdout.splitlines():
        m = LINE.match(line.strip())
        if m and m["what"] in BOUNDS_MS:
            hi, bound = int(m["hi"]), BOUNDS_MS[m["what"]]
            rows.append({"fault": m["what"], "lo_ms": int(m["lo"] or m["hi"]), "hi_ms": hi, "bound_ms": bound,
                         "within": hi <= bound})  # fmt: skip
    tail = proc.stdout.strip().splitlines()[-1:] or [""]
    print(json.dumps({"tests": tail[0], "tests_rc": proc.returncode, "rows": rows,
                      "all_within": len(rows) == len(BOUNDS_MS) and all(r["within"] for r in rows)}))  # fmt: skip


if __name__ == "__main__":
    main()
