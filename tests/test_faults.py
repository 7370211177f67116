"""Faults survived: every service kind of the default set killed (SIGKILL) or hung (SIGSTOP) mid-run.

Real processes, a real router, a real recording read back. Each test measures, from the
recording's wall-clock timeline, how long the stack took to report the fault and to bring
every wheel's applied torque to zero, and adds a row to the report (printed at the end,
written as JSON; `--fault-report PATH` also writes it where tests/reliability_doc.py
turns it into docs/reliability.md's table).

Realtime mode: the plant runs on the wall clock, so "within 100 ms" means what it says.
The lockstep row is the timeout path: a hung drive stalls the plant, whose lockstep
timeout is the fault.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from services.recorder.inspect import read
from tests.conftest import ROOT, alive, holostep, pids, start_holostep, wait_for_line
from tests.faultlab import Latency, Probe, Row, from_recording, measure, table, write_report

pytestmark = pytest.mark.slow

STEP = "compose/step125.yaml"
ROBOT = "step125"
N = 7
LEASE_MS = 500  # the compose default, timeouts.lease_s
KILL_BOUND_MS = 100.0
# A hung process is silent, not gone: Zenoh declares it dead one lease after the last thing it
# heard from it, which is the moment of the SIGSTOP. So the hang is seen one lease after the stop,
# and the reaction to it has the same budget as the reaction to a kill.
HANG_BOUND_MS = LEASE_MS + KILL_BOUND_MS
RERUN = str(Path(ROOT, ".venv/bin/rerun")) if Path(ROOT, ".venv/bin/rerun").exists() else "rerun"
REALTIME = ["--set", "mode=realtime", "--set", "supervisor.time_limit_s=120"]
DRIVING_S = 1.5  # before the kill: the vehicle is moving, some torque is nonzero

ROWS: list[dict] = []


@pytest.fixture(scope="module", autouse=True)
def report(request, tmp_path_factory):
    """Print the table and write the JSON once every fault test of the module has run."""
    yield
    if not ROWS:
        return
    out = tmp_path_factory.mktemp("faults") / "fault_report.json"
    write_report(ROWS, out)
    extra = request.config.getoption("--fault-report")
    if extra:
        write_report(ROWS, Path(extra))
    print(f"\n\nfault latencies ({out}):\n{table(ROWS)}\n")


def verify(rrd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)


def start(run: Path, reap: list, *sets: str) -> tuple[subprocess.Popen, Probe]:
    proc = start_holostep("up", STEP, *sets, "--run-dir", str(run))
    reap.append(proc)
    wait_for_line(proc, "run started", timeout=120)
    endpoints = json.loads((run / "router.json").read_text())["endpoints"]
    return proc, Probe(endpoints, ROBOT)


def kill(pid: int, sig: signal.Signals) -> float:
    wall = time.time()
    os.kill(pid, sig)
    return wall


def reap_pid(pid: int) -> None:
    """A test stops what it started, by PID: a hung process left behind is killed here."""
    if alive(pid):
        os.kill(pid, signal.SIGKILL)


def assert_bounds(lat: Latency, sig: signal.Signals, plant_killed: bool) -> None:
    bound = KILL_BOUND_MS if sig == signal.SIGKILL else HANG_BOUND_MS
    assert lat.moving_before, "no torque before the kill: nothing to measure"
    assert lat.detected_ms is not None, "the fault was never reported"
    assert lat.detected_ms <= bound, f"fault reported {lat.detected_ms} ms after the kill (bound {bound})"
    if plant_killed:
        assert lat.zero_ms is None and lat.last_state_ms is not None and lat.last_state_ms <= bound
    else:
        assert lat.zero_ms is not None, f"torque never all zero after the kill ({lat.ticks_after} ticks after)"
        assert lat.zero_ms <= bound, f"every wheel's torque zero {lat.zero_ms} ms after the kill (bound {bound})"


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP], ids=["SIGKILL", "SIGSTOP"])
@pytest.mark.parametrize("kind", ["recorder", "sim", "estimator", "supervisor"])
def test_a_dead_or_hung_service_stops_every_wheel_and_fails_the_run(tmp_path, reap, kind, sig):
    proc, probe = start(tmp_path, reap, *REALTIME)
    pid = pids(tmp_path)[kind]
    try:
        time.sleep(DRIVING_S)
        kill_wall = kill(pid, sig)
        out, _ = proc.communicate(timeout=60)
    finally:
        probe.close()
        reap_pid(pid)
    assert proc.returncode == 1, out[-3000:]
    assert kind in out and ("critical fault" in out or "exited" in out or "lost liveliness" in out), out[-2000:]
    assert [n for n, p in pids(tmp_path).items() if alive(p)] == [], "the launcher left a process behind"

    probed = measure(probe.snapshot(), kill_wall, N)
    rrd = tmp_path / "recording.rrd"
    checked = verify(rrd)
    if kind == "recorder":
        # the file ends where the recorder died, without its footer; what it holds must read back
        source, lat = "probe", probed
        held = read(rrd).scalar("/body/pitch")
        assert held, "nothing of the run before the kill reads back"
        valid = "valid" if checked.returncode == 0 else f"cut at the kill, no footer; {len(held)} ticks read back"
    else:
        assert checked.returncode == 0, checked.stdout + checked.stderr
        source, lat = "recording", measure(from_recording(read(rrd), N), kill_wall, N)
        faults = json.loads(holostep("inspect", str(rrd), "--json").stdout)["faults"]
        assert any(kind in f for f in faults), f"the recording does not show the fault: {faults}"
        valid = "valid"
    ROWS.append(
        Row(
            fault=f"{kind} {sig.name}",
            mode="realtime",
            source=source,
            latency=lat,
            outcome=f"run stopped, exit 1; recording {valid}",
            exit_code=proc.returncode,
            probe=probed,
        ).as_dict()
    )
    assert_bounds(lat, sig, plant_killed=kind == "sim")
