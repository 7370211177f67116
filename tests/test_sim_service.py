"""The sim as a process: it runs with stand-in drives in lockstep and in realtime (paced to the clock)."""

from __future__ import annotations

import re
import time

import pytest

from tests.helpers import holostep

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_sim_runs_with_standin_drives(tmp_path, mode):
    started = time.monotonic()
    res = holostep("up", "tests/compose/sim_standins.yaml", "--set", f"mode={mode}", "--run-dir", str(tmp_path))
    wall = time.monotonic() - started
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    m = re.search(r"wheel 0 at (-?[\d.]+) rad/s after ([\d.]+) s", res.stdout)
    assert m, res.stdout[-2000:]
    omega, t = float(m.group(1)), float(m.group(2))
    assert omega > 0.5, "the wheels spun up under the stand-ins' torque"
    assert t >= 1.5
    if mode == "realtime":
        assert wall >= 1.5, "realtime is paced to the wall clock"


def test_a_bad_scene_is_refused_before_any_process_starts(tmp_path):
    res = holostep("up", "tests/compose/sim_standins.yaml", "--set", "scene.kind=stairs", "--run-dir", str(tmp_path))
    assert res.returncode == 2
    assert "scene.kind" in res.stderr and "\n" not in res.stderr.strip()
    assert not (tmp_path / "processes.json").exists()


def test_rates_must_divide(tmp_path):
    res = holostep("up", "tests/compose/sim_standins.yaml", "--set", "rates.control_hz=300", "--run-dir", str(tmp_path))
    assert res.returncode == 2 and "multiple of control_hz" in res.stderr
