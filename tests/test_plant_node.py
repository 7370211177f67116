"""The plant node with the real pybullet sim: the last hop refuses torque no motor can give."""

from __future__ import annotations

import pytest

from schemas.messages import SupervisorStatus, WheelCommand
from stack.testing import harness


@pytest.fixture
def plant(tmp_path):
    h = harness("compose/step125.yaml", "sim", tmp_path).start()  # the lifecycle the runtime drives
    yield h.node, h.events
    h.stop()


def commands(torques):
    return [WheelCommand(tick=0, wheel=i, torque=t, v_ref=0.0, v=0.0, tau=t) for i, t in enumerate(torques)]


def test_torque_beyond_the_motor_limit_is_clamped_and_logged(plant):
    node, events = plant
    limit = node.torque_limit
    node.step(0, {"commands": None, "estop": None, "status": None})
    out = node.step(1, {"commands": commands([1e300, -1e300, 2 * limit, 0.5, 0, 0, 0]), "estop": None, "status": None})
    loads = out["state"].load
    assert all(abs(v) <= limit for v in loads)
    assert loads[0] > 0 > loads[1], "clamped to the limit with the command's sign, not zeroed"
    clamps = [d for k, _, d in events if k == "command.clamped"]
    assert [(d["wheel"], d["applied"]) for d in clamps] == [(0, limit), (1, -limit), (2, limit)]


def test_a_lockstep_timeout_latches_zero_torque(plant):
    node, events = plant
    node.step(0, {"commands": None, "estop": None, "status": None})
    node.on_fault(1, "tick 1: no commands within 5 s")
    out = node.step(1, {"commands": commands([2.0] * 7), "estop": None, "status": None})
    assert out["state"].load == [0.0] * 7
    assert ("plant.zero_torque", "error") in [(k, lv) for k, lv, _ in events]


def status(phase):
    return SupervisorStatus(tick=0, t=0.0, phase=phase, distance=0.0)


def test_a_lost_node_holds_zero_torque_until_the_supervisor_drives_again_after_its_fault(plant):
    node, events = plant
    drive = {"commands": commands([2.0] * 7), "estop": None}
    node.step(0, {**drive, "commands": None, "status": None})
    node.on_liveliness("drive.3", False)
    assert node.step(1, {**drive, "status": status("driving")})["state"].load == [0.0] * 7, (
        "a status from before the supervisor saw the loss releases nothing"
    )
    assert node.step(2, {**drive, "status": status("fault")})["state"].load == [0.0] * 7
    node.on_liveliness("drive.3", True)
    assert all(load != 0.0 for load in node.step(3, {**drive, "status": status("driving")})["state"].load)
    assert [k for k, _, _ in events] == ["plant.zero_torque", "plant.released"]
