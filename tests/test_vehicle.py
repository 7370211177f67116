"""The vehicle file and the geometry queries everyone else relies on."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from services.vehicle import (
    VehicleFileError,
    flat_jacobian,
    flat_wheel_speeds,
    load_vehicle,
    wheel_positions,
    wheel_speeds,
)

DEFAULT = Path(__file__).resolve().parents[1] / "compose" / "vehicles" / "default.yaml"


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(DEFAULT)


def test_default_file_loads(vehicle):
    assert len(vehicle.wheels) == 7
    assert all(w.radius == 0.066 for w in vehicle.wheels)
    assert {w.group.value for w in vehicle.wheels} == {"front", "middle", "rear"}
    assert 20.0 <= vehicle.total_mass <= 40.0


def _broken(tmp_path, mutate) -> Path:
    data = yaml.safe_load(DEFAULT.read_text())
    mutate(data)
    p = tmp_path / "broken.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["body"].update(colour="red"), "body.colour"),
        (lambda d: d["wheels"][2].update(radius="big"), "wheels.2.radius"),
        (lambda d: d["motor"].update(torque_limit=-1), "motor.torque_limit"),
        (lambda d: d["wheels"][0].update(drive_direction=[1.0, 1.0]), "wheels.0.drive_direction"),
    ],
)
def test_broken_file_names_file_and_field_in_one_line(tmp_path, mutate, field):
    path = _broken(tmp_path, mutate)
    with pytest.raises(VehicleFileError) as e:
        load_vehicle(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert str(path) in msg and field in msg


def test_unreadable_yaml_is_a_vehicle_file_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("body: [unclosed")
    with pytest.raises(VehicleFileError, match="bad.yaml"):
        load_vehicle(p)


def test_holonomic_jacobian_has_rank_3(vehicle):
    assert np.linalg.matrix_rank(flat_jacobian(vehicle)) == 3


def test_pure_forward_spins_every_wheel_forward(vehicle):
    assert all(v > 0 for v in flat_wheel_speeds(vehicle, 0.25, 0.0, 0.0))


def test_forward_kinematics_lifts_the_front_pair(vehicle):
    base = wheel_positions(vehicle)
    lifted = wheel_positions(vehicle, [0.3, 0.0])
    for w, p0, p1 in zip(vehicle.wheels, base, lifted, strict=True):
        if w.group.value == "front":
            assert p1[2] - p0[2] == pytest.approx(0.34 * np.sin(0.3), abs=1e-9)
        else:
            assert p1 == pytest.approx(p0)


twist = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(twist, twist, twist)
def test_flat_speeds_are_linear_and_match_the_configured_version_at_rest(vx, vy, wz):
    v = load_vehicle(DEFAULT)
    flat = flat_wheel_speeds(v, vx, vy, wz)
    assert flat == pytest.approx(list(flat_jacobian(v) @ [vx, vy, wz]), abs=1e-12)
    assert wheel_speeds(v, None, 0.0, vx, vy, wz) == flat
    assert wheel_speeds(v, [0.0, 0.0], 0.0, vx, vy, wz) == pytest.approx(flat, abs=1e-12)


def test_a_rising_link_speeds_up_its_wheels(vehicle):
    """A front arm swinging up the step face: its wheels must turn faster than the body moves."""
    still = wheel_speeds(vehicle, [0.2, 0.0], 0.0, 0.25, 0.0, 0.0)
    rising = wheel_speeds(vehicle, [0.2, 0.0], 0.0, 0.25, 0.0, 0.0, link_rates=[1.0, 0.0])
    for w, a, b in zip(vehicle.wheels, still, rising, strict=True):
        if w.group.value == "front":
            assert b > a
        else:
            assert b == pytest.approx(a)
