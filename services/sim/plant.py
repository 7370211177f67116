"""`SimPlant`: the pybullet implementation of the Plant interface.

Each plant owns one DIRECT-mode physics client, so several can live in one process (the bench, the
determinism test, batch experiments) without sharing state. Everything the physics depends on is
a function of (vehicle, scene, rates, seed) and the torque sequence, so reruns are bit-identical.

Per physics substep the plant re-applies what Bullet would otherwise not model:
the motor's torque-speed line, the passive links' springs, dampers and bearing friction, the roll joints' damping,
the sprung wheel mounts' springs and dampers, and each wheel's slip-dependent friction
coefficient (see services.sim.contact).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pybullet as pb

from services.plant import BodySample, PlantSample, WheelSample
from services.sim.multibody import VehicleBody, build_vehicle
from services.sim.scene import Scene
from services.sim.wheel_contact import probe, set_friction
from services.sim.world import build_scene, configure_engine
from services.vehicle import Vehicle

# 200 Hz: the wheel PI loop's crossover sits near 10-25 Hz, so 8-20 samples per period; a lockstep
# tick over Zenoh with 7 drive agents and the estimator fits in 5 ms on two cores, 1 ms would not.
DEFAULT_CONTROL_HZ = 200
SETTLE_S = 0.5  # s of settling with zero torque before t = 0, so every run starts at rest on its wheels


# rad/s: a bearing's Coulomb friction is a tanh of this width, so a resting joint has no chatter
BEARING_SMOOTHING = 0.05


def bearing_torque(friction: float, rate: float) -> float:
    """Coulomb friction of a pivot bearing, regularised at rest."""
    return -friction * math.tanh(rate / BEARING_SMOOTHING)


def motor_torque(vehicle: Vehicle, command: float, omega: float) -> float:
    """Torque the motor can actually deliver: the stall limit, and when motoring (torque and speed
    of one sign) the linear torque-speed line that reaches zero at the no-load speed."""
    m = vehicle.motor
    tau = max(-m.torque_limit, min(m.torque_limit, command))
    if m.no_load_speed is not None and tau * omega > 0.0:
        avail = m.torque_limit * max(0.0, 1.0 - abs(omega) / m.no_load_speed)
        tau = math.copysign(min(abs(tau), avail), tau)
    return tau


class SimPlant:
    """configure -> activate -> (read, write)* -> deactivate, with physics in lockstep with write()."""

    def __init__(
        self,
        vehicle: Vehicle,
        scene: Scene,
        physics_hz: int = 1000,
        control_hz: int = DEFAULT_CONTROL_HZ,
        seed: int | None = None,
    ) -> None:
        if physics_hz % control_hz != 0:
            raise ValueError(f"physics_hz ({physics_hz}) must be a multiple of control_hz ({control_hz})")
        self.vehicle = vehicle
        self.scene = scene
        self.physics_hz = physics_hz
        self.control_hz = control_hz
        self.substeps = physics_hz // control_hz
        self.seed = seed  # None: the scene's perturbation seed
        self._client: int | None = None
        self._vb: VehicleBody | None = None
        self._active = False
        self._tick = 0
        self._n = len(vehicle.wheels)
        self._radii = [w.radius for w in vehicle.wheels]
        self._applied = [0.0] * self._n  # mean applied torque over the last control period
        self._slip = [0.0] * self._n
        self._normal = [0.0] * self._n
        self._faults: list[str] = []

    # ---- lifecycle ------------------------------------------------------------------------

    def configure(self) -> None:
        """Build the world and let the vehicle settle on its springs."""
        if self._client is not None:
            self.deactivate()
        c = pb.connect(pb.DIRECT)
        self._client = c
        configure_engine(c, self.physics_hz)
        build_scene(self.scene, c)
        dx, dy, yaw = self.scene.start_offset(self.seed)
        z = self.vehicle.body.start_height + 0.002
        self._vb = build_vehicle(self.vehicle, c, (dx, dy, z), yaw)
        for _ in range(int(SETTLE_S * self.physics_hz)):
            self._physics_step([0.0] * self._n)
        self._tick = 0
        self._applied = [0.0] * self._n

    def activate(self) -> None:
        if self._client is None:
            self.configure()
        self._active = True

    def deactivate(self) -> None:
        if self._client is not None:
            pb.disconnect(physicsClientId=self._client)
        self._client = None
        self._vb = None
        self._active = False

    # ---- I/O --------------------------------------------------------------------------------

    @property
    def link_names(self) -> list[str]:
        """Names for `BodySample.link_poses`: 'body' then the multibody links in pybullet order."""
        assert self._vb is not None, "configure() first"
        return ["body", *self._vb.link_names]

    @property
    def t(self) -> float:
        return self._tick / self.control_hz

    def write(self, torques: Sequence[float]) -> None:
        """Apply wheel torques (N m, clipped by the motor model) for one control period."""
        if not self._active:
            raise RuntimeError("SimPlant.write() before activate()")
        if len(torques) != self._n:
            raise ValueError(f"expected {self._n} torques, got {len(torques)}")
        cmd = []
        for i, tau in enumerate(torques):
            tau = float(tau)
            if not math.isfinite(tau):
                self._faults.append(f"wheel {self.vehicle.wheels[i].name}: non-finite torque, applied 0")
                tau = 0.0
            cmd.append(tau)
        total = [0.0] * self._n
        for _ in range(self.substeps):
            applied = self._physics_step(cmd)
            total = [a + b for a, b in zip(total, applied, strict=True)]
        self._applied = [a / self.substeps for a in total]
        self._tick += 1

    def read(self) -> PlantSample:
        assert self._client is not None and self._vb is not None, "configure() first"
        c, vb = self._client, self._vb
        wheel_states = pb.getJointStates(vb.body_id, vb.wheel_joints, physicsClientId=c)
        wheels = [
            WheelSample(angle=float(s[0]), omega=float(s[1]), load=float(a))
            for s, a in zip(wheel_states, self._applied, strict=True)
        ]
        links = pb.getJointStates(vb.body_id, vb.link_joints, physicsClientId=c)
        pos, orn = pb.getBasePositionAndOrientation(vb.body_id, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(vb.body_id, physicsClientId=c)
        roll, pitch, _ = pb.getEulerFromQuaternion(orn)
        n = pb.getNumJoints(vb.body_id, physicsClientId=c)
        frames = pb.getLinkStates(vb.body_id, list(range(n)), physicsClientId=c)
        link_poses = [[float(v) for v in (*pos, *orn)]]
        link_poses += [[float(v) for v in (*f[4], *f[5])] for f in frames]
        body = BodySample(
            link_angles=[float(s[0]) for s in links],
            pitch=float(pitch),
            roll=float(roll),
            pose=[float(v) for v in (*pos, *orn)],
            twist=[float(v) for v in (*lin, *ang)],
            link_poses=link_poses,
            contact_forces=[float(f) for f in self._normal],
            slip_ratio=[float(s) for s in self._slip],
        )
        faults, self._faults = self._faults, []
        return PlantSample(t=float(self.t), wheels=wheels, body=body, faults=faults)

    # ---- physics ----------------------------------------------------------------------------

    def _physics_step(self, cmd: Sequence[float]) -> list[float]:
        """One Bullet step: contact friction from slip, motor limits, link springs. Returns the
        wheel torques applied."""
        c, vb, veh = self._client, self._vb, self.vehicle
        assert c is not None and vb is not None
        self._normal, self._slip = probe(c, vb.body_id, vb.wheel_joints, self._radii)
        for i, j in enumerate(vb.wheel_joints):
            set_friction(c, vb.body_id, j, self._slip[i], veh.friction)
        idx = vb.wheel_joints + vb.link_joints + vb.roll_joints + vb.mount_joints
        joints = pb.getJointStates(vb.body_id, idx, physicsClientId=c)
        applied = [motor_torque(veh, cmd[i], joints[i][1]) for i in range(self._n)]
        forces = list(applied)
        for k, lk in enumerate(veh.links):
            q, dq = joints[self._n + k][0], joints[self._n + k][1]
            forces.append(-(lk.spring_preload + lk.spring_rate * q) - lk.damping * dq + bearing_torque(lk.friction, dq))
        rolls = [lk.roll for lk in veh.links if lk.roll is not None]
        base = self._n + len(veh.links)
        for k, ro in enumerate(rolls):
            forces.append(-ro.damping * joints[base + k][1])
        base += len(rolls)
        mounts = [w.mount for w in veh.wheels if w.mount is not None]
        for k, mo in enumerate(mounts):
            q, dq = joints[base + k][0], joints[base + k][1]
            forces.append(-(mo.preload + mo.spring_rate * q) - mo.damping * dq)
        pb.setJointMotorControlArray(vb.body_id, idx, pb.TORQUE_CONTROL, forces=forces, physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
        return applied
