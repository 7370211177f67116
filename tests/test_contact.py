"""Grip falls past the peak slip: on the pure curve, and on one wheel in pybullet."""

import os
import tempfile

import pybullet as pb
import pytest

from services.sim.contact import friction_coefficient, slip_ratio

PEAK, SLIDING, PEAK_SLIP = 1.0, 0.7, 0.15


def mu(s: float) -> float:
    return friction_coefficient(s, PEAK, SLIDING, PEAK_SLIP)


def test_curve_peaks_at_peak_slip_and_falls_to_sliding():
    grid = [i / 200 for i in range(201)]
    values = [mu(s) for s in grid]
    assert max(values) == pytest.approx(PEAK)
    assert grid[values.index(max(values))] == pytest.approx(PEAK_SLIP)
    past = [v for s, v in zip(grid, values, strict=True) if s >= PEAK_SLIP]
    assert all(a >= b for a, b in zip(past, past[1:], strict=False))  # never rises again
    assert mu(1.0) == pytest.approx(SLIDING) and mu(2.0) == SLIDING
    assert mu(-0.3) == mu(0.3)  # braking grips like driving


def test_curve_is_smooth():
    h = 1e-6
    for s in (PEAK_SLIP, 1.0, 0.5, 0.05):
        assert abs(mu(s + h) - mu(s - h)) < 1e-5


def test_slip_ratio_guards_standstill_and_clips():
    assert slip_ratio(0.0, 0.3) == 0.0
    assert slip_ratio(0.2, 0.0) == 1.0
    assert slip_ratio(0.2, 0.1) == pytest.approx(0.5)
    assert slip_ratio(0.1, 5.0) == -1.0


INERTIA = '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>'
RIG = """<robot name="rig">
<link name="world"/>
<link name="cart"><inertial><mass value="5000"/>{inertia}</inertial></link>
<link name="load"><inertial><mass value="{load}"/>{inertia}</inertial></link>
<link name="wheel"><inertial><mass value="0.6"/>
<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0033"/></inertial>
<collision><geometry><cylinder radius="{r}" length="0.035"/></geometry></collision></link>
<joint name="x" type="prismatic"><parent link="world"/><child link="cart"/><axis xyz="1 0 0"/>
<limit lower="-100" upper="100" effort="1e6" velocity="100"/></joint>
<joint name="z" type="prismatic"><parent link="cart"/><child link="load"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1e6" velocity="100"/></joint>
<joint name="spin" type="continuous"><parent link="load"/><child link="wheel"/>
<origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"""


def traction_at_slip(slip: float, r: float = 0.066, load: float = 10.0, v: float = 0.2) -> tuple[float, float, float]:
    """Mean traction force (N), normal force (N) and measured slip of one wheel held near `slip`.

    The wheel rides a free 5 t cart (so its speed barely changes) and a PI torque loop holds the
    spin that gives `slip` at the cart's measured speed; its friction is set from the measured slip
    every step, as the plant does, and traction is read from the contact's friction forces.
    """
    c = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(1e-3, physicsClientId=c)
        pb.setPhysicsEngineParameter(enableConeFriction=0, physicsClientId=c)
        floor = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c), physicsClientId=c)
        pb.changeDynamics(floor, -1, lateralFriction=1.0, physicsClientId=c)  # Bullet multiplies both sides
        fd, path = tempfile.mkstemp(suffix=".urdf")
        with os.fdopen(fd, "w") as fh:
            fh.write(RIG.format(load=load, r=r, inertia=INERTIA))
        rig = pb.loadURDF(path, [0, 0, r], useFixedBase=True, flags=pb.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=c)
        os.unlink(path)
        for j in range(3):
            pb.changeDynamics(rig, j, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=c)
        pb.setJointMotorControlArray(rig, [0, 1, 2], pb.VELOCITY_CONTROL, forces=[0, 0, 0], physicsClientId=c)
        pb.resetJointState(rig, 0, 0.0, targetVelocity=v, physicsClientId=c)
        pb.resetJointState(rig, 2, 0.0, targetVelocity=v / r, physicsClientId=c)
        forces, normals, slips, integral = [], [], [], 0.0
        for k in range(600):
            x_state, spin_state = pb.getJointStates(rig, [0, 2], physicsClientId=c)
            s = slip_ratio(r * spin_state[1], x_state[1])
            pb.changeDynamics(rig, 2, lateralFriction=mu(s), physicsClientId=c)
            target = x_state[1] / (r * (1.0 - slip * min(1.0, k / 200)))
            err = target - spin_state[1]
            integral += err * 1e-3
            tau = 2.0 * err + 200.0 * integral  # explicit PI torque, as the plant's wheels are driven
            pb.setJointMotorControl2(rig, 2, pb.TORQUE_CONTROL, force=tau, physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
            if k >= 400:
                cps = pb.getContactPoints(bodyA=rig, linkIndexA=2, physicsClientId=c)
                forces.append(sum(cp[10] * cp[11][0] + cp[12] * cp[13][0] for cp in cps))
                normals.append(sum(cp[9] for cp in cps))
                slips.append(s)
        n = len(forces)
        return abs(sum(forces) / n), sum(normals) / n, sum(slips) / n
    finally:
        pb.disconnect(physicsClientId=c)


def test_one_pybullet_wheel_loses_traction_past_the_peak():
    """Below the peak Bullet's contact partly sticks (slip is not held exactly), so the claim is
    made where it matters: past the peak, traction follows the curve down as the wheel spins."""
    runs = [traction_at_slip(s) for s in (0.3, 0.5, 0.7, 0.95)]
    traction = [f for f, _, _ in runs]
    for f, n, s in runs:
        assert n == pytest.approx(10.6 * 9.81, rel=0.02)  # load + wheel
        assert f == pytest.approx(mu(s) * n, rel=0.05)
    assert all(a > b for a, b in zip(traction, traction[1:], strict=False))
    assert traction[0] > 1.25 * traction[-1]
