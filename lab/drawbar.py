"""`holostep experiment drawbar`: the contact model checked inside pybullet, on a drawbar-pull rig.

One wheel of the vehicle is pressed on a surface with a known normal load and driven at an imposed
slip ratio: its rim speed and the carriage's speed are both held by velocity motors, so the contact
slides at exactly that slip, and the traction force over the normal force it passes is compared
with the curve's value. The wheel's friction is set every step by the same code the vehicle runs on
(services.sim.wheel_contact), from the slip that code measures. Slip 0 cannot be imposed (a rolling
wheel passes whatever force it is asked for): there the carriage is free and a drawbar load ramps up
until the wheel breaks away; the pull it held last, over the normal force, is the grip at zero slip.

The floor case rolls along x on a horizontal plane; the face case rolls up a vertical wall, as a
wheel pressed against the step face by the vehicle does. Gravity is off: the load is the press force.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pybullet as pb

from services.sim.contact import friction_coefficient
from services.sim.wheel_contact import cross, dot, probe, set_friction
from services.sim.world import configure_engine
from services.vehicle import Vehicle, wheel_inertia, wheel_share

SLIPS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
PHYSICS_HZ = 1000
RIM_SPEED = 0.25  # m/s: the paper's travel speed
SETTLE_S, MEASURE_S = 0.4, 0.3
RAMP_N_PER_S = 20.0  # drawbar load ramp at zero slip: slow, so breakaway overshoots by under 1 %
BREAKAWAY_SLIP = 0.002  # the wheel still rolls below this
HOLD = 1e4  # N or N m: velocity motors strong enough that the contact cannot slow them
# (surface normal pointing at the wheel, travel direction): the floor rolls along x, the face up z
SURFACES = {"floor": ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), "face": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0))}
# The load on both surfaces is one wheel's static share of the weight (services.vehicle.wheel_share):
# Bullet adds a roughly constant 0.5 N to sliding friction, so the load sets the relative error.


RIG = """<robot name="drawbar">
<link name="world"/>
<link name="carriage"><inertial><mass value="1"/>{inertia}</inertial></link>
<link name="press"><inertial><mass value="1"/>{inertia}</inertial></link>
<link name="wheel"><inertial><mass value="{mass}"/>
<inertia ixx="{i_d}" ixy="0" ixz="0" iyy="{i_d}" iyz="0" izz="{i_spin}"/></inertial>
<collision><geometry><cylinder radius="{r}" length="{width}"/></geometry></collision></link>
<joint name="travel" type="prismatic"><parent link="world"/><child link="carriage"/><axis xyz="{t}"/>
<limit lower="-100" upper="100" effort="1e9" velocity="100"/></joint>
<joint name="load" type="prismatic"><parent link="carriage"/><child link="press"/><axis xyz="{n}"/>
<limit lower="-1" upper="1" effort="1e9" velocity="100"/></joint>
<joint name="spin" type="continuous"><parent link="press"/><child link="wheel"/>
<origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"""
INERTIA = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
TRAVEL, LOAD, SPIN = 0, 1, 2


@dataclass(frozen=True)
class Point:
    slip: float  # imposed
    mu_model: float
    mu_measured: float
    slip_measured: float
    normal_n: float


def _rig(client: int, vehicle: Vehicle, normal: tuple[float, ...], travel: tuple[float, ...]) -> int:
    """The rig with its wheel centre at the origin and the surface one radius away along -normal."""
    w = vehicle.wheels[0]
    i_spin = wheel_inertia(vehicle, 0)[0]
    urdf = RIG.format(
        inertia=INERTIA, mass=w.mass, r=w.radius, width=w.width, i_spin=i_spin, i_d=i_spin,
        t=" ".join(map(str, travel)), n=" ".join(map(str, normal)),
    )  # fmt: skip
    fd, path = tempfile.mkstemp(suffix=".urdf")
    with os.fdopen(fd, "w") as fh:
        fh.write(urdf)
    try:
        flags = pb.URDF_USE_IMPLICIT_CYLINDER
        rig = pb.loadURDF(path, [0, 0, 0], useFixedBase=True, flags=flags, physicsClientId=client)
    finally:
        os.unlink(path)
    for j in (TRAVEL, LOAD, SPIN):
        pb.changeDynamics(rig, j, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=client)
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    # a plane's normal is its local z: turn it onto `normal` about z x normal
    axis = cross((0.0, 0.0, 1.0), normal)
    orn = pb.getQuaternionFromAxisAngle(axis, math.acos(normal[2])) if any(axis) else (0.0, 0.0, 0.0, 1.0)
    pos = [-w.radius * c for c in normal]
    surface = pb.createMultiBody(0.0, plane, basePosition=pos, baseOrientation=orn, physicsClientId=client)
    pb.changeDynamics(surface, -1, lateralFriction=1.0, physicsClientId=client)  # Bullet multiplies both sides
    return rig


def _traction(client: int, rig: int, travel: tuple[float, ...]) -> tuple[float, float]:
    """(traction along the travel direction, normal force) the wheel's contacts pass now."""
    cps = pb.getContactPoints(bodyA=rig, linkIndexA=SPIN, physicsClientId=client)
    f = sum(cp[10] * dot(cp[11], travel) + cp[12] * dot(cp[13], travel) for cp in cps)
    return abs(f), sum(cp[9] for cp in cps)


