"""Each wheel's normal force and slip from Bullet's contacts, and its friction set from the curve.

One place for both the vehicle (services.sim.plant) and the drawbar rig (lab.drawbar),
so the rig checks the very code the vehicle runs on. A wheel link's local z axis is its axle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pybullet as pb

from services.sim.contact import friction_coefficient, slip_ratio


def cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def probe(client: int, body: int, joints: Sequence[int], radii: Sequence[float]) -> tuple[list[float], list[float]]:
    """(normal force, slip ratio) per wheel from the last step's contacts.

    The slip uses the wheel centre's speed along the rolling tangent of the wheel's strongest
    contact (axle x contact normal): on the floor that is the horizontal drive direction, on the
    step face it is vertical, so a wheel climbing the face is not counted as spinning.
    """
    n = len(joints)
    normal = [0.0] * n
    best: list[tuple[float, tuple[float, float, float]] | None] = [None] * n
    wheel_of = {j: i for i, j in enumerate(joints)}
    for cp in pb.getContactPoints(bodyA=body, physicsClientId=client):
        i = wheel_of.get(cp[3])
        if i is None:
            continue
        normal[i] += cp[9]
        if best[i] is None or cp[9] > best[i][0]:
            best[i] = (cp[9], cp[7])
    states = pb.getLinkStates(body, list(joints), computeLinkVelocity=1, physicsClientId=client)
    spins = pb.getJointStates(body, list(joints), physicsClientId=client)
    slips = []
    for i in range(n):
        orn, vel = states[i][1], states[i][6]
        m = pb.getMatrixFromQuaternion(orn)
        axle = (m[2], m[5], m[8])
        b = best[i]
        t = cross(axle, b[1] if b is not None else (0.0, 0.0, 1.0))
        norm = math.sqrt(dot(t, t))
        v = dot(vel, t) / norm if norm > 1e-9 else 0.0
        slips.append(slip_ratio(radii[i] * spins[i][1], v))
    return normal, slips


def set_friction(client: int, body: int, joint: int, slip: float, fr) -> None:
    """The wheel's friction limit from its slip (`fr`: services.vehicle.Friction), with the axle
    direction's low friction as an anisotropic factor on the link's local z."""
    mu = friction_coefficient(slip, fr.peak_mu, fr.sliding_mu, fr.peak_slip)
    pb.changeDynamics(
        body, joint, lateralFriction=mu, anisotropicFriction=[1.0, 1.0, fr.axle_mu / mu], physicsClientId=client
    )
