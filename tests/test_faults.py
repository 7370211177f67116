"""Faults survived: every service kind of the default set killed (SIGKILL) or hung (SIGSTOP) mid-run.

Real processes, a real router, a real recording read back. Each test measures, from the
recording's wall-clock timeline, how long the stack took to report the fault and to bring
every wheel's applied torque to zero, and adds a row to the report (printed at the end,
written as JSON; `--fault-report PATH` also writes it where tests/reliability_doc.py
turns it into docs/reliability.md's table).

Realtime mode: the plant runs on the wall clock. The lockstep row is the timeout path: a hung
drive stalls the plant, whose lockstep timeout is the fault.

The tests assert what must hold on any host: the fault is seen by the right detector, every
wheel's torque goes to zero and stays there, the run fails, the recording reads back, nothing is
left running. How fast is a figure of the host's load: `bench/faults.py` runs this module and
checks the latencies against their bounds (docs/reliability.md).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from lab.inspect import read
from tests.faultlab import Latency, Probe, Row, from_recording, measure, table, write_report
from tests.helpers import ROOT, alive, holostep, pids, start_holostep, wait_for_line

pytestmark = pytest.mark.slow

STEP = "compose/step125.yaml"
ROBOT = "step125"
N = 7
LEASE_MS = 500  # a hang is seen on the lease: short, so that the SIGSTOP rows are quick
# A killed process closes its socket: seen at once, whatever the lease. Its rows run with a lease
# this long, so a detection before it can only have come from the closed socket.
KILL_LEASE_MS = 5000
RERUN = str(Path(ROOT, ".venv/bin/rerun")) if Path(ROOT, ".venv/bin/rerun").exists() else "rerun"
REALTIME = [*("--set", "mode=realtime"), *("--set", "supervisor.time_limit_s=120")]


def lease(ms: int) -> list[str]:
    """The lease of a row, set over the tests' longer one (tests/helpers.py)."""
    return ["--set", f"timeouts.lease_s={ms / 1e3:g}"]


DRIVING_S = 2.0  # before the kill: the vehicle is moving, some torque is nonzero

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


def assert_safe(lat: Latency, sig: signal.Signals, plant_killed: bool) -> None:
    assert lat.moving_before, "no torque before the kill: nothing to measure"
    assert lat.detected_ms is not None, "the fault was never reported"
    if sig == signal.SIGKILL:
        assert lat.detected_ms < KILL_LEASE_MS, f"a kill seen {lat.detected_ms} ms after: on the lease, not the socket"
    if plant_killed:  # a dead or frozen plant applies nothing; at most the tick in flight as the signal lands
        assert lat.zero_ms is None and lat.ticks_after <= 1, lat
    else:
        assert lat.zero_ms is not None, f"torque never all zero after the kill ({lat.ticks_after} ticks after)"


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP], ids=["SIGKILL", "SIGSTOP"])
@pytest.mark.parametrize("kind", ["recorder", "sim", "estimator", "supervisor"])
def test_a_dead_or_hung_service_stops_every_wheel_and_fails_the_run(tmp_path, reap, kind, sig):
    proc, probe = start(tmp_path, reap, *REALTIME, *lease(KILL_LEASE_MS if sig == signal.SIGKILL else LEASE_MS))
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
    assert_safe(lat, sig, plant_killed=kind == "sim")


def loads_between(probe: Probe, start: float, end: float) -> list[float]:
    rows = probe.snapshot().loads.values()
    return [load for wheels in rows for wall, load in wheels.values() if start <= wall <= end]


