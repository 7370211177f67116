"""The hardware bridge: CiA 402 state machine and units (pure), the software bus, and the whole
stack against emulated drives (slow: real processes through the launcher)."""

from __future__ import annotations

import math
import os
import signal
import statistics
import threading
import time
from pathlib import Path

import can
import pytest
import yaml

from lab.inspect import read
from services.hwbridge import cia402
from services.hwbridge.bus import open_bus
from services.hwbridge.cia402 import Scaling, State
from services.hwbridge.emulator import DriveEmulator, Motor
from services.hwbridge.emulator import Settings as EmulatorSettings
from stack.compose import ComposeError, load
from stack.node import NodeContext
from stack.realtime import raise_priority
from tests.helpers import ROOT, alive, pids, start_holostep, wait_for_line

EMULATED = "compose/hardware-emulated.yaml"
HEARTBEAT_MS = 50  # the bridge's default, used by the emulated compose file
# a drive's own watch of its master, in the emulator's words: either may see a dead bridge first
OWN_WATCH = ("RPDO1 deadline missed (100 ms)", f"heartbeat of node 127 lost ({3 * HEARTBEAT_MS} ms)")
CONTROL_PERIOD_S = 1 / 200


# ---- CiA 402 state machine ---------------------------------------------------------------------
def test_every_state_decodes_from_the_statusword_a_device_reports():
    for state, statusword in cia402.STATUSWORD_OF.items():
        assert cia402.decode_status(statusword) is state
        assert cia402.decode_status(statusword | 0x8000) is state  # manufacturer bits do not matter


def test_the_master_walks_a_device_to_operation_enabled_in_three_transitions():
    state, steps = State.SWITCH_ON_DISABLED, []
    while state is not State.OPERATION_ENABLED:
        state = cia402.device_transition(state, cia402.towards_enabled(state))
        steps.append(state)
        assert len(steps) <= 3
    assert steps == [State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED]


def test_quick_stop_holds_until_the_wheel_stops_then_disables():
    state = cia402.device_transition(State.OPERATION_ENABLED, cia402.QUICK_STOP)
    assert state is State.QUICK_STOP_ACTIVE
    assert cia402.device_transition(state, cia402.QUICK_STOP) is State.QUICK_STOP_ACTIVE
    assert cia402.device_transition(state, cia402.QUICK_STOP, quick_stop_done=True) is State.SWITCH_ON_DISABLED
    assert cia402.device_transition(state, cia402.DISABLE_VOLTAGE) is State.SWITCH_ON_DISABLED


def test_a_fault_is_left_only_by_an_explicit_reset():
    assert cia402.towards_enabled(State.FAULT) == cia402.DISABLE_VOLTAGE
    for cw in (cia402.DISABLE_VOLTAGE, cia402.SHUTDOWN, cia402.ENABLE_OPERATION, cia402.QUICK_STOP):
        assert cia402.device_transition(State.FAULT, cw) is State.FAULT
    assert cia402.device_transition(State.FAULT, cia402.FAULT_RESET) is State.SWITCH_ON_DISABLED


def test_disable_and_shutdown_from_operation_enabled():
    assert cia402.device_transition(State.OPERATION_ENABLED, cia402.DISABLE_VOLTAGE) is State.SWITCH_ON_DISABLED
    assert cia402.device_transition(State.OPERATION_ENABLED, cia402.SHUTDOWN) is State.READY_TO_SWITCH_ON
    assert cia402.device_transition(State.OPERATION_ENABLED, cia402.DISABLE_OPERATION) is State.SWITCHED_ON


