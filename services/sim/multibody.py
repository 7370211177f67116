"""Build the vehicle multibody in pybullet from a `Vehicle`.

The URDF is generated from the vehicle file (written to a temporary file only because loadURDF
reads paths) so that inertia comes from the file and revolute limits become Bullet joint-limit
constraints; `changeDynamics` joint limits did not take in the prototype. Joint indices are looked
up by name from getJointInfo, never assumed, because Bullet orders links depth-first.

A wheel with a `mount` hangs on a hub link on a prismatic joint (the sprung slide) between its
carrier and its own spin joint; the plant applies the mount's spring and damper.

Each wheel's collider is a crowned cylinder (see `_wheel_collision`). Only the body box and the
wheels collide: the arms are thin in reality and a collision shape on them would only add snags on
the step edge that the real robot does not have.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from services.vehicle import Vehicle


@dataclass(frozen=True)
class VehicleBody:
    """Handle of one built vehicle: body id and joint indices in vehicle-file order."""

    body_id: int
    wheel_joints: list[int]
    link_joints: list[int]
    roll_joints: list[int]
    mount_joints: list[int]  # one per wheel with a mount, in vehicle-file order
    link_names: list[str]  # pybullet link order (index 0 .. n-1), base not included


def _f(v) -> str:
    return " ".join(f"{float(c):.9g}" for c in v)


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def _inertial(mass: float, inertia, xyz=(0.0, 0.0, 0.0)) -> str:
    ixx, iyy, izz = inertia
    return (
        f'<inertial><origin xyz="{_f(xyz)}" rpy="0 0 0"/><mass value="{mass:.9g}"/>'
        f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/></inertial>'
    )


def _wheel_collision(radius: float, width: float, crown_width: float, crown_height: float) -> str:
    """The wheel's collider: a full-width cylinder, and a narrow ridge on the mid-plane standing
    `crown_height` proud of it (the crown; the cylinder's radius is reduced by that much, so the
    rolling radius stays `radius`). A flat cylinder's lowest points form a line across its width,
    and Bullet puts the contact at one end of it, off the wheel's mid-plane; an omni wheel rests on
    one barrel-shaped roller whose contact lies on the mid-plane. The full-width cylinder behind
    the ridge still takes the step face and edge (the ridge alone sinks into the face on impact)."""
    if crown_height <= 0.0:
        return f'<collision><geometry><cylinder radius="{radius:.9g}" length="{width:.9g}"/></geometry></collision>'
    return (
        f'<collision><geometry><cylinder radius="{radius - crown_height:.9g}" length="{width:.9g}"/></geometry>'
        f'</collision><collision><geometry><cylinder radius="{radius:.9g}" length="{min(crown_width, width):.9g}"/>'
        f"</geometry></collision>"
    )


def vehicle_urdf(vehicle: Vehicle) -> str:
    """URDF text. Each wheel's link frame has x = drive direction, z = axle (z x d), so the wheel
    joint turns about +z and the collider's local z is the axle, which is what Bullet's anisotropic
    friction scaling is expressed in."""
    parts = [f'<robot name="{vehicle.name}">']
    b = vehicle.body
    parts.append(
        f'<link name="body">{_inertial(b.mass, b.inertia)}'
        f'<collision><geometry><box size="{_f(b.size)}"/></geometry></collision></link>'
    )
    carrier_link = {"body": "body"}
    carrier_origin = {"body": np.zeros(3)}  # carrier frame origin in the body frame at angle 0
    for lk in vehicle.links:
        mid = 0.5 * lk.length * np.asarray(lk.arm)
        parts.append(f'<link name="{lk.name}">{_inertial(lk.mass, lk.inertia, mid)}</link>')
        lo, hi = lk.limits
        parts.append(
            f'<joint name="link_{lk.name}" type="revolute"><parent link="body"/><child link="{lk.name}"/>'
            f'<origin xyz="{_f(lk.pivot)}" rpy="0 0 0"/><axis xyz="{_f(lk.axis)}"/>'
            f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="1000" velocity="100"/></joint>'
        )
        tip_rel = np.asarray(lk.tip) - np.asarray(lk.pivot)
        if lk.roll is None:
            carrier_link[lk.name] = lk.name
            carrier_origin[lk.name] = np.asarray(lk.pivot)
            continue
        ro = lk.roll
        sub = f"{lk.name}_roll"
        parts.append(f'<link name="{sub}">{_inertial(ro.mass, ro.inertia)}</link>')
        parts.append(
            f'<joint name="roll_{lk.name}" type="revolute"><parent link="{lk.name}"/><child link="{sub}"/>'
            f'<origin xyz="{_f(tip_rel)}" rpy="0 0 0"/><axis xyz="{_f(ro.axis)}"/>'
            f'<limit lower="{-ro.limit:.9g}" upper="{ro.limit:.9g}" effort="1000" velocity="100"/></joint>'
        )
        carrier_link[lk.name] = sub
        carrier_origin[lk.name] = np.asarray(lk.tip)
    j_rotor = vehicle.motor.rotor_inertia
    for w in vehicle.wheels:
        if w.carrier == "body":
            pos = np.asarray(w.position)
        else:
            lk = vehicle.links[vehicle.link_index(w.carrier)]
            tip = np.asarray(lk.tip) + np.asarray(w.position)
            pos = tip - carrier_origin[w.carrier]
        dx, dy = w.drive_direction
        rot = np.array([[dx, 0.0, -dy], [dy, 0.0, dx], [0.0, -1.0, 0.0]])  # columns d, -z, z x d
        i_spin = 0.5 * w.mass * w.radius**2 + j_rotor
        # The rotor's inertia only adds to the spin axis, but Bullet rejects tensors that break the
        # triangle inequality, so the diametral moments are raised to half the spin moment.
        i_dia = max(w.mass * (3 * w.radius**2 + w.width**2) / 12, 0.5 * i_spin)
        parent = carrier_link[w.carrier]
        if w.mount is not None:
            # The slide: a hub link at the wheel centre, aligned with the carrier, on a prismatic
            # joint along the carrier's z; the wheel then turns on the hub.
            mo, hub = w.mount, f"{w.name}_mount"
            lo, hi = mo.travel
            parts.append(f'<link name="{hub}">{_inertial(mo.mass, mo.inertia)}</link>')
            parts.append(
                f'<joint name="mount_{w.name}" type="prismatic"><parent link="{parent}"/><child link="{hub}"/>'
                f'<origin xyz="{_f(pos)}" rpy="0 0 0"/><axis xyz="0 0 1"/>'
                f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="1000" velocity="100"/></joint>'
            )
            parent, pos = hub, np.zeros(3)
        parts.append(
            f'<link name="{w.name}">{_inertial(w.mass, (i_dia, i_dia, i_spin))}'
            f"{_wheel_collision(w.radius, w.width, w.crown_width, w.crown_height)}</link>"
        )
        parts.append(
            f'<joint name="wheel_{w.name}" type="continuous"><parent link="{parent}"/>'
            f'<child link="{w.name}"/><origin xyz="{_f(pos)}" rpy="{_f(_rpy(rot))}"/>'
            f'<axis xyz="0 0 1"/></joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


def build_vehicle(vehicle: Vehicle, client: int, position: tuple[float, float, float], yaw: float) -> VehicleBody:
    """Load the vehicle at `position` (body origin) and `yaw`, with every motor set to torque control."""
    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="holostep_")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(vehicle_urdf(vehicle))
        body = pb.loadURDF(
            path,
            basePosition=position,
            baseOrientation=pb.getQuaternionFromEuler([0.0, 0.0, yaw]),
            flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_IMPLICIT_CYLINDER,
            physicsClientId=client,
        )
    finally:
        os.unlink(path)
    by_name = {}
    link_names = []
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        info = pb.getJointInfo(body, j, physicsClientId=client)
        by_name[info[1].decode()] = j
        link_names.append(info[12].decode())
    wheels = [by_name[f"wheel_{w.name}"] for w in vehicle.wheels]
    links = [by_name[f"link_{lk.name}"] for lk in vehicle.links]
    rolls = [by_name[f"roll_{lk.name}"] for lk in vehicle.links if lk.roll is not None]
    mounts = [by_name[f"mount_{w.name}"] for w in vehicle.wheels if w.mount is not None]
    n = len(link_names)
    # Bullet's defaults would hide the model: velocity motors that hold every joint, and damping.
    pb.setJointMotorControlArray(body, list(range(n)), pb.VELOCITY_CONTROL, forces=[0.0] * n, physicsClientId=client)
    for j in range(-1, n):
        pb.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=client)
    return VehicleBody(body, wheels, links, rolls, mounts, link_names)
