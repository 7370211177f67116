"""Holding the mission's line: the correction's geometry, its bounds, and that it keeps a drifting body on the line."""

from __future__ import annotations

import math

import pytest

from services.pose import yaw
from services.supervisor.track import Line, TrackSettings, correction, line_from


def pose(x: float, y: float, psi: float) -> list[float]:
    return [x, y, 0.2, 0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)]


def test_yaw_of_a_quaternion_with_pitch_is_its_heading():
    # heading 0.7 rad, then pitched 0.3 rad about the body's y: q = q_z(0.7) * q_y(0.3)
    cz, sz, cy, sy = math.cos(0.35), math.sin(0.35), math.cos(0.15), math.sin(0.15)
    q = [-sz * sy, cz * sy, sz * cy, cz * cy]
    assert yaw(q) == pytest.approx(0.7)


def test_on_the_line_there_is_nothing_to_correct():
    line = line_from(pose(0.3, -0.2, 1.0))
    far_along = pose(0.3 + 2 * math.cos(1.0), -0.2 + 2 * math.sin(1.0), 1.0)
    assert correction(line, far_along, TrackSettings()) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_heading_error_turns_back_and_offset_moves_back_in_the_body_frame():
    s = TrackSettings(heading_gain=2.0, lateral_gain=1.0)
    line = Line(0.0, 0.0, 0.0)
    assert correction(line, pose(0.5, 0.0, 0.1), s)[2] == pytest.approx(-0.2)
    # 0.1 m left of the line, facing along it: move right, i.e. -y in the body frame
    assert correction(line, pose(0.5, 0.1, 0.0), s)[:2] == pytest.approx((0.0, -0.1))
    # the same offset facing world +y: world -y is the body's -x
    dvx, dvy, _ = correction(line, pose(0.5, 0.1, math.pi / 2), TrackSettings(max_yaw_rate=10.0))
    assert (dvx, dvy) == pytest.approx((-0.1, 0.0), abs=1e-12)


def test_the_correction_is_bounded_and_the_heading_error_wraps():
    s = TrackSettings(max_yaw_rate=0.5, max_lateral_speed=0.15)
    dvx, dvy, dwz = correction(Line(0.0, 0.0, 3.1), pose(0.0, -5.0, -3.1), s)
    assert math.hypot(dvx, dvy) == pytest.approx(0.15)
    # -3.1 is 0.083 rad past +3.1, not 6.2 rad short of it: a small turn back, not a full bound
    assert dwz == pytest.approx(-2.0 * (2 * math.pi - 6.2))


@pytest.mark.parametrize("held", [True, False])
def test_a_body_yawed_by_a_constant_disturbance_stays_on_the_line_only_when_held(held):
    """Holonomic body at 0.25 m/s with a 0.2 rad/s yaw disturbance (one side slipping), 10 s."""
    dt, s = 0.005, TrackSettings()
    x = y = psi = 0.0
    line = line_from(pose(x, y, psi))
    for _ in range(2000):
        dvx, dvy, dwz = correction(line, pose(x, y, psi), s) if held else (0.0, 0.0, 0.0)
        vx, vy, wz = 0.25 + dvx, dvy, 0.2 + dwz
        x += dt * (math.cos(psi) * vx - math.sin(psi) * vy)
        y += dt * (math.sin(psi) * vx + math.cos(psi) * vy)
        psi += dt * wz
    if held:
        assert abs(psi) < 0.11 and abs(y) < 0.05  # steady heading error 0.2 / 2 rad, offset pulled back
    else:
        assert abs(psi) > 1.9 and y > 1.5  # turned two radians, 1.8 m off the line
