"""The README's main job end to end: real processes, a real router, a real .rrd read back."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from lab.inspect import read
from lab.methods import METHODS
from tests.helpers import ROOT, alive, holostep, pids, start_holostep, wait_for_line

pytestmark = pytest.mark.slow
RERUN = str(Path(ROOT, ".venv/bin/rerun")) if Path(ROOT, ".venv/bin/rerun").exists() else "rerun"


def verify(rrd: Path) -> None:
    res = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def inspect_json(rrd: Path) -> dict:
    res = holostep("inspect", str(rrd), "--json")
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def sets_of(method: str) -> list[str]:
    return [a for s in METHODS[method].sets for a in ("--set", s)]


@pytest.mark.parametrize("method", ["standard", "proposed", "perwheel", "mtte"])
def test_step125_climbs_distributed_equals_inprocess_and_the_recording_agrees(tmp_path, method):
    up_dir, in_dir = tmp_path / "up", tmp_path / "in"
    res = holostep("up", "compose/step125.yaml", *sets_of(method), "--run-dir", str(up_dir))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "climbed: yes" in res.stdout and "trajectory_hash:" in res.stdout
    summary = json.loads((up_dir / "summary.json").read_text())
    assert summary["climbed"] and summary["gaps"] == 0

    res = holostep("run", "compose/step125.yaml", "--inprocess", *sets_of(method), "--run-dir", str(in_dir))
    assert res.returncode == 0, res.stderr[-2000:]
    inproc = json.loads((in_dir / "summary.json").read_text())
    assert inproc["trajectory_hash"] == summary["trajectory_hash"]

    rrd = up_dir / "recording.rrd"
    verify(rrd)
    read = inspect_json(rrd)
    assert read["climbed"] == summary["climbed"] and read["trajectory_hash"] == summary["trajectory_hash"]
    assert read["gaps"] == 0 and read["ticks"] == summary["ticks"]
    for a, b in zip(read["wheels"], summary["wheels"], strict=True):
        assert abs(a["peak_slip"] - b["peak_slip"]) < 1e-6 and abs(a["mean_slip"] - b["mean_slip"]) < 1e-6
    for v in ("contact", "body"):  # the filtered figures, recomputed from the recorded series
        for key in ("peak_contact", "mean_abs"):
            assert read["slip"][v][key] == pytest.approx(summary["slip"][v][key], abs=1e-9), (v, key)
        assert set(read["slip"][v]["per_group"]) == {"front", "middle", "rear"}


@pytest.mark.parametrize(("supervisor", "estimator"), [(2, 2), (3, 5)])
def test_slower_nodes_step_at_their_period_and_distributed_still_equals_inprocess(tmp_path, supervisor, estimator):
    periods = ["--set", f"supervisor.period={supervisor}", "--set", f"estimator.period={estimator}"]
    up_dir, in_dir = tmp_path / "up", tmp_path / "in"
    res = holostep("up", "compose/step125.yaml", *periods, "--run-dir", str(up_dir))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    summary = json.loads((up_dir / "summary.json").read_text())
    assert summary["climbed"] and summary["gaps"] == 0

    def steps(node: str) -> int:
        return json.loads((up_dir / "stats" / f"{node}.json").read_text())["steps"]

    # against the plant's steps, not the recorded ticks: every node steps on until it is stopped, and
    # lockstep keeps a slower node within its period and the pipeline's two ticks of the plant
    plant = steps("sim")
    for node, period in (("supervisor", supervisor), ("estimator", estimator)):
        assert abs(steps(node) - plant / period) <= 3, (node, steps(node), plant)
    res = holostep("run", "compose/step125.yaml", "--inprocess", *periods, "--run-dir", str(in_dir))
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads((in_dir / "summary.json").read_text())["trajectory_hash"] == summary["trajectory_hash"]


def test_same_seed_twice_is_bit_identical(tmp_path):
    hashes = []
    for name in ("a", "b"):
        res = holostep(
            "up", "compose/step125.yaml", "--set", "estimator.method=standard", "--run-dir", str(tmp_path / name)
        )
        assert res.returncode == 0, res.stdout[-2000:]
        hashes.append(json.loads((tmp_path / name / "summary.json").read_text())["trajectory_hash"])
    assert hashes[0] == hashes[1]


# Measured on the default vehicle, and the same before the supervisor held its line: these readings
# of the paper, with none of our conditioning, never get up the 125 mm step in this direction
# (docs/results/report.md). Strict, so a change that makes them climb shows here.
NO_CLIMB = {
    ("forward", "literal-excess"),
    ("backward", "literal"),
    ("backward", "literal-measured"),
    ("backward", "proposed-margin0"),
    ("backward", "proposed-margin0.25"),
}


STUCK = pytest.mark.xfail(strict=True, reason="does not climb")
STALL_S = 8.0


@pytest.mark.parametrize(
    ("direction", "method"),
    [pytest.param(d, m, marks=[STUCK] if (d, m) in NO_CLIMB else []) for d in ("forward", "backward") for m in METHODS],
)
def test_every_method_climbs_the_default_step(tmp_path, direction, method):
    res = holostep(
        "run",
        "compose/step125.yaml",
        "--inprocess",
        "--set",
        f"scene.direction={direction}",
        "--set",
        "recorder.file=null",
        # a stuck reading ends after 8 s without progress, not at the 40 s limit: no climb pauses that long
        "--set",
        f"supervisor.stall_s={STALL_S}",
        *sets_of(method),
        "--run-dir",
        str(tmp_path),
    )
    assert res.returncode in (0, 1), res.stdout[-2000:] + res.stderr[-2000:]
    assert json.loads((tmp_path / "summary.json").read_text())["climbed"]


def test_flat_twist_is_tracked_within_5_percent_for_20_s_with_no_gap(tmp_path):
    res = holostep(
        "up",
        "compose/flat.yaml",
        "--set",
        "supervisor.twist=[0.2,0.1,0.3]",
        "--set",
        "supervisor.duration_s=20",
        "--run-dir",
        str(tmp_path),
    )
    assert res.returncode == 0, res.stdout[-3000:]
    rrd = tmp_path / "recording.rrd"
    verify(rrd)
    summary = inspect_json(rrd)
    assert summary["gaps"] == 0 and summary["duration_s"] >= 20.0
    assert summary["messages"]["wheels/state"] >= 4000
    rec = read(rrd)
    for leaf, want in (("vx", 0.2), ("vy", 0.1), ("wz", 0.3)):
        series = rec.scalar(f"/body/{leaf}")
        settled = [v for t, v in series.values() if 2.0 <= t <= 19.5]
        assert settled, leaf
        mean = sum(settled) / len(settled)
        assert abs(mean - want) <= 0.05 * abs(want), f"{leaf}: {mean:.4f} vs {want}"


def test_ctrl_c_halfway_leaves_a_valid_recording(tmp_path, reap):
    proc = start_holostep("up", "compose/step125.yaml", "--run-dir", str(tmp_path))
    reap.append(proc)
    wait_for_line(proc, "run started")
    children = pids(tmp_path)
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, out[-2000:]
    assert [n for n, p in children.items() if alive(p)] == []
    verify(tmp_path / "recording.rrd")
    read = inspect_json(tmp_path / "recording.rrd")
    assert read["ticks"] > 100 and not read["finished"] and read["gaps"] == 0


def test_estop_from_the_cli_stops_the_run_with_a_fault(tmp_path, reap):
    proc = start_holostep("up", "compose/flat.yaml", "--set", "supervisor.duration_s=60", "--run-dir", str(tmp_path))
    reap.append(proc)
    wait_for_line(proc, "run started")
    time.sleep(1.0)
    endpoint = json.loads((tmp_path / "router.json").read_text())["endpoints"][0]
    res = holostep("estop", "--robot", "flat", "--connect", endpoint, "--reason", "test button")
    assert res.returncode == 0, res.stderr
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out[-2000:]
    assert "fault.safe_stop" in out and "test button" in out
    read = inspect_json(tmp_path / "recording.rrd")
    assert any("fault.safe_stop" in f for f in read["faults"])
