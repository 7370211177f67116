"""The experiment's logic: the height sweep's rules, the 2-of-3 criterion, the passing window."""

from __future__ import annotations

import pytest

from services.experiment.paper import climbed_at, sweep
from services.experiment.trials import Trial, passing_window, track
from services.recorder.inspect import Recording
from services.vehicle import load_vehicle, wheel_positions
from stack.compose import load


class ThresholdRunner:
    """Climbs below a per-method height; seed 3 also fails at the limit itself, to test 2 of 3."""

    def __init__(self, limits: dict[str, float]) -> None:
        self.limits = limits
        self.calls: list[Trial] = []

    def run(self, trials: list[Trial]) -> list[dict]:
        self.calls += trials
        out = []
        for t in trials:
            lim = self.limits[t.method]
            out.append({"climbed": t.height < lim - 1e-9 or (abs(t.height - lim) < 1e-9 and t.seed != 3)})
        return out


def test_two_of_three():
    assert climbed_at([{"climbed": True}, {"climbed": True}, {"climbed": False}])
    assert not climbed_at([{"climbed": True}, {"climbed": False}, {"climbed": False}])
    assert climbed_at([{"climbed": True}])


def test_sweep_goes_up_until_two_heights_fail_and_down_when_125_fails():
    runner = ThresholdRunner({"a": 0.150, "b": 0.110, "c": 0.400})
    result = sweep(runner, ["a", "b", "c"], 3, "forward")
    assert result["a"]["max_step_m"] == pytest.approx(0.150)
    assert set(result["a"]["heights"]) >= {0.155, 0.160} and 0.165 not in result["a"]["heights"]
    assert result["b"]["max_step_m"] == pytest.approx(0.110)
    assert min(result["b"]["heights"]) == pytest.approx(0.110)
    assert result["c"]["max_step_m"] == pytest.approx(0.300), "the sweep stops at its ceiling"
    assert all(
        len({t.seed for t in runner.calls if t.method == "a" and t.height == h}) == 3 for h in result["a"]["heights"]
    )


def test_nothing_climbed_is_none():
    assert sweep(ThresholdRunner({"a": 0.0}), ["a"], 1, "forward")["a"]["max_step_m"] is None


def _recording(xs: list[float]) -> Recording:
    rec = Recording()
    for k, x in enumerate(xs):
        rec.series["/body/x"][k] = (k * 0.005, x)
        rec.series["/body/z"][k] = (k * 0.005, 0.2)
    return rec


def test_passing_window_is_leading_rim_at_the_face_to_trailing_rim_past_it():
    compose = load("compose/step125.yaml")
    xs = [0.001 * k for k in range(2000)]
    lo, hi = passing_window(_recording(xs), compose)
    v = load_vehicle(compose.vehicle)
    r = max(w.radius for w in v.wheels)
    px = [p[0] for p in wheel_positions(v)]
    lead, trail = max(px) + r, min(px) - r
    assert xs[lo] + lead >= 0.6 > xs[lo - 1] + lead
    assert xs[hi] + trail >= 0.6 > xs[hi - 1] + trail
    back = load("compose/step125.yaml", ["scene.direction=backward"])
    lo_b, hi_b = passing_window(_recording([-x for x in xs]), back)
    lead_b, trail_b = -min(px) + r, -max(px) - r
    assert xs[lo_b] + lead_b >= 0.6 > xs[lo_b - 1] + lead_b, "backward: the rear rim leads"
    assert xs[hi_b] + trail_b >= 0.6 > xs[hi_b - 1] + trail_b


def test_track_keeps_a_point_every_0_3_s():
    rec = _recording([0.001 * k for k in range(400)])
    pts = track(rec.series["/body/x"], rec.series["/body/z"])
    assert len(pts) == 7  # t = 0, 0.3, ..., 1.8 within 2.0 s
