"""The supervisor's core with no runtime: its phases, safe stops, resume rule and input filter."""

from __future__ import annotations

import pytest

from schemas.messages import BodyCommand, BodyState, EStop, Resume
from services.sim.scene import Scene
from services.supervisor.mission import Decision, Mission, MissionSettings, Notice
from services.vehicle import Vehicle, flat_wheel_speeds, load_vehicle

DT = 0.005
STEP = Scene(kind="step", step_height=0.125, step_distance=0.6)
# The default vehicle's trailing wheel edge is 0.406 m behind the body origin, so with the 0.05 m margin
# the body is past the 0.6 m face from x = 1.056 m on.
BEHIND_THE_FACE, PAST_THE_FACE = 1.0, 1.1


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return load_vehicle("compose/vehicles/default.yaml")


def mission(vehicle: Vehicle, scene: Scene = STEP, *, restarted=frozenset(), realtime=False, **settings) -> Mission:
    return Mission(MissionSettings(**settings), vehicle, scene, DT, restarted=frozenset(restarted), realtime=realtime)


def body(t: float, x: float = 0.0, z: float = 0.2, pitch: float = 0.0, roll: float = 0.0, links=None) -> BodyState:
    pose = [x, 0.0, z, 0.0, 0.0, 0.0, 1.0]
    return BodyState(tick=round(t / DT), t=t, link_angles=links, pitch=pitch, roll=roll, pose=pose)


def at(m: Mission, t: float, **kw) -> Decision:
    """One tick at time t; the inputs other than the body state are keywords of Mission.step."""
    inputs = {k: kw.pop(k) for k in ("estop", "command", "resume") if k in kw}
    return m.step(round(t / DT), body(t, **kw), **inputs)


def told(d: Decision) -> list[Notice]:
    """What a tick tells, without the once-a-second progress report."""
    return [n for n in d.notices if n.kind != "progress"]


def kinds(d: Decision) -> list[str]:
    return [n.kind for n in told(d)]


def test_a_step_is_climbed_only_when_past_the_face_up_and_upright(vehicle):
    m = mission(vehicle, ramp_s=0.1)
    assert at(m, 0.0, z=0.2).status.phase == "driving"
    assert at(m, 1.0, x=BEHIND_THE_FACE, z=0.33).status.phase == "driving", "up, but not past the face"
    assert at(m, 1.1, x=PAST_THE_FACE, z=0.2).status.phase == "driving", "past, but not risen"
    assert at(m, 1.2, x=PAST_THE_FACE, z=0.33, pitch=0.7).status.phase == "driving", "pitched: not upright"
    assert at(m, 1.3, x=PAST_THE_FACE, z=0.33, roll=-0.7).status.phase == "driving", "rolled: not upright"
    stopping = at(m, 1.4, x=PAST_THE_FACE, z=0.33)
    assert stopping.status.phase == "stopping" and m.climbed
    assert any(v != 0.0 for v in stopping.ref.v_ref), "the stop ramps down, it does not cut"
    assert at(m, 1.45, x=PAST_THE_FACE, z=0.33).status.phase == "stopping", "half way down the ramp"
    done = at(m, 1.5, x=PAST_THE_FACE, z=0.33)
    assert done.status.phase == "done" and all(v == 0.0 for v in done.ref.v_ref)
    [finished] = [n for n in told(done) if n.kind == "run.finished"]
    assert (finished.text, finished.data["ok"], finished.data["climbed"]) == ("climbed the step", True, True)


def test_a_step_not_climbed_by_the_time_limit_fails(vehicle):
    m = mission(vehicle, time_limit_s=0.5, ramp_s=0.1)
    assert at(m, 0.495).status.phase == "driving"
    assert at(m, 0.5).status.phase == "stopping"
    done = at(m, 0.6)
    assert done.status.phase == "done"
    [finished] = [n for n in told(done) if n.kind == "run.finished"]
    assert (finished.text, finished.data["ok"], finished.data["climbed"]) == ("did not climb in time", False, False)


