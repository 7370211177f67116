"""The supervisor as a pure step function: references from the twist, the mission, safe stops."""

from __future__ import annotations

import math

import pytest

from schemas.messages import BodyCommand, BodyState, EStop, Resume
from services.vehicle import flat_wheel_speeds
from stack.testing import harness


def supervisor(tmp_path, compose_file="compose/flat.yaml", sets=(), **settings):
    h = harness(compose_file, "supervisor", tmp_path, sets=sets, **settings)
    return h.node, h.events


def body(tick, t, x=0.0, z=0.2, pitch=0.0):
    return BodyState(
        tick=tick, t=t, link_angles=None, pitch=pitch, roll=0.0, pose=[x, 0, z, 0, 0, 0, 1], twist=[0.0] * 6
    )


def step(node, tick, t, estop=None, resume=None, **kw):
    return node.step(tick, {"body": body(tick, t, **kw), "estop": estop, "command": None, "resume": resume})


def test_references_follow_the_twist_after_the_ramp(tmp_path):
    node, _ = supervisor(tmp_path, twist=[0.2, 0.1, 0.3], ramp_s=0.5)
    out = step(node, 200, 1.0)
    want = flat_wheel_speeds(node.mission.vehicle, 0.2, 0.1, 0.3)
    assert out["ref"].v_ref == pytest.approx(want)
    half = step(node, 201, 0.25)  # a quarter second in: half the ramp
    assert half["ref"].v_ref == pytest.approx([v / 2 for v in want])
    assert out["status"].phase == "driving"


def test_drive_mission_finishes_ok_after_its_duration(tmp_path):
    node, events = supervisor(tmp_path, duration_s=1.0, ramp_s=0.2)
    phases = [step(node, k, k * 0.005)["status"].phase for k in range(0, 300)]
    assert "stopping" in phases and phases[-1] == "done"
    finished = [e for e in events if e[0] == "run.finished"]
    assert len(finished) == 1 and finished[0][2]["ok"] is True


def test_step_mission_climbs_only_when_past_the_face_and_up(tmp_path):
    node, events = supervisor(tmp_path, "compose/step125.yaml", ramp_s=0.1)
    assert step(node, 0, 0.0, x=0.0, z=0.2)["status"].phase == "driving"
    assert step(node, 1, 1.0, x=1.5, z=0.2)["status"].phase == "driving", "not risen: not on top"
    assert step(node, 2, 1.1, x=1.5, z=0.33, pitch=0.9)["status"].phase == "driving", "tilted: not upright"
    assert step(node, 3, 1.2, x=1.5, z=0.33)["status"].phase == "stopping"
    out = step(node, 4, 1.4, x=1.5, z=0.33)
    assert out["status"].phase == "done" and all(v == 0.0 for v in out["ref"].v_ref)
    assert [e[2]["climbed"] for e in events if e[0] == "run.finished"] == [True]


def test_time_limit_fails_a_step_mission(tmp_path):
    node, events = supervisor(tmp_path, "compose/step125.yaml", time_limit_s=0.5, ramp_s=0.1)
    for k in range(200):
        step(node, k, k * 0.005)
    assert [e[2]["ok"] for e in events if e[0] == "run.finished"] == [False]


def test_a_step_mission_without_progress_stalls_but_a_pair_walking_up_the_face_does_not(tmp_path):
    node, events = supervisor(tmp_path, "compose/step125.yaml", stall_s=1.0, ramp_s=0.1)
    for k in range(100):  # 0.5 s creeping forward, then standing
        step(node, k, k * 0.005, x=min(k, 60) * 0.001)
    for k in range(100, 400):  # the front arm lifts 0.2 rad over 1.5 s while the body stands
        state = body(k, k * 0.005, x=0.06).model_copy(update={"link_angles": [0.2 * (k - 100) / 300, 0.0]})
        node.step(k, {"body": state, "estop": None, "command": None, "resume": None})
    assert not [e for e in events if e[0] == "run.finished"], "a moving link is progress"
    for k in range(400, 700):  # then the arm only bounces inside the range it has reached, for 1.5 s
        state = body(k, k * 0.005, x=0.06).model_copy(update={"link_angles": [0.2 - 0.05 * (k % 2), 0.0]})
        node.step(k, {"body": state, "estop": None, "command": None, "resume": None})
    finished = [e[2] for e in events if e[0] == "run.finished"]
    assert [(f["ok"], f["climbed"]) for f in finished] == [(False, False)]


def test_estop_means_zero_references_and_a_fault(tmp_path):
    node, events = supervisor(tmp_path, twist=[0.2, 0.0, 0.0])
    assert any(v != 0 for v in step(node, 300, 1.5)["ref"].v_ref)
    out = step(node, 301, 1.505, estop=EStop(source="test", reason="button"))
    assert all(v == 0.0 for v in out["ref"].v_ref) and out["status"].phase == "fault"
    assert "button" in out["status"].fault
    assert ("fault.safe_stop", "critical") in [(k, lv) for k, lv, _ in events]
    assert all(v == 0.0 for v in step(node, 302, 1.51)["ref"].v_ref), "a fault latches"


def test_lost_node_means_a_safe_stop(tmp_path):
    node, _ = supervisor(tmp_path, twist=[0.2, 0.0, 0.0])
    node.on_liveliness("drive.3", True)
    assert step(node, 300, 1.5)["status"].phase == "driving"
    node.on_liveliness("drive.3", False)
    out = step(node, 301, 1.505)
    assert out["status"].phase == "fault" and "drive.3" in out["status"].fault
    assert all(v == 0.0 for v in out["ref"].v_ref)


