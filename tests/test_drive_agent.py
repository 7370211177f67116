"""The drive agent's wiring: rim speed from omega, c from the estimate, zero torque on stale inputs."""

from __future__ import annotations

import pytest

from schemas.messages import SlipEstimate, WheelReferences, WheelStates
from stack.testing import harness


def agent(tmp_path, index=2, **settings):
    return harness("compose/step125.yaml", "drive", tmp_path, index=index, **settings).node


def estimate(c, scale=None):
    n = 7
    return SlipEstimate(
        tick=0, method="x", e=[0.0] * n, cond1=[False] * n, cond2=[False] * n, c_i=[c] * n, c=c, scale=scale
    )


def inputs(omega=0.0, v_ref=0.25, est=None, tick=5, torque_off=False, n=7):
    """Wheel 2's entries are the given ones; the other wheels' differ, so a drive reading the wrong one shows."""
    return {
        "state": WheelStates(
            tick=tick, t=0.0, angle=[0.0] * n, omega=[omega if i == 2 else 99.0 for i in range(n)], load=[0.0] * n
        ),
        "ref": WheelReferences(
            tick=tick - 1, v_ref=[v_ref if i == 2 else -9.0 for i in range(n)], torque_off=torque_off
        ),
        "estimate": est,
    }


def test_report_carries_rim_speeds_and_the_scaled_torque(tmp_path):
    a = agent(tmp_path)
    out = a.step(5, inputs(omega=2.0, est=estimate(0.5)))
    cmd = out["command"]
    assert cmd.v == pytest.approx(2.0 * a.radius) and cmd.v_ref == 0.25
    assert cmd.tau > 0 and cmd.torque == pytest.approx(0.5 * cmd.tau)
    assert cmd.wheel == 2 and cmd.tick == 5


def test_a_per_wheel_scale_overrides_the_global_c(tmp_path):
    a = agent(tmp_path)
    out = a.step(5, inputs(est=estimate(0.5, scale=[1, 1, 0.25, 1, 1, 1, 1])))
    assert out["command"].torque == pytest.approx(0.25 * out["command"].tau)


def test_torque_limit_comes_from_the_vehicle(tmp_path):
    a = agent(tmp_path)
    out = a.step(5, inputs(omega=-50.0, v_ref=2.0))
    assert out["command"].tau == pytest.approx(a.controller.settings.torque_limit)


@pytest.mark.parametrize("missing", ["state", "ref"])
def test_stale_inputs_mean_zero_torque(tmp_path, missing):
    a = agent(tmp_path)
    a.step(5, inputs(omega=0.0))
    data = inputs(omega=0.0, tick=6)
    data[missing] = None
    out = a.step(6, data)
    assert out["command"].torque == 0.0 and out["command"].tau == 0.0


@pytest.mark.parametrize("missing", ["state", "ref"])
def test_a_stale_tick_holds_the_loop_instead_of_restarting_it(tmp_path, missing):
    """Late inputs on a busy host are a tick of zero torque; a loop reset there took tens of ticks of
    integral rebuild to track again (a free wheel in CI: 13.6 % median error)."""
    held, steady = agent(tmp_path), agent(tmp_path)
    for k in range(1, 6):
        held.step(k, inputs(omega=0.0, tick=k))
        steady.step(k, inputs(omega=0.0, tick=k))
    data = inputs(omega=0.0, tick=6)
    data[missing] = None
    assert held.step(6, data)["command"].torque == 0.0
    after = held.step(7, inputs(omega=0.0, tick=7))["command"].torque
    assert after == pytest.approx(steady.step(6, inputs(omega=0.0, tick=6))["command"].torque)
    restarted = agent(tmp_path).step(1, inputs(omega=0.0, tick=1))["command"].torque
    assert after > restarted


def test_a_gap_longer_than_a_stall_restarts_the_loop(tmp_path):
    """Held state is for a late tick or two; after HOLD_S without fresh inputs it is stale itself."""
    held = agent(tmp_path)
    for k in range(1, 6):
        held.step(k, inputs(omega=0.0, tick=k))
    later = 6 + held.hold_ticks + 1
    after = held.step(later, inputs(omega=0.0, tick=later))["command"].torque
    assert after == pytest.approx(agent(tmp_path).step(1, inputs(omega=0.0, tick=1))["command"].torque)


@pytest.mark.parametrize("missing", ["state", "ref"])
def test_a_message_without_this_wheel_means_zero_torque(tmp_path, missing):
    a = agent(tmp_path)
    data = inputs(omega=-20.0, v_ref=0.0, tick=6)
    data[missing] = inputs(omega=-20.0, v_ref=0.0, tick=6, n=2)[missing]  # another vehicle's: wheels 0 and 1
    out = a.step(6, data)
    assert out["command"].torque == 0.0 and out["command"].tau == 0.0


def test_fault_action_is_zero_torque(tmp_path):
    assert agent(tmp_path).on_fault(9, "timeout")["command"].torque == 0.0


def test_a_supervisor_fault_means_zero_torque_not_braking(tmp_path):
    a = agent(tmp_path)
    assert a.step(5, inputs(omega=-20.0, v_ref=0.0))["command"].torque != 0.0, "a zero reference brakes"
    out = a.step(6, inputs(omega=-20.0, v_ref=0.0, tick=6, torque_off=True))  # the supervisor's safe stop
    assert out["command"].torque == 0.0 and out["command"].tau == 0.0


def test_c_on_the_reference_slows_the_loop_instead_of_scaling_its_output(tmp_path):
    torque, reference = agent(tmp_path), agent(tmp_path, apply_c="reference")
    plain = agent(tmp_path).step(5, inputs(omega=2.0, v_ref=0.25))["command"]
    by_torque = torque.step(5, inputs(omega=2.0, v_ref=0.25, est=estimate(0.5)))["command"]
    by_ref = reference.step(5, inputs(omega=2.0, v_ref=0.25, est=estimate(0.5)))["command"]
    assert by_ref.torque == by_ref.tau  # nothing after the loop
    assert by_ref.tau < plain.tau and by_ref.tau != pytest.approx(by_torque.torque)
    assert by_ref.v_ref == 0.25  # the estimator still compares against the geometric reference


def test_the_reported_load_can_be_the_plants_measured_one(tmp_path):
    a = agent(tmp_path, report_load="measured")
    state = inputs(omega=2.0)
    state["state"] = state["state"].model_copy(update={"load": [0.1 * i for i in range(7)]})
    cmd = a.step(5, state)["command"]
    assert cmd.tau == pytest.approx(0.2) and cmd.torque != pytest.approx(0.2)