# ---- units ---------------------------------------------------------------------------------------
def test_drive_units_to_wheel_si_units():
    sc = Scaling(increments_per_motor_rev=4096, gear_ratio=20.0, rated_torque_nm=0.15)
    per_wheel_rev = 4096 * 20
    assert sc.angle(per_wheel_rev) == pytest.approx(2 * math.pi)
    assert sc.omega(per_wheel_rev // 2) == pytest.approx(math.pi)  # half a wheel turn per second
    assert sc.load(1000) == pytest.approx(3.0)  # rated motor torque times the gear
    assert sc.per_mille(1.5) == 500
    assert sc.per_mille(1e6) == 32767  # held to INTEGER16


def test_polarity_flips_every_quantity_both_ways():
    sc = Scaling(4096, 20.0, 0.15, polarity=-1)
    assert sc.omega(1000) < 0 and sc.angle(1000) < 0 and sc.load(100) < 0
    assert sc.per_mille(1.5) == -500


def test_position_stays_continuous_across_the_int32_wrap():
    near = 2**31 - 10
    assert cia402.unwrap32(near, -(2**31) + 5) == near + 15
    assert cia402.unwrap32(-near, 2**31 - 5) == -near - 15


def test_the_emulated_motor_reaches_the_torque_balance_speed_and_a_brake_never_reverses_it():
    m = Motor(inertia=0.015, damping=0.05, friction=0.05)
    for _ in range(2000):
        m.step(0.5, 0.005)
    assert m.omega == pytest.approx((0.5 - 0.05) / 0.05, rel=1e-3)
    for _ in range(200):
        m.step(-3.6, 0.005, brake=True)
    assert m.omega == 0.0


# ---- configuration --------------------------------------------------------------------------------
def test_the_emulated_compose_file_is_valid_and_realtime():
    c = load(ROOT / EMULATED)
    assert c.mode == "realtime"
    assert c.services["hwbridge"].module == "services.hwbridge.service"


@pytest.mark.parametrize(
    ("assignment", "needle"),
    [
        ("hwbridge.node_ids=[1,2,3]", "node_ids: 3 given, the vehicle has 7 wheels"),
        ("hwbridge.node_ids=[1,2,3,4,5,6,6]", "distinct"),
        ("mode=lockstep", "mode: realtime"),
        ("hwbridge.mode_of_operation=position", "mode_of_operation"),
    ],
)
def test_a_bad_bridge_configuration_is_one_line(assignment, needle):
    with pytest.raises(ComposeError) as err:
        load(ROOT / "compose/hardware.yaml", [assignment])
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_emulated_drives_off_the_bridges_bus_are_refused_by_name():
    with pytest.raises(ComposeError) as err:
        load(ROOT / EMULATED, ["hwbridge.channel=239.74.163.99", "drives.node_ids=[1,2,3,4,5,6,8]"])
    lines = str(err.value).splitlines()
    assert len(lines) == 2, lines
    assert "services.drives.settings.channel" in lines[0] and "239.74.163.99" in lines[0]
    assert "services.drives.settings.node_ids" in lines[1]
    load(ROOT / EMULATED, list(on_bus("239.74.163.99")))  # both moved: one bus again
    with pytest.raises(ComposeError) as err:
        load(ROOT / EMULATED, ["drives.bridge=recorder"])
    assert str(err.value).splitlines() == [
        f"{ROOT / EMULATED}: services.drives.settings.bridge: 'recorder' is not a hardware bridge service in this file"
    ]


# ---- the software bus ------------------------------------------------------------------------------
def test_the_loopback_bus_delivers_to_others_but_not_back_to_the_sender():
    a = open_bus("udp_multicast", "239.74.163.201")
    b = open_bus("udp_multicast", "239.74.163.201")
    other = open_bus("udp_multicast", "239.74.163.202")
    try:
        a.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
        got = b.recv(1.0)
        assert got is not None and got.arbitration_id == 0x80
        assert a.recv(0.2) is None, "a bus hears its own frame: a master would take its SYNC for a node's"
        assert other.recv(0.2) is None, "another group (another run) heard it"
    finally:
        for bus in (a, b, other):
            bus.shutdown()


# ---- the stack against emulated drives (real processes) --------------------------------------------
def on_bus(channel: str) -> tuple[str, str]:
    """The --sets that put the bridge and the emulated drives on a bus of this test's own."""
    return f"hwbridge.channel={channel}", f"drives.channel={channel}"


def _run(run_dir: Path, reap: list, *sets: str, timeout: float = 60) -> list[tuple[float, str]]:
    """The launcher until it exits, each output line with its arrival time (s, monotonic)."""
    args = ["up", EMULATED, "--run-dir", str(run_dir)]
    for s in sets:
        args += ["--set", s]
    proc = start_holostep(*args)
    reap.append(proc)
    lines, deadline = [], time.monotonic() + timeout
    for line in proc.stdout:
        lines.append((time.monotonic(), line.rstrip()))
        if time.monotonic() > deadline:
            proc.kill()
            break
    proc.wait(timeout=15)
    assert not any(alive(pid) for pid in pids(run_dir).values()), "a process outlived the run"
    return lines


@pytest.mark.slow
def test_wheel_speeds_follow_the_references_on_emulated_drives(tmp_path, reap):
    lines = _run(tmp_path, reap, "supervisor.duration_s=4", *on_bus("239.74.163.211"))
    out = "\n".join(t for _, t in lines)
    assert "run finished (ok)" in out, out[-3000:]
    assert "plant.fault" not in out, out[-3000:]
    rec = read(tmp_path / "recording.rrd")
    for i in range(7):
        v, ref = rec.scalar(f"/wheels/{i}/v"), rec.scalar(f"/wheels/{i}/v_ref")
        cruise = [k for k in set(v) & set(ref) if 1.0 <= ref[k][0] <= 3.5 and abs(ref[k][1]) > 0.05]
        assert len(cruise) > 100, f"wheel {i}: only {len(cruise)} cruise ticks recorded"
        error = sum(abs(v[k][1] - ref[k][1]) for k in cruise) / len(cruise)
        assert error < 0.05, f"wheel {i}: mean speed error {error:.3f} m/s"


@pytest.mark.slow
def test_a_drive_that_refuses_the_mode_stops_the_start_naming_the_drive(tmp_path, reap):
    """0x6060 is taken but 0x6061 keeps the old mode: the bridge reads it back and refuses to start."""
    lines = _run(tmp_path, reap, "drives.supported_modes=[4]", *on_bus("239.74.163.214"))
    out = "\n".join(t for _, t in lines)
    assert "cannot start: drive node 1 (wheel 0): asked for mode of operation 10 (0x6060)" in out, out[-3000:]
    assert "Traceback" not in out and "run finished" not in out


@pytest.mark.slow
def test_a_drive_without_remote_requests_is_brought_up(tmp_path, reap):
    """Its PDO COB-IDs carry bit 30 and it refuses one written without it: the bridge keeps the bit."""
    lines = _run(tmp_path, reap, "drives.rtr=false", "supervisor.duration_s=2", *on_bus("239.74.163.215"))
    out = "\n".join(t for _, t in lines)
    # brought up is started: how the run then goes on a loaded host is the tracking test's question
    assert "run started" in out and "0x06090030" not in out and "cannot start" not in out, out[-3000:]


@pytest.mark.slow
def test_the_drives_stay_disabled_but_watched_until_the_run_starts(tmp_path, reap):
    """Node 3 falls silent the moment it is started (NMT OPERATIONAL), while the other services are
    still starting: the bridge's supervision sees it before the run, and the start is refused with no
    drive ever enabled."""
    inject = "drives.inject=[{node_id: 3, at_s: 0.0, after: operational, kind: silent}]"
    lines = _run(tmp_path, reap, inject, "supervisor.duration_s=2", *on_bus("239.74.163.220"))
    out = "\n".join(t for _, t in lines)
    assert "cannot start: a fault during start-up, drives not enabled" in out, out[-3000:]
    assert "drive node 3 (wheel 2)" in out.split("cannot start: a fault during start-up")[1], out[-3000:]
    assert "Traceback" not in out and "run finished (ok)" not in out
    events = [t for _, t in read(tmp_path / "recording.rrd").events]
    assert not any("-> OPERATION ENABLED" in e for e in events), "a drive was enabled before the run"


def _until(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.005)


# as compose/hardware-emulated.yaml runs them: drives are hardware with a CPU of their own, and
# emulated ones starved by a loaded host miss their TPDOs, which the bridge rightly calls a fault
EMULATED_DRIVES = EmulatorSettings()
EMULATED_PRIORITY = 20


def _emulator_on_its_own_threads(ctx: NodeContext) -> DriveEmulator:
    """The emulator built on a thread of its own at the priority its service has, so that the
    priority passes to the bus threads it starts and not to the test's own thread."""
    made: list[DriveEmulator] = []

    def build() -> None:
        raise_priority(EMULATED_PRIORITY)
        made.append(DriveEmulator(ctx))

    builder = threading.Thread(target=build)
    builder.start()
    builder.join()
    assert made, "the emulator did not start"
    return made[0]


@pytest.mark.slow
def test_the_drives_quick_stop_by_themselves_when_the_bridge_is_killed(tmp_path, reap):
    """The emulated drives run in this process, so they outlive the launcher's stop of everything
    else; the bridge and the stack are real processes. The bridge is SIGKILLed mid-run: each drive's
    heartbeat consumer (0x1016) must take it out of OPERATION ENABLED by itself (0x6007: quick stop)."""
    compose = yaml.safe_load((ROOT / EMULATED).read_text())
    del compose["services"]["drives"]
    compose["vehicle"] = str(ROOT / "compose/vehicles/default.yaml")
    compose["services"]["hwbridge"]["settings"]["channel"] = "239.74.163.216"
    compose["services"]["supervisor"]["settings"]["duration_s"] = 60.0
    path = tmp_path / "bridge-and-stack.yaml"
    path.write_text(yaml.safe_dump(compose))
    drives = EMULATED_DRIVES.model_copy(update={"channel": "239.74.163.216"})
    emulator = _emulator_on_its_own_threads(NodeContext("drives", 0, 1, drives, tmp_path))
    aborts: dict[int, float] = {}  # node ID -> when it took the abort connection action
    reasons: list[str] = []

    def on_event(kind: str, text: str = "", **_: object) -> None:
        if kind == "emulator.abort":
            aborts.setdefault(int(text.split()[1].rstrip(":")), time.monotonic())
            reasons.append(text)

    emulator.emit = on_event
    run = tmp_path / "run"
    try:
        proc = start_holostep("up", str(path), "--run-dir", str(run))
        reap.append(proc)
        wait_for_line(proc, "run started", timeout=120)
        enabled = lambda: all(d.state is State.OPERATION_ENABLED for d in emulator.drives)  # noqa: E731
        _until(enabled, 10.0, "the drives never reached OPERATION ENABLED")
        time.sleep(0.5)
        assert enabled(), [d.state for d in emulator.drives]  # the bridge has not stopped them itself
        os.kill(pids(run)["hwbridge"], signal.SIGKILL)
        killed = time.monotonic()
        _until(lambda: not any(d.state is State.OPERATION_ENABLED for d in emulator.drives), 5.0,
               "a drive stayed OPERATION ENABLED after the bridge died")  # fmt: skip
        states = [d.state for d in emulator.drives]
        proc.wait(timeout=60)
    finally:
        emulator.close()
    assert all(st in (State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED) for st in states), states
    latency = {node: t - killed for node, t in aborts.items()}
    assert set(latency) == {d.node.id for d in emulator.drives}, aborts
    # each drive's own watch: the RPDO deadline (100 ms) or, if its last RPDO came early enough before
    # the kill (a loaded bridge), the heartbeat consumer (3 x 50 ms); quick stop either way (0x6007 = 3)
    assert all(any(w in r for w in OWN_WATCH) and "option 3" in r for r in reasons), reasons
    lo, hi = 1000 * min(latency.values()), 1000 * max(latency.values())
    print(f"\nbridge SIGKILL -> drives quick-stop: {lo:.0f}-{hi:.0f} ms")  # bound: bench/bridge_faults.py


@pytest.mark.slow
def test_a_drive_without_the_watch_objects_is_a_warning_that_names_the_risk(tmp_path, reap):
    sets = ("drives.watch=false", "drives.rpdo_deadline=false", "supervisor.duration_s=1")
    lines = _run(tmp_path, reap, *sets, *on_bus("239.74.163.217"))
    out = "\n".join(t for _, t in lines)
    assert "drive node 4 (wheel 3) has no heartbeat consumer (0x1016)" in out, out[-3000:]
    assert "drive node 4 (wheel 3) has no RPDO deadline (0x1400.5)" in out, out[-3000:]
    assert "run started" in out, out[-3000:]  # a warning, not a refusal (a loaded host may fault later)


def _tracking(run_dir: Path) -> list[tuple[float, float]]:
    """Per wheel: the median |v - v_ref| over the median |v_ref| while cruising, and the largest
    |tau|. Medians: on a loaded host a few late commands are outliers (a mean of 12 % from them was
    seen in CI), and how the loop tracks is what the rest of its ticks say."""
    rec = read(run_dir / "recording.rrd")
    out = []
    for i in range(7):
        v, ref, tau = (rec.scalar(f"/wheels/{i}/{leaf}") for leaf in ("v", "v_ref", "tau"))
        cruise = [k for k in set(v) & set(ref) if 1.0 <= ref[k][0] <= 3.5 and abs(ref[k][1]) > 0.05]
        assert len(cruise) > 100, f"wheel {i}: only {len(cruise)} cruise ticks"
        error = statistics.median(abs(v[k][1] - ref[k][1]) for k in cruise) / statistics.median(
            abs(ref[k][1]) for k in cruise
        )
        out.append((error, max(abs(x) for _, x in tau.values())))
    return out


@pytest.mark.slow
def test_wheels_in_the_air_track_without_hitting_the_torque_limit_in_bring_up_mode(tmp_path, reap):
    """The emulated wheels turn freely (the free wheel's inertia): the loaded gains ring, asking for
    torque near the limit; drive.wheels_in_the_air scales them for the free wheel and the loop tracks.
    How hard the loaded gains ring varies from run to run (2.6-3.5 N m peaks measured), so the
    contrast is checked against the bring-up run's own peak, not against the limit."""
    limit = 3.5  # the default vehicle's motor
    free = ("supervisor.duration_s=4", "drives.inertia=0.0033")
    _run(tmp_path / "air", reap, *free, "drive.wheels_in_the_air=true", *on_bus("239.74.163.218"))
    air = _tracking(tmp_path / "air")
    for i, (error, peak) in enumerate(air):
        assert error < 0.10 and peak < limit, f"wheel {i}: error {100 * error:.1f} %, peak torque {peak:.2f} N m"
    _run(tmp_path / "loaded-gains", reap, *free, *on_bus("239.74.163.219"))
    loaded = _tracking(tmp_path / "loaded-gains")
    peak_air, peak_loaded = max(p for _, p in air), max(p for _, p in loaded)
    assert peak_loaded > 4 * peak_air, f"the control did not ring: peaks {peak_loaded:.2f} vs {peak_air:.2f} N m"


def _faulted_run(run_dir, inject: str, channel: str):
    procs: list = []
    try:
        lines = _run(run_dir, procs, "supervisor.duration_s=4", f"drives.inject={inject}", *on_bus(channel))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return run_dir, lines, read(run_dir / "recording.rrd")


@pytest.fixture(scope="module")
def silent_run(tmp_path_factory):
    """Node 4 goes silent at 1.5 s: the bridge quick-stops every drive and the run ends on the fault."""
    return _faulted_run(tmp_path_factory.mktemp("silent"), "[{node_id: 4, at_s: 1.5, kind: silent}]", "239.74.163.212")


@pytest.fixture(scope="module")
def emcy_run(tmp_path_factory):
    """Node 2 sends an EMCY at 1.5 s."""
    return _faulted_run(
        tmp_path_factory.mktemp("emcy"), "[{node_id: 2, at_s: 1.5, kind: emcy, code: 0x2310}]", "239.74.163.213"
    )


@pytest.mark.slow
def test_a_silent_drive_is_a_fault_within_three_heartbeats_and_every_other_drive_quick_stops(silent_run):
    _, lines, rec = silent_run
    silenced = next(t for t, line in lines if "emulator.silent node 4" in line)
    # Two watchdogs see a silent drive: its TPDOs stop (10 SYNCs, 50 ms) and its heartbeat stops (3 x 50 ms).
    first_t, first = next((t, line) for t, line in lines if "plant.fault" in line and "drive node 4" in line)
    assert "no TPDO" in first or "heartbeat" in first, first
    assert "quick stop on all drives" in first, first
    print(f"\nsilent drive -> bridge fault: {1000 * (first_t - silenced):.0f} ms (line arrival times)")
    assert "critical fault from hwbridge" in "\n".join(t for _, t in lines), "a lost drive ends the run"
    events = [t for _, t in rec.events]
    assert not any("heartbeat lost" in e and "node 4" not in e for e in events), "only the silent drive is lost"
    for node in (1, 2, 3, 5, 6, 7):
        assert f"drives: emulator.state node {node}: OPERATION ENABLED -> QUICK STOP ACTIVE" in events, node
    assert not any("node 4: OPERATION ENABLED -> QUICK STOP" in e for e in events), "a silent drive hears nothing"


@pytest.mark.slow
def test_an_emcy_is_an_event_in_the_recording_with_its_error_code(emcy_run):
    _, lines, rec = emcy_run
    emcy = [(level, t) for level, t in rec.events if "EMCY from drive node 2 (wheel 1): code 0x2310" in t]
    assert emcy and emcy[0][0].upper() == "CRITICAL", rec.events[-20:]
    assert "critical fault from hwbridge" in "\n".join(t for _, t in lines)


@pytest.mark.slow
def test_a_cut_bus_quick_stops_every_drive_on_its_own_deadline(tmp_path, reap):
    """All seven drives cut off at once, 1.5 s into the run: none hears the bridge's quick stop, so
    each must quick-stop on its own watchdog, and the bridge sees the TPDOs stop."""
    cut = ", ".join(f"{{node_id: {n}, at_s: 1.5, kind: cut}}" for n in range(1, 8))
    lines = _run(tmp_path, reap, f"drives.inject=[{cut}]", "supervisor.duration_s=4", *on_bus("239.74.163.221"))
    out = "\n".join(t for _, t in lines)
    cut_at = {int(t.split("node ")[1].split(":")[0]): at for at, t in lines if "emulator.cut node" in t}
    stopped = {int(t.split("node ")[1].split(":")[0]): at for at, t in lines if "emulator.abort node" in t}
    assert set(cut_at) == set(stopped) == set(range(1, 8)), out[-3000:]
    # A cut bus silences the RPDOs (100 ms deadline) and the bridge's heartbeat (150 ms consumer time)
    # together; which expires first depends on when each was last heard, so either is the drive's own.
    aborts = [t for _, t in lines if "emulator.abort" in t]
    assert all(any(why in t for why in OWN_WATCH) and "option 3" in t for t in aborts), "\n".join(aborts)
    latency = {n: stopped[n] - cut_at[n] for n in cut_at}
    assert "no TPDO for 10 SYNCs" in out and "critical fault from hwbridge" in out, out[-3000:]
    print(f"\nbus cut -> drives quick-stop by themselves: {1000 * min(latency.values()):.0f}-"
          f"{1000 * max(latency.values()):.0f} ms (line arrival times)")  # fmt: skip


@pytest.mark.slow
def test_a_drive_that_resets_is_a_fault_within_a_heartbeat_and_the_others_quick_stop(tmp_path, reap):
    reset = "drives.inject=[{node_id: 5, at_s: 1.5, kind: reset}]"
    lines = _run(tmp_path, reap, reset, "supervisor.duration_s=4", *on_bus("239.74.163.222"))
    reset_at = next(at for at, t in lines if "emulator.reset node 5" in t)
    seen_at, seen = next((at, t) for at, t in lines if "plant.fault" in t and "drive node 5" in t)
    assert "left NMT OPERATIONAL" in seen and "quick stop on all drives" in seen, seen
    events = [t for _, t in read(tmp_path / "recording.rrd").events]
    for node in (1, 2, 3, 4, 6, 7):
        assert f"drives: emulator.state node {node}: OPERATION ENABLED -> QUICK STOP ACTIVE" in events, node
    print(f"\ndrive reset -> bridge fault: {1000 * (seen_at - reset_at):.0f} ms (line arrival times)")


@pytest.mark.parametrize("name", ["compose/hardware.yaml", EMULATED])
def test_the_hardware_sets_differ_from_the_default_run_only_in_the_plant(name):
    """Swapping the sim for the bridge is a change of the plant service; the control stack is untouched."""
    base, hw = load(ROOT / "compose/step125.yaml"), load(ROOT / name)
    plant = {"sim", "hwbridge", "drives"}
    assert [s for s in base.services if s not in plant] == [s for s in hw.services if s not in plant]
    for svc, spec in base.services.items():
        if svc in plant:
            continue
        other = hw.services[svc]
        assert (other.module, other.replicas) == (spec.module, spec.replicas), svc
        extra = {k: v for k, v in other.settings.items() if spec.settings.get(k) != v}
        allowed = {"kinematics", "duration_s"} if svc == "supervisor" else set()
        assert set(extra) <= allowed, f"{svc}: {extra}"
    assert (hw.rates, hw.vehicle, hw.seed) == (base.rates, base.vehicle, base.seed)