def test_a_lost_node_is_reported_at_once_without_a_step(tmp_path):
    """In lockstep a dead drive stalls the plant: the fault cannot wait for the next body state."""
    node, events = supervisor(tmp_path, twist=[0.2, 0.0, 0.0])
    node.on_liveliness("estimator", False)
    assert [(k, lv) for k, lv, _ in events] == [("fault.safe_stop", "critical")]


def test_a_restarted_drive_leaves_a_safe_stop_that_only_a_resume_ends(tmp_path):
    sets = ["mode=realtime", "drive.restart={policy: on-failure, max_restarts: 2}"]
    node, events = supervisor(tmp_path, sets=sets, twist=[0.2, 0.0, 0.0], ramp_s=0.5)
    node.on_liveliness("drive.3", False)
    assert [(k, lv) for k, lv, _ in events] == [("fault.safe_stop", "error")], "error: the run goes on, stopped"
    early = Resume(source="test", reason="too early")
    assert step(node, 300, 1.5, resume=early)["status"].phase == "fault", "drive.3 is not back yet"
    assert [k for k, _, _ in events if k.startswith("resume")] == ["resume.refused"]
    node.on_liveliness("drive.3", True)
    assert step(node, 301, 1.505, resume=early)["status"].phase == "fault", "a resume counts once"
    out = step(node, 302, 1.51, resume=Resume(source="test", reason="go"))
    assert out["status"].phase == "driving" and "run.resumed" in [k for k, _, _ in events]
    assert all(v == 0.0 for v in out["ref"].v_ref), "the start ramp runs again from the resume"
    later = step(node, 402, 1.76)  # half the ramp after the resume
    want = flat_wheel_speeds(node.mission.vehicle, 0.1, 0.0, 0.0)
    assert later["ref"].v_ref == pytest.approx(want)


def test_an_estop_is_not_resumable(tmp_path):
    node, events = supervisor(tmp_path, sets=["mode=realtime"], twist=[0.2, 0.0, 0.0])
    step(node, 300, 1.5, estop=EStop(source="test", reason="button"))
    assert step(node, 301, 1.505, resume=Resume(source="test"))["status"].phase == "fault"
    assert "resume.refused" in [k for k, _, _ in events]


def test_backward_drives_toward_negative_x(tmp_path):
    node, _ = supervisor(tmp_path, "compose/step125.yaml", sets=["scene.direction=backward"])
    vehicle = node.mission.vehicle
    out = step(node, 400, 2.0)
    assert out["ref"].v_ref == pytest.approx(flat_wheel_speeds(vehicle, -0.25, 0.0, 0.0))


def test_a_body_command_past_the_limits_is_refused_and_the_last_good_one_kept(tmp_path):
    node, events = supervisor(tmp_path, twist=[0.2, 0.0, 0.0], ramp_s=0.1)
    good = node.step(
        300, {"body": body(300, 1.5), "estop": None, "resume": None, "command": BodyCommand(vx=0.1, vy=0.0, wz=0.0)}
    )
    mad = BodyCommand(vx=1e300, vy=0.0, wz=0.0)
    out = node.step(301, {"body": body(301, 1.505), "estop": None, "resume": None, "command": mad})
    assert out["ref"].v_ref == pytest.approx(good["ref"].v_ref)
    assert [k for k, _, _ in events].count("input.refused") == 1


def test_a_body_state_of_another_vehicle_is_refused(tmp_path):
    node, events = supervisor(tmp_path)
    wrong = BodyState(tick=3, t=0.015, link_angles=[0.0] * 5, pitch=0.0, roll=0.0)
    out = node.step(3, {"body": wrong, "estop": None, "resume": None, "command": None})
    assert all(v == 0.0 for v in out["ref"].v_ref) and out["status"].tick == 3  # zeros: lockstep goes on
    assert [k for k, _, _ in events] == ["input.refused"]


def test_a_straight_mission_holds_its_line_and_an_open_loop_one_does_not(tmp_path):
    turned = [0.0, 0.0, math.sin(0.05), math.cos(0.05)]  # 0.1 rad left of the start heading
    for hold, want_wz in ((None, 0.0), ({}, -0.2)):
        node, _ = supervisor(tmp_path, "compose/step125.yaml", ramp_s=0.0, hold_line=hold)
        first = BodyState(tick=0, t=0.0, link_angles=None, pitch=0.0, roll=0.0, pose=[0, 0, 0.2, 0, 0, 0, 1])
        node.step(0, {"body": first, "estop": None, "command": None, "resume": None})
        later = BodyState(tick=1, t=0.5, link_angles=None, pitch=0.0, roll=0.0, pose=[0.1, 0, 0.2, *turned])
        out = node.step(1, {"body": later, "estop": None, "command": None, "resume": None})
        want = flat_wheel_speeds(node.mission.vehicle, 0.25, 0.0, want_wz)
        assert out["ref"].v_ref == pytest.approx(want)


def test_an_operator_twist_is_not_corrected(tmp_path):
    node, _ = supervisor(tmp_path, "compose/step125.yaml", ramp_s=0.0)
    cmd = BodyCommand(vx=0.1, vy=0.0, wz=0.3)
    for tick, psi in ((0, 0.0), (1, 0.4)):
        pose = [0.0, 0.0, 0.2, 0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)]
        b = BodyState(tick=tick, t=0.5 * tick, link_angles=None, pitch=0.0, roll=0.0, pose=pose)
        out = node.step(tick, {"body": b, "estop": None, "command": cmd, "resume": None})
    assert out["ref"].v_ref == pytest.approx(flat_wheel_speeds(node.mission.vehicle, 0.1, 0.0, 0.3))
