"""The per-wheel PI loop on a toy wheel: convergence, limits, anti-windup, eq. (5) scaling, NaN safety."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from services.drive.controller import ControllerSettings, ControlOutput, WheelController

DT = 0.001
RADIUS = 0.066  # m, the paper's 132 mm wheel
MASS = 4.0  # kg, a seventh of the body seen at one rim
DRAG = 2.0  # N per m/s, rolling losses


class ToyWheel:
    """Rim speed of a wheel pushing its share of the body: m dv/dt = tau / r - b v (explicit Euler)."""

    def __init__(self) -> None:
        self.v = 0.0

    def step(self, tau: float) -> float:
        self.v += DT * (tau / RADIUS - DRAG * self.v) / MASS
        return self.v


class NaivePI:
    """The same PI and limit with no anti-windup: the reference the anti-windup must beat."""

    def __init__(self, s: ControllerSettings) -> None:
        self.s, self.integral = s, 0.0

    def step(self, v_ref: float, v: float) -> ControlOutput:
        err = v_ref - v
        self.integral += self.s.ki * err * DT
        tau = min(self.s.torque_limit, max(-self.s.torque_limit, self.s.kp * err + self.integral))
        return ControlOutput(tau, tau)


def run(ctrl: WheelController | NaivePI, v_ref: float, seconds: float, wheel: ToyWheel, held: bool = False):
    """Close the loop; `held` pins the wheel at rest, as against a step face."""
    trace = []
    for _ in range(round(seconds / DT)):
        out = ctrl.step(v_ref, wheel.v)
        if held:
            wheel.v = 0.0
        else:
            wheel.step(out.tau_out)
        trace.append((wheel.v, out))
    return trace


def test_step_response_converges() -> None:
    ctrl, wheel = WheelController(ControllerSettings(), DT), ToyWheel()
    trace = run(ctrl, 0.25, 2.0, wheel)
    assert wheel.v == pytest.approx(0.25, abs=1e-4)
    assert max(v for v, _ in trace) < 0.25 * 1.2
    # at steady state the integrator alone holds the drag: tau = r * b * v
    assert trace[-1][1].tau == pytest.approx(RADIUS * DRAG * 0.25, rel=1e-2)


def test_reset_forgets_the_integrator() -> None:
    ctrl = WheelController(ControllerSettings(), DT)
    first = ctrl.step(0.25, 0.0)
    run(ctrl, 0.25, 0.5, ToyWheel())
    ctrl.reset()
    assert ctrl.step(0.25, 0.0) == first


@given(
    st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-2.0, 3.0)), max_size=40),
    st.floats(0.1, 20.0),
)
def test_torque_limit_is_respected(steps: list, limit: float) -> None:
    ctrl = WheelController(ControllerSettings(kp=50.0, ki=500.0, torque_limit=limit), DT)
    for v_ref, v, c in steps:
        out = ctrl.step(v_ref, v, c)
        assert abs(out.tau) <= limit
        assert abs(out.tau_out) <= abs(out.tau)


def test_anti_windup_bounds_the_overshoot_after_a_held_wheel() -> None:
    # A wheel pressed against a step face for 2 s, then free: the naive integrator has
    # wound up to ~ki * 0.25 * 2 = 50 N m and keeps the motor saturated long past the target.
    s = ControllerSettings(torque_limit=1.0)
    overshoot = {}
    for name, ctrl in (("aw", WheelController(s, DT)), ("naive", NaivePI(s))):
        wheel = ToyWheel()
        run(ctrl, 0.25, 2.0, wheel, held=True)
        trace = run(ctrl, 0.25, 3.0, wheel)
        overshoot[name] = max(v for v, _ in trace) - 0.25
        assert wheel.v == pytest.approx(0.25, abs=1e-3)
    assert overshoot["aw"] < 0.05
    assert overshoot["aw"] < overshoot["naive"] / 5


def test_integrator_stays_within_the_limit_while_saturated() -> None:
    s = ControllerSettings(torque_limit=1.0)
    ctrl = WheelController(s, DT)
    run(ctrl, 0.25, 5.0, ToyWheel(), held=True)
    # right after release (zero error) the output is the integrator alone
    assert abs(ctrl.step(0.25, 0.25).tau) <= s.torque_limit


@pytest.mark.parametrize("c", [1.0, 0.68, 0.4, 0.0])
def test_c_scales_the_output_only(c: float) -> None:
    plain, scaled = WheelController(ControllerSettings(), DT), WheelController(ControllerSettings(), DT)
    for v in (0.0, 0.1, 0.3, 0.2):
        a, b = plain.step(0.25, v), scaled.step(0.25, v, c)
        assert b.tau == a.tau  # the demand, the paper's tau_i, does not see c
        assert b.tau_out == pytest.approx(c * a.tau)


def test_c_is_clipped_to_a_reduction() -> None:
    ctrl = WheelController(ControllerSettings(), DT)
    out = ctrl.step(0.25, 0.0, 2.0)
    assert out.tau_out == out.tau
    ctrl.reset()
    assert ctrl.step(0.25, 0.0, -1.0).tau_out == 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("which", ["v_ref", "v", "c"])
def test_non_finite_input_gives_zero_torque_and_keeps_state(bad: float, which: str) -> None:
    ctrl, ref = WheelController(ControllerSettings(), DT), WheelController(ControllerSettings(), DT)
    for v in (0.0, 0.1):
        ctrl.step(0.25, v)
        ref.step(0.25, v)
    args = {"v_ref": 0.25, "v": 0.1, "c": 1.0} | {which: bad}
    assert ctrl.step(**args) == ControlOutput(0.0, 0.0)
    assert ctrl.step(0.25, 0.1) == ref.step(0.25, 0.1)


@given(st.lists(st.tuples(st.floats(), st.floats(), st.floats()), max_size=30))
def test_never_nan_to_a_motor(steps: list) -> None:
    ctrl = WheelController(ControllerSettings(), DT)
    for v_ref, v, c in steps:
        out = ctrl.step(v_ref, v, c)
        assert math.isfinite(out.tau) and math.isfinite(out.tau_out)


def test_deterministic() -> None:
    traces = [run(WheelController(ControllerSettings(), DT), 0.25, 0.5, ToyWheel()) for _ in range(2)]
    assert traces[0] == traces[1]


def test_settings_are_validated() -> None:
    with pytest.raises(ValidationError):
        ControllerSettings(torque_limit=0.0)
    with pytest.raises(ValidationError):
        ControllerSettings(kp=math.inf)
    with pytest.raises(ValidationError):
        ControllerSettings(gain=1.0)  # type: ignore[call-arg]
    with pytest.raises(ValueError):
        WheelController(ControllerSettings(), 0.0)