def measure(vehicle: Vehicle, surface: str, slip: float) -> Point:
    """One point of the curve on `surface` ('floor' or 'face')."""
    normal, travel = SURFACES[surface]
    load = wheel_share(vehicle)
    w, fr = vehicle.wheels[0], vehicle.friction
    c = pb.connect(pb.DIRECT)
    try:
        configure_engine(c, PHYSICS_HZ, gravity=0.0)
        rig = _rig(c, vehicle, normal, travel)
        omega = RIM_SPEED / w.radius
        ground = RIM_SPEED * (1.0 - slip)
        pb.resetJointState(rig, TRAVEL, 0.0, targetVelocity=ground, physicsClientId=c)
        pb.resetJointState(rig, SPIN, 0.0, targetVelocity=omega, physicsClientId=c)
        pb.setJointMotorControl2(rig, SPIN, pb.VELOCITY_CONTROL, targetVelocity=omega, force=HOLD, physicsClientId=c)
        free = slip == 0.0
        pb.setJointMotorControl2(
            rig, TRAVEL, pb.VELOCITY_CONTROL, targetVelocity=ground, force=0.0 if free else HOLD, physicsClientId=c
        )
        pb.setJointMotorControl2(rig, LOAD, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        settle = int(SETTLE_S * PHYSICS_HZ)
        steps = settle + int((2.0 * load * fr.peak_mu / RAMP_N_PER_S if free else MEASURE_S) * PHYSICS_HZ)
        mus, slips, normals = [], [], []
        pull = 0.0
        for k in range(steps):
            normal_now, s_now = probe(c, rig, [SPIN], [w.radius])
            set_friction(c, rig, SPIN, s_now[0], fr)
            pb.setJointMotorControl2(rig, LOAD, pb.TORQUE_CONTROL, force=-load, physicsClientId=c)
            if free:  # the drawbar load, against the travel, from the end of settling on
                pull = RAMP_N_PER_S * max(0, k - settle) / PHYSICS_HZ
                pb.setJointMotorControl2(rig, TRAVEL, pb.TORQUE_CONTROL, force=-pull, physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
            if k < settle:
                continue
            f, n = _traction(c, rig, travel)
            if free and abs(s_now[0]) > BREAKAWAY_SLIP:
                break
            if n > 0.0:
                mus.append((pull if free else f) / n)
                slips.append(s_now[0])
                normals.append(n)
        if not mus:
            raise RuntimeError(f"drawbar {surface} at slip {slip}: the wheel never touched the surface")
        measured = mus[-1] if free else sum(mus) / len(mus)  # at zero slip: the pull it broke away at
        return Point(
            slip=slip,
            mu_model=friction_coefficient(slip, fr.peak_mu, fr.sliding_mu, fr.peak_slip),
            mu_measured=measured,
            slip_measured=sum(slips) / len(slips),
            normal_n=sum(normals) / len(normals),
        )
    finally:
        pb.disconnect(physicsClientId=c)


def curve(vehicle: Vehicle, surface: str, slips: tuple[float, ...] = SLIPS) -> list[Point]:
    return [measure(vehicle, surface, s) for s in slips]


def experiment(vehicle: Vehicle, plot: Path | None = None) -> dict[str, Any]:
    """Both curves, the acceptance figures of each, and (with `plot`) a PNG of model and measurement."""
    result: dict[str, Any] = {"vehicle": vehicle.name, "rim_speed_m_s": RIM_SPEED}
    for surface, name in (("floor", "curve"), ("face", "face_curve")):
        points = curve(vehicle, surface)
        result[name] = [asdict(p) for p in points]
        peak = max(p.mu_model for p in points)
        at = {p.slip: p.mu_measured for p in points}
        result[f"{surface}_checks"] = {
            "normal_load_n": wheel_share(vehicle),
            "max_rel_error": max(abs(p.mu_measured - p.mu_model) / p.mu_model for p in points),
            "mu_2pct_over_peak": at[0.02] / peak,
            "mu_full_slip_below_peak": at[1.0] < max(at.values()),
        }
    if plot is not None:
        _plot(vehicle, result, plot)
        result["plot"] = str(plot)
    return result


def _plot(vehicle: Vehicle, result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (name, title) in zip(axes, (("curve", "floor"), ("face_curve", "step face")), strict=True):
        pts = result[name]
        fr = vehicle.friction
        fine = [i / 200 for i in range(201)]
        model = [friction_coefficient(s, fr.peak_mu, fr.sliding_mu, fr.peak_slip) for s in fine]
        ax.plot(fine, model, label="model (adhesion limit)")
        ax.plot([p["slip_measured"] for p in pts], [p["mu_measured"] for p in pts], "o", label="pybullet rig")
        ax.set_title(f"{title}, normal load {pts[0]['normal_n']:.0f} N")
        ax.set_xlabel("slip ratio S")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("traction / normal load")
    axes[0].legend(loc="lower right")
    fig.suptitle(f"Drawbar pull, {result['vehicle']}, rim speed {result['rim_speed_m_s']} m/s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
