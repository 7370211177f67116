"""The contact model: the adhesion-limit curve, the regularised slip ratio, and the drawbar rig that
checks the curve inside pybullet on the floor and against a vertical face."""

import json

import pytest

from lab.drawbar import experiment
from services.sim.contact import S_B, burckhardt, friction_coefficient, slip_ratio
from services.vehicle import load_vehicle
from tests.helpers import ROOT

PEAK, SLIDING, PEAK_SLIP = 1.0, 0.7, 0.15


def mu(s: float) -> float:
    return friction_coefficient(s, PEAK, SLIDING, PEAK_SLIP)


def test_burckhardt_dry_concrete_peaks_where_the_literature_says():
    assert pytest.approx(0.16, abs=0.005) == S_B
    assert burckhardt(S_B) == pytest.approx(1.09, abs=0.01)
    assert burckhardt(S_B) > burckhardt(S_B - 0.01) and burckhardt(S_B) > burckhardt(S_B + 0.01)


def test_a_rolling_or_stalled_wheel_has_the_peak_grip_and_grip_falls_past_the_peak():
    assert mu(0.0) == PEAK and mu(0.02) == PEAK and mu(PEAK_SLIP) == PEAK
    grid = [PEAK_SLIP + i * (1 - PEAK_SLIP) / 100 for i in range(101)]
    values = [mu(s) for s in grid]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))  # strictly falling past the peak
    assert mu(1.0) == pytest.approx(SLIDING) and mu(2.0) == SLIDING
    assert mu(-0.3) == mu(0.3)  # braking grips like driving


def test_curve_is_smooth_at_the_peak():
    h = 1e-6
    for s in (PEAK_SLIP, 0.5, 0.05):
        assert abs(mu(s + h) - mu(s - h)) < 1e-5


def test_slip_ratio_is_regularised_at_low_speed_and_clipped():
    assert slip_ratio(0.0, 0.0) == 0.0
    assert slip_ratio(0.01, 0.0) == pytest.approx(0.2)  # a creeping rim is not 100 %
    assert slip_ratio(0.2, 0.0) == 1.0
    assert slip_ratio(0.2, 0.1) == pytest.approx(0.5)
    assert slip_ratio(0.1, 5.0) == -1.0
    assert slip_ratio(0.0, 0.3) == -1.0  # a locked wheel dragged along skids
    assert slip_ratio(-0.2, -0.1) == pytest.approx(0.5)  # reversing: the same on the other sign


@pytest.mark.parametrize("vehicle", ["default.yaml", "paper-calibrated.yaml"])
def test_drawbar_rig_measures_the_model_on_floor_and_face(vehicle):
    result = experiment(load_vehicle(ROOT / "compose/vehicles" / vehicle))
    for surface, name in (("floor", "curve"), ("face", "face_curve")):
        checks = result[f"{surface}_checks"]
        assert checks["max_rel_error"] <= 0.05, (surface, result[name])
        assert checks["mu_2pct_over_peak"] >= 0.9
        assert checks["mu_full_slip_below_peak"]
        for p in result[name]:
            assert p["normal_n"] == pytest.approx(checks["normal_load_n"], rel=0.02)
            assert p["slip_measured"] == pytest.approx(p["slip"], abs=0.005)


def test_drawbar_command_prints_one_json_object():
    from tests.helpers import holostep

    res = holostep("experiment", "drawbar", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for name in ("curve", "face_curve"):
        assert [p["slip"] for p in out[name]][:3] == [0.0, 0.01, 0.02]
        assert all({"slip", "mu_model", "mu_measured"} <= set(p) for p in out[name])
    bad = holostep("experiment", "drawbar", "--vehicle", "no/such.yaml")
    assert bad.returncode == 2 and "no/such.yaml" in bad.stderr and "Traceback" not in bad.stderr
