"""The vehicle description: one YAML file read by the sim, the supervisor's kinematics and the recorder.

This module is the single place that answers geometry questions (where is wheel i for these link
angles, which way does it drive, what rim speed does a body twist need), so that the sim, the
kinematics and the 3D view can never disagree about the robot.

Frames: the body frame has x forward, y left, z up, origin at the body's centre of mass. A passive
link turns about `axis` through `pivot`; its angle is positive when the link's tip rises relative to
the body (so the springs, limits and the supervisor all share one sign). A link may carry a roll
sub-link at its tip: a free joint about `roll.axis` that lets the wheel pair on it share load. A
wheel may sit on a sprung vertical slide (`mount`), so that a wheel which would otherwise be a
redundant rigid contact carries a load set by its spring. The geometry queries take roll joints
and mounts at their design pose (0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class VehicleFileError(ValueError):
    """A vehicle file that cannot be used; one line per mistake, each naming file, field and what is allowed."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _unit(v: Sequence[float], what: str) -> tuple[float, ...]:
    n = math.sqrt(sum(c * c for c in v))
    if abs(n - 1.0) > 1e-3:
        raise ValueError(f"{what} must be a unit vector (length 1), got length {n:.4f}")
    return tuple(float(c) / n for c in v)


class Group(StrEnum):
    front = "front"
    middle = "middle"
    rear = "rear"


class Body(_Model):
    mass: Positive  # kg
    size: tuple[Positive, Positive, Positive]  # m, collision box x, y, z centred on the origin
    inertia: tuple[Positive, Positive, Positive]  # kg m^2, principal moments about x, y, z
    start_height: Positive  # m, body origin above flat floor with all link angles 0 and wheels touching


class RollJoint(_Model):
    """A free joint at the link tip; two wheels rigid on one link would share load arbitrarily."""

    axis: Vec3 = (1.0, 0.0, 0.0)
    limit: Positive = 0.35  # rad, symmetric
    damping: NonNegative = 0.2  # N m s/rad
    mass: Positive = 0.5  # kg
    inertia: tuple[Positive, Positive, Positive] = (0.005, 0.001, 0.005)

    _axis_unit = field_validator("axis")(lambda v: _unit(v, "roll axis"))


class Link(_Model):
    """A passive suspension arm; spring torque -(preload + rate*angle) pushes its tip down."""

    name: str
    parent: Literal["body"] = "body"
    pivot: Vec3  # m, body frame
    axis: Vec3  # unit, body frame; positive rotation lifts the tip
    arm: Vec3  # unit, body frame direction pivot -> tip at angle 0
    length: Positive  # m, pivot -> tip
    spring_rate: NonNegative  # N m/rad
    spring_preload: float  # N m at angle 0
    damping: NonNegative  # N m s/rad: the linkage's damper
    friction: NonNegative = 0.0  # N m: the pivot bearing's Coulomb torque (services.sim.plant.bearing_torque)
    limits: tuple[float, float]  # rad, lower, upper
    mass: Positive  # kg
    inertia: tuple[Positive, Positive, Positive]  # kg m^2 about the link's centre (mid-arm)
    roll: RollJoint | None = None

    _axis_unit = field_validator("axis")(lambda v: _unit(v, "link axis"))
    _arm_unit = field_validator("arm")(lambda v: _unit(v, "link arm"))

    @model_validator(mode="after")
    def _check(self) -> Link:
        if not self.limits[0] < 0.0 < self.limits[1]:
            raise ValueError("limits must satisfy lower < 0 < upper (angle 0 is the design pose)")
        if abs(float(np.dot(self.axis, self.arm))) > 1e-3:
            raise ValueError("arm must be perpendicular to axis")
        return self

    @property
    def tip(self) -> Vec3:
        """Tip position in the body frame at angle 0."""
        return tuple(p + self.length * a for p, a in zip(self.pivot, self.arm, strict=True))  # type: ignore[return-value]


class Mount(_Model):
    """A sprung vertical slide between a wheel and its carrier: a spring-loaded drive unit.

    The wheel (with its motor) rides on a slide along the carrier's z axis; a spring pushes it down
    with preload + spring_rate * travel (travel positive up) plus damping on the travel rate. A
    wheel rigid on a carrier that other rigid wheels already hold in place is a redundant contact:
    its share of the load is statically indeterminate (in the sim it floats at ~0 or keeps whatever
    the settle left). On a slide its load is the spring's force, whatever the others do.
    """

    spring_rate: NonNegative  # N/m
    preload: NonNegative  # N pushing the wheel down at travel 0 (the design pose)
    damping: NonNegative  # N s/m
    travel: tuple[float, float]  # m, lower, upper; positive lifts the wheel towards its carrier
    mass: Positive  # kg, the slide's moving part without the wheel
    inertia: tuple[Positive, Positive, Positive] = (1e-4, 1e-4, 1e-4)  # kg m^2

    @model_validator(mode="after")
    def _check(self) -> Mount:
        if not self.travel[0] < 0.0 < self.travel[1]:
            raise ValueError("travel must satisfy lower < 0 < upper (travel 0 is the design pose)")
        return self