def test_a_step_mission_without_progress_stalls_and_one_creeping_on_does_not(vehicle):
    creeping = mission(vehicle, stall_s=1.0, ramp_s=0.1)
    for k in range(601):  # 1.5 cm every 0.5 s for 3 s
        assert at(creeping, k * DT, x=0.015 * (k // 100)).status.phase == "driving"
    standing = mission(vehicle, stall_s=1.0, ramp_s=0.1)
    phases = {at(standing, k * DT, x=0.005).status.phase for k in range(201)}
    assert phases == {"driving"}, "1.0 s without progress is not past stall_s yet"
    assert at(standing, 1.005, x=0.005).status.phase == "stopping"
    done = at(standing, 1.105, x=0.005)
    [finished] = [n for n in told(done) if n.kind == "run.finished"]
    assert (finished.text, finished.data["ok"]) == ("stalled: no progress in 1 s", False)


def test_an_estop_is_final(vehicle):
    m = mission(vehicle, Scene(), restarted={"drive"}, realtime=True, twist=[0.2, 0.0, 0.0])
    assert any(v != 0.0 for v in at(m, 1.0).ref.v_ref)
    stopped = at(m, 1.005, estop=EStop(source="test", reason="button"))
    assert stopped.status.phase == "fault" and stopped.ref.torque_off and all(v == 0.0 for v in stopped.ref.v_ref)
    assert [(n.kind, n.level) for n in told(stopped)] == [("fault.safe_stop", "critical")]
    assert m.liveliness("drive.3", False) == [], "already stopped: nothing more to tell"
    m.liveliness("drive.3", True)
    refused = at(m, 1.01, resume=Resume(source="test"))
    assert refused.status.phase == "fault" and kinds(refused) == ["resume.refused"]
    assert "not resumable (e-stop from test: button)" in told(refused)[0].text
    again = at(m, 1.015, estop=EStop(source="test", reason="button"))
    assert told(again) == [], "a latched stop is not reported twice"


def test_a_restarted_node_lost_in_realtime_is_resumed_once_it_is_back(vehicle):
    m = mission(vehicle, Scene(), restarted={"drive"}, realtime=True, twist=[0.2, 0.0, 0.0], ramp_s=0.5)
    assert at(m, 1.0).status.phase == "driving"
    [lost] = m.liveliness("drive.3", False)
    assert (lost.kind, lost.level, lost.data) == ("fault.safe_stop", "error", {"node": "drive.3", "resumable": True})
    go = Resume(source="test", reason="go")
    early = at(m, 1.005, resume=go)
    assert early.status.phase == "fault" and told(early)[0].text == "from test: waiting for drive.3"
    assert m.liveliness("drive.3", True) == []
    assert at(m, 1.01, resume=go).status.phase == "fault", "a resume counts once"
    resumed = at(m, 1.015, resume=Resume(source="test", reason="again"))
    assert resumed.status.phase == "driving" and kinds(resumed) == ["run.resumed"]
    assert all(v == 0.0 for v in resumed.ref.v_ref), "the start ramp runs again from the resume"
    later = at(m, 1.265)  # half the ramp after the resume
    assert later.ref.v_ref == pytest.approx(flat_wheel_speeds(vehicle, 0.1, 0.0, 0.0))
    at(m, 1.27, estop=EStop(source="test", reason="button"))
    after_estop = at(m, 1.275, resume=Resume(source="test"))
    assert after_estop.status.phase == "fault", "an e-stop is final even after a resumable stop"


@pytest.mark.parametrize(
    ("restarted", "realtime", "why"),
    [
        (set(), True, "not resumable (lost node drive.3)"),  # the launcher does not bring it back
        ({"drive"}, False, "not resumable (lost node drive.3)"),  # lockstep: the plant stalled with it
    ],
)
def test_a_lost_node_that_does_not_come_back_in_a_run_is_not_resumable(vehicle, restarted, realtime, why):
    m = mission(vehicle, Scene(), restarted=restarted, realtime=realtime, twist=[0.2, 0.0, 0.0])
    [lost] = m.liveliness("drive.3", False)
    assert lost.level == "critical" and lost.data["resumable"] is False
    m.liveliness("drive.3", True)
    refused = at(m, 1.0, resume=Resume(source="test"))
    assert refused.status.phase == "fault" and [(n.kind, n.text) for n in told(refused)] == [
        ("resume.refused", f"from test: {why}")
    ]


def test_a_resume_while_driving_is_refused(vehicle):
    m = mission(vehicle, Scene(), twist=[0.2, 0.0, 0.0])
    refused = at(m, 1.0, resume=Resume(source="test"))
    assert refused.status.phase == "driving" and told(refused)[0].text == "from test: not stopped"


@pytest.mark.parametrize(
    "mad",
    [BodyCommand(vx=1.5, vy=1.5, wz=0.0), BodyCommand(vx=0.0, vy=0.0, wz=-4.5)],
    ids=["speed", "yaw rate"],
)
def test_an_operator_command_beyond_the_limits_is_refused_and_the_last_good_one_kept(vehicle, mad):
    m = mission(vehicle, Scene(), twist=[0.2, 0.0, 0.0], ramp_s=0.1)
    limit = BodyCommand(vx=2.0, vy=0.0, wz=4.0)  # on the limits: accepted
    good = at(m, 1.0, command=limit)
    assert told(good) == [] and good.ref.v_ref == pytest.approx(flat_wheel_speeds(vehicle, 2.0, 0.0, 4.0))
    out = at(m, 1.005, command=mad)
    assert out.ref.v_ref == pytest.approx(good.ref.v_ref)
    assert [(n.kind, n.data) for n in told(out)] == [("input.refused", {"count": 1})]
    assert told(at(m, 1.01, command=mad)) == [], "the same command is judged once"


def test_a_body_state_of_another_vehicle_is_refused_with_zero_references(vehicle):
    m = mission(vehicle, Scene(), twist=[0.2, 0.0, 0.0])
    out = at(m, 1.0, links=[0.0] * 5)
    assert all(v == 0.0 for v in out.ref.v_ref) and out.status.phase == "driving"
    assert [n.text for n in told(out)] == ["body/state: 5 link angles, the vehicle has 2 links"]


def test_progress_is_told_once_a_second_of_sim_time(vehicle):
    m = mission(vehicle, Scene(), twist=[0.2, 0.0, 0.0])
    progress = [n.tick for k in range(601) for n in at(m, k * DT).notices if n.kind == "progress"]
    assert progress == [200, 400, 600]