def resume_until_taken(probe: Probe, endpoint: str, reason: str, timeout: float = 20.0) -> tuple[float, str, str]:
    """`holostep resume` as an operator gives it: again after each refusal. The launcher says a
    restarted drive rejoined once it is ready; the supervisor refuses a resume until it has also
    heard the drive's token, and no fixed wait between the two is safe on a loaded machine."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sent = time.time()
        res = holostep("resume", "--robot", ROBOT, "--connect", endpoint, "--reason", reason)
        assert res.returncode == 0, res.stderr
        while time.monotonic() < deadline:
            answers = [ev for ev in probe.snapshot().events if ev[0] >= sent]
            taken = [ev for ev in answers if "run.resumed" in ev[2]]
            if taken:
                return taken[0]
            if any("resume.refused" in ev[2] for ev in answers):
                break
            time.sleep(0.05)
    raise AssertionError(f"no run.resumed within {timeout} s; got {probe.snapshot().events[-10:]}")


def test_a_restarted_drive_leaves_the_run_safely_stopped_until_the_operator_resumes(tmp_path, reap):
    """One run, two faults: drive.3 killed, then drive.5 hung; each time the launcher restarts it
    (the hung one killed first, by PID), torque stays zero, and `holostep resume` drives on."""
    restart = ["--set", "drive.restart={policy: on-failure, max_restarts: 2}"]
    proc, probe = start(tmp_path, reap, *REALTIME, *lease(LEASE_MS), *restart)
    endpoint = json.loads((tmp_path / "router.json").read_text())["endpoints"][0]
    first = pids(tmp_path)
    walls: list[tuple[str, signal.Signals, float, float]] = []
    try:
        time.sleep(DRIVING_S)
        for node_id, sig in (("drive.3", signal.SIGKILL), ("drive.5", signal.SIGSTOP)):
            kill_wall = kill(pids(tmp_path)[node_id], sig)
            wait_for_line(proc, f"{node_id} rejoined the run", timeout=60)
            stopped_until = time.time()
            resumed = resume_until_taken(probe, endpoint, f"{node_id} is back")
            assert node_id in resumed[2]
            time.sleep(1.0)
            moving = loads_between(probe, resumed[0], time.time())
            assert any(v != 0.0 for v in moving), "no torque after the resume"
            walls.append((node_id, sig, kill_wall, stopped_until))
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        probe.close()
        reap_pid(first["drive.5"])
    assert proc.returncode == 130, out[-3000:]
    assert not alive(first["drive.3"]) and not alive(first["drive.5"])
    assert pids(tmp_path)["drive.3"] != first["drive.3"] and pids(tmp_path)["drive.5"] != first["drive.5"]
    assert [n for n, p in pids(tmp_path).items() if alive(p)] == []
    rrd = tmp_path / "recording.rrd"
    checked = verify(rrd)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    timeline = from_recording(read(rrd), N)
    shown = [text for _, _, text in timeline.events]
    for node_id, sig, kill_wall, stopped_until in walls:
        assert any("fault.safe_stop" in t and node_id in t for t in shown), shown[-20:]
        assert any("node.restarted" in t and node_id in t for t in shown), shown[-20:]
        lat = measure(timeline, kill_wall, N, until=stopped_until)
        ROWS.append(
            Row(
                fault=f"drive {sig.name}, restart on-failure",
                mode="realtime",
                source="recording",
                latency=lat,
                outcome="restarted, stopped until `holostep resume`, then drove on",
                exit_code=proc.returncode,
                probe=measure(probe.snapshot(), kill_wall, N, until=stopped_until),
            ).as_dict()
        )
        assert_safe(lat, sig, plant_killed=False)


def test_lockstep_a_hung_drive_is_a_timeout_fault_with_zero_torque_never_a_hang(tmp_path, reap):
    """A lease longer than the lockstep timeout, so the plant's own timeout is what sees it."""
    sets = ["--set", "timeouts.lease_s=5", "--set", "timeouts.lockstep_s=1"]
    proc, probe = start(tmp_path, reap, *sets)
    pid = pids(tmp_path)["drive.3"]
    try:
        time.sleep(DRIVING_S + 1.0)  # lockstep runs slower than the wall clock: let it get moving
        kill_wall = kill(pid, signal.SIGSTOP)
        out, _ = proc.communicate(timeout=60)
    finally:
        probe.close()
        reap_pid(pid)
    assert proc.returncode == 1, out[-3000:]
    assert "fault.timeout" in out and "no commands within 1 s" in out, out[-3000:]
    assert [n for n, p in pids(tmp_path).items() if alive(p)] == []
    rrd = tmp_path / "recording.rrd"
    checked = verify(rrd)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    timeline = from_recording(read(rrd), N)
    assert any("sim: fault.timeout" in t and "no commands" in t for _, _, t in timeline.events)
    assert any("sim: plant.zero_torque" in t for _, _, t in timeline.events)
    lat = measure(timeline, kill_wall, N)
    ROWS.append(
        Row(
            fault="drive SIGSTOP, lockstep_s 1, lease 5 s",
            mode="lockstep",
            source="recording",
            latency=lat,
            outcome="sim frozen from the stop; plant timeout latched zero torque; exit 1",
            exit_code=proc.returncode,
            probe=measure(probe.snapshot(), kill_wall, N),
        ).as_dict()
    )
    assert lat.moving_before and lat.detected_ms is not None
    # the timeout runs from when the plant began to wait for the tick, up to a period before the stop
    # whichever waits on drive.3 first (the plant for its command, the estimator for its report)
    assert "fault.timeout" in lat.detected_by, lat
    # the plant can finish one tick on the command drive.3 put just before its stop, and no more
    assert lat.zero_ms is None and lat.ticks_after <= 1, lat