class Wheel(_Model):
    name: str
    group: Group
    carrier: str  # "body" or a link name
    position: Vec3  # m, wheel centre: body frame if on the body, else offset from the link tip at angle 0
    drive_direction: tuple[float, float]  # unit, body xy; positive rotation drives the body along it
    radius: Positive  # m
    width: Positive  # m
    mass: Positive  # kg
    # Collider: a ridge this wide on the mid-plane stands crown_height proud of the full-width
    # cylinder, so the contact sits on the mid-plane as on an omni wheel's roller (0: flat cylinder).
    crown_width: Positive = 0.005  # m
    crown_height: NonNegative = 0.0005  # m
    mount: Mount | None = None  # None: rigid on its carrier

    _dir_unit = field_validator("drive_direction")(lambda v: _unit(v, "drive_direction"))


class Motor(_Model):
    """Per-wheel actuator; a linear torque-speed line from torque_limit at stall to 0 at no_load_speed."""

    torque_limit: Positive  # N m at the wheel
    rotor_inertia: NonNegative  # kg m^2, reflected to the wheel shaft
    no_load_speed: Positive | None = None  # rad/s at the wheel; None means no torque-speed limit


class Friction(_Model):
    """Slip-dependent wheel-ground friction, see services.sim.contact.friction_coefficient."""

    peak_mu: Positive
    sliding_mu: Positive
    peak_slip: Annotated[float, Field(gt=0, lt=1)]
    axle_mu: NonNegative  # friction along the axle, where the free rollers turn

    @model_validator(mode="after")
    def _check(self) -> Friction:
        if self.sliding_mu > self.peak_mu:
            raise ValueError("sliding_mu must not exceed peak_mu (grip falls past the peak)")
        return self


class Vehicle(_Model):
    name: str
    body: Body
    links: list[Link]
    wheels: list[Wheel] = Field(min_length=2)  # plural-wheel estimation compares each wheel with the others
    motor: Motor
    friction: Friction

    @model_validator(mode="after")
    def _check(self) -> Vehicle:
        names = [lk.name for lk in self.links]
        if len(set(names)) != len(names) or "body" in names:
            raise ValueError("link names must be unique and not 'body'")
        wheel_names = [w.name for w in self.wheels]
        if len(set(wheel_names)) != len(wheel_names):
            raise ValueError("wheel names must be unique")
        for w in self.wheels:
            if w.carrier != "body" and w.carrier not in names:
                raise ValueError(f"wheel {w.name}: carrier must be 'body' or one of {names}, got {w.carrier!r}")
        return self

    def link_index(self, name: str) -> int:
        return [lk.name for lk in self.links].index(name)

    @property
    def total_mass(self) -> float:
        links = sum(lk.mass + (lk.roll.mass if lk.roll else 0.0) for lk in self.links)
        mounts = sum(w.mount.mass for w in self.wheels if w.mount is not None)
        return self.body.mass + links + mounts + sum(w.mass for w in self.wheels)


def load_vehicle(path: str | Path) -> Vehicle:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise VehicleFileError(f"{path}: cannot read YAML: {' '.join(str(e).split())}") from None
    try:
        return Vehicle.model_validate(data)
    except ValidationError as e:
        lines = []
        for err in e.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "<top level>"
            lines.append(f"{path}: field '{loc}': {' '.join(str(err['msg']).split())}")
        raise VehicleFileError("\n".join(lines)) from None


# ---- geometry ---------------------------------------------------------------------------------


