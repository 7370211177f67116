"""Run the real CLI as a user would, and find a run's processes: what the process-level tests share."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from services.dataflow import FLOW
from stack.dataflow import Routes

ROOT = Path(__file__).resolve().parent.parent
ROUTES = Routes(FLOW)  # where the shipped sets' keys travel: a test that puts raw must put there
# A run whose subject is not liveness gets a longer Zenoh lease than the compose default
# (0.5 s): on this shared 2-core host a stall of half a second made Zenoh declare live nodes
# dead in CI (every token of a two-host run at once, each process still running), and the run
# stopped, safely. Tests of liveness (tests/test_faults.py) set the lease they measure.
TEST_LEASE_S = 2.0


def with_test_lease(args: tuple[str, ...]) -> tuple[str, ...]:
    """`up FILE ...` and `run FILE ...` with the tests' lease first, so a later --set wins."""
    if len(args) >= 2 and args[0] in ("up", "run"):
        return (*args[:2], "--set", f"timeouts.lease_s={TEST_LEASE_S:g}", *args[2:])
    return args


def holostep(*args: str, timeout: float = 600, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "stack.cli", *with_test_lease(args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


def start_holostep(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "stack.cli", *with_test_lease(args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kw,
    )


def wait_for_line(proc: subprocess.Popen, needle: str, timeout: float = 60) -> list[str]:
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if needle in line:
            return seen
    raise AssertionError(f"{needle!r} not seen; got:\n{''.join(seen[-30:])}")


def alive(pid: int) -> bool:
    """Running and not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def pids(run_dir: Path) -> dict[str, int]:
    return json.loads((run_dir / "processes.json").read_text())


def trajectory_hash(run_dir: Path) -> str:
    for line in (run_dir / "summary.txt").read_text().splitlines():
        if "trajectory_hash" in line:
            return line.split()[-1]
    raise AssertionError("no trajectory_hash in summary.txt")
