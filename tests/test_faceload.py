"""The face-load rig on the whole vehicle, with grip to spare: a kerb lower than the wheel's radius
is rolled over with little torque; a face higher than it is climbed, which takes more, and the
same whatever its height (what made the calibration's chance of a climb flat in height)."""

import pytest

from lab.faceload import TAU_CEILING, one
from services.vehicle import load_vehicle

VEHICLE = "compose/vehicles/paper-friction-limited.yaml"


@pytest.mark.slow  # three climbs of the whole vehicle, about 30 s here
def test_a_face_above_the_wheel_radius_takes_one_torque_at_any_height_and_more_than_a_kerb():
    vehicle = load_vehicle(VEHICLE)
    kerb, low, high = (one(vehicle, h, "ample") for h in (30, 95, 145))
    assert all(p.top_nm is not None and p.top_nm < TAU_CEILING for p in (kerb, low, high)), (kerb, low, high)
    assert abs(high.lift_nm - low.lift_nm) <= 0.02 * low.lift_nm, (low, high)
    assert min(low.lift_nm, high.lift_nm) > 1.5 * kerb.lift_nm, (kerb, low, high)