def _rot(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross's arithmetic for two 3-vectors, term for term (so results are bit-identical),
    without its axis handling, which cost more than the supervisor's whole tick."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _angles(vehicle: Vehicle, link_angles: Sequence[float] | None) -> list[float]:
    if link_angles is None:
        return [0.0] * len(vehicle.links)
    if len(link_angles) != len(vehicle.links):
        raise ValueError(f"expected {len(vehicle.links)} link angles, got {len(link_angles)}")
    return [float(a) for a in link_angles]


def _wheel_frames(vehicle: Vehicle, link_angles: Sequence[float] | None) -> list[tuple[np.ndarray, np.ndarray]]:
    """(centre, rotation) of each wheel's carrier motion in the body frame."""
    angles = _angles(vehicle, link_angles)
    out = []
    for w in vehicle.wheels:
        if w.carrier == "body":
            out.append((np.asarray(w.position, dtype=float), np.eye(3)))
            continue
        j = vehicle.link_index(w.carrier)
        lk = vehicle.links[j]
        r = _rot(lk.axis, angles[j])
        pivot = np.asarray(lk.pivot)
        centre = pivot + r @ (np.asarray(lk.tip) - pivot + np.asarray(w.position))
        out.append((centre, r))
    return out


def wheel_positions(vehicle: Vehicle, link_angles: Sequence[float] | None = None) -> list[Vec3]:
    """Forward kinematics: wheel centres in the body frame (roll sub-links and mounts at 0)."""
    return [tuple(float(c) for c in p) for p, _ in _wheel_frames(vehicle, link_angles)]  # type: ignore[misc]


def wheel_share(vehicle: Vehicle) -> float:
    """One wheel's static share of the vehicle's weight, N."""
    return vehicle.total_mass * 9.81 / len(vehicle.wheels)


def wheel_inertia(vehicle: Vehicle, wheel: int) -> tuple[float, float]:
    """(free, loaded) inertia at wheel i's shaft, kg m^2: the wheel as a disc plus the motor's reflected
    rotor, in the air; and with a wheel's share of the whole vehicle's mass at its rim, on the ground."""
    w = vehicle.wheels[wheel]
    free = 0.5 * w.mass * w.radius**2 + vehicle.motor.rotor_inertia
    return free, free + wheel_share(vehicle) / 9.81 * w.radius**2


def flat_wheel_speeds(vehicle: Vehicle, vx: float, vy: float, wz: float) -> list[float]:
    """Rim speed references (m/s) on flat floor: v_i = d_i . (v + w x r_i) at the design pose."""
    out = []
    for w, (x, y, _) in zip(vehicle.wheels, wheel_positions(vehicle), strict=True):
        dx, dy = w.drive_direction
        out.append(float(dx * (vx - wz * y) + dy * (vy + wz * x)))
    return out


def flat_jacobian(vehicle: Vehicle) -> np.ndarray:
    """7x3 map from body twist (vx, vy, wz) to rim speeds; rank 3 means holonomic."""
    cols = [flat_wheel_speeds(vehicle, *e) for e in np.eye(3)]
    return np.array(cols).T


def wheel_speeds(
    vehicle: Vehicle,
    link_angles: Sequence[float] | None,
    body_pitch: float,
    vx: float,
    vy: float,
    wz: float,
    *,
    link_rates: Sequence[float] | None = None,
    pitch_rate: float = 0.0,
) -> list[float]:
    """Rim speed references (m/s) from the body configuration (after the series' IROS 2004 report).

    A rolling wheel's centre moves at r*w along the terrain, whatever the terrain's slope, so the
    rim speed is the wheel centre's velocity within the wheel's rolling plane (the plane normal to
    its axle), signed by the drive direction. The centre's velocity is the commanded horizontal
    body twist plus what the body's pitch rate and each link's rate add at the wheel's position
    given by the link geometry: a front wheel whose link is swinging up the step face must turn
    faster than the body travels. Without link rates only the configuration (wheel positions,
    tilted directions) enters; without link angles this is `flat_wheel_speeds`. `body_pitch` is
    the plant's BodySample.pitch (ZYX Euler, positive nose down).
    """
    if link_angles is None:
        return flat_wheel_speeds(vehicle, vx, vy, wz)
    angles = _angles(vehicle, link_angles)
    rates = [0.0] * len(angles) if link_rates is None else [float(r) for r in link_rates]
    pitch = _rot((0.0, 1.0, 0.0), body_pitch)  # body -> heading frame (level, yawed with the body)
    v_body = np.array([vx, vy, 0.0])
    w_body = np.array([0.0, pitch_rate, wz])
    out = []
    frames = _wheel_frames(vehicle, angles)
    for w, (centre, r) in zip(vehicle.wheels, frames, strict=True):
        p = pitch @ centre
        vel = v_body + _cross(w_body, p)
        if w.carrier != "body":
            j = vehicle.link_index(w.carrier)
            lk = vehicle.links[j]
            axis = pitch @ np.asarray(lk.axis)
            vel = vel + rates[j] * _cross(axis, p - pitch @ np.asarray(lk.pivot))
        dx, dy = w.drive_direction
        tilt = pitch @ r
        d = tilt @ np.array([dx, dy, 0.0])
        a = tilt @ np.array([-dy, dx, 0.0])
        in_plane = vel - float(np.dot(vel, a)) * a
        speed = float(np.linalg.norm(in_plane))
        out.append(math.copysign(speed, float(np.dot(in_plane, d))) if speed > 0.0 else 0.0)
    return out
