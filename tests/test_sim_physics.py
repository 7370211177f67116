"""The sim's physics: holonomic on flat floor, climbs a 125 mm step both ways, deterministic.

The wheel loops here are a tiny local PI (the real drive controller lives elsewhere); references
are the flat kinematics, i.e. the paper's "standard" controller without any slip handling.
"""

import math
from pathlib import Path

import pytest

from lab.ringing import ring_down_s
from services.plant import PlantSample
from services.sim.plant import SimPlant
from services.sim.scene import Scene, StartPerturbation
from services.vehicle import Vehicle, flat_wheel_speeds, load_vehicle

DEFAULT = Path(__file__).resolve().parents[1] / "compose" / "vehicles" / "default.yaml"
STEP = 0.125


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return load_vehicle(DEFAULT)


class PI:
    """Per-wheel rim-speed PI with the motor's torque limit and conditional-integration anti-windup."""

    def __init__(self, vehicle: Vehicle, dt: float, kp: float = 0.6, ki: float = 6.0) -> None:
        self.v, self.dt, self.kp, self.ki = vehicle, dt, kp, ki
        self.integral = [0.0] * len(vehicle.wheels)

    def __call__(self, refs: list[float], sample: PlantSample) -> list[float]:
        lim = self.v.motor.torque_limit
        out = []
        for i, (w, ref) in enumerate(zip(self.v.wheels, refs, strict=True)):
            e = ref / w.radius - sample.wheels[i].omega
            u = self.kp * e + self.ki * self.integral[i]
            if abs(u) < lim or u * e < 0:
                self.integral[i] += e * self.dt
            out.append(max(-lim, min(lim, self.kp * e + self.ki * self.integral[i])))
        return out


def drive(plant: SimPlant, twist: tuple[float, float, float], seconds: float) -> list[PlantSample]:
    pi = PI(plant.vehicle, 1.0 / plant.control_hz)
    refs = flat_wheel_speeds(plant.vehicle, *twist)
    s = plant.read()
    out = [s]
    for _ in range(round(seconds * plant.control_hz)):
        plant.write(pi(refs, s))
        s = plant.read()
        out.append(s)
    return out


def started(vehicle: Vehicle, scene: Scene, seed: int | None = None) -> SimPlant:
    p = SimPlant(vehicle, scene, seed=seed)
    p.configure()
    p.activate()
    return p


def yaw_of(s: PlantSample) -> float:
    qx, qy, qz, qw = s.body.pose[3:]
    return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def body_twist(s: PlantSample) -> tuple[float, float, float]:
    vx, vy, _, _, _, wz = s.body.twist
    c, sn = math.cos(yaw_of(s)), math.sin(yaw_of(s))
    return c * vx + sn * vy, -sn * vx + c * vy, wz


@pytest.mark.parametrize("twist", [(0.25, 0.0, 0.0), (0.0, 0.25, 0.0), (0.0, 0.0, 0.6), (0.2, 0.1, 0.3)])
def test_holonomic_twist_tracking_on_flat_floor(vehicle, twist):
    plant = started(vehicle, Scene(kind="flat"))
    samples = drive(plant, twist, 3.0)
    plant.deactivate()
    tail = samples[-plant.control_hz :]  # the last second, after settling
    mean = [sum(body_twist(s)[k] for s in tail) / len(tail) for k in range(3)]
    scale = [1.0, 1.0, 0.3]  # m per rad: a yaw rate counts at the wheels' ~0.3 m lever
    size = max(abs(c) * k for c, k in zip(twist, scale, strict=True))
    for got, want, k in zip(mean, twist, scale, strict=True):
        assert abs(got - want) * k <= 0.05 * size, (mean, twist)


def test_pure_sideways_does_not_drift_in_yaw(vehicle):
    plant = started(vehicle, Scene(kind="flat"))
    samples = drive(plant, (0.0, 0.25, 0.0), 8.2)
    plant.deactivate()
    travelled = samples[-1].body.pose[1] - samples[0].body.pose[1]
    assert travelled >= 2.0
    assert abs(math.degrees(yaw_of(samples[-1]) - yaw_of(samples[0]))) < 2.0


# A wheel below 30 % of the mean normal force passes under a third of the traction the others can
# and its share is no longer set by the design but by millimetres of tolerance; a redundant rigid
# contact shows up as ~0 %. The design gives ~75 % (24 N on the middle three against a 31 N mean).
MIN_LOAD_SHARE = 0.3


@pytest.mark.parametrize("speed", [0.0, 0.25, -0.25])
def test_every_wheel_carries_load_on_flat_floor(vehicle, speed):
    """At rest after settling, and every tick of the last second of a 3 s cruise at 0.25 m/s."""
    plant = started(vehicle, Scene(kind="flat"))
    samples = [plant.read()] if speed == 0.0 else drive(plant, (speed, 0.0, 0.0), 3.0)[-plant.control_hz :]
    plant.deactivate()
    weight = vehicle.total_mass * 9.81
    for s in samples:
        forces = s.body.contact_forces
        mean = sum(forces) / len(forces)
        assert sum(forces) == pytest.approx(weight, rel=0.1), (s.t, forces)
        assert min(forces) >= MIN_LOAD_SHARE * mean, (s.t, [round(f, 1) for f in forces])


def penetration(scene: Scene, r: float, x: float, z: float) -> float:
    """How deep a wheel of radius r centred at (x, z) is in the floor or the step (xz section, the
    step's top edge rounded as services.sim.world builds it)."""
    sign = scene.sign
    near, far = sign * scene.step_distance, sign * (scene.step_distance + 3.0)
    x0, x1 = min(near, far), max(near, far)
    dx = max(x0 - x, 0.0, x - x1)
    dz = max(z - scene.step_height, 0.0)
    inside = dx == 0.0 and z < scene.step_height
    to_box = -min(x - x0, x1 - x, scene.step_height - z) if inside else math.hypot(dx, dz)
    xc, zc = near + sign * scene.edge_radius, scene.step_height - scene.edge_radius  # the rounded edge's axis
    if sign * (x - xc) < 0 and z > zc:  # beside the round: its distance, not the sharp corner's
        to_box = math.hypot(x - xc, z - zc) - scene.edge_radius
    return max(r - z, r - to_box)


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_climbs_a_125_mm_step_at_quarter_metre_per_second(vehicle, direction):
    scene = Scene(kind="step", step_height=STEP, step_distance=0.6, direction=direction)
    plant = started(vehicle, scene)
    names = plant.link_names
    wheel_idx = [names.index(w.name) for w in vehicle.wheels]
    samples = drive(plant, (scene.sign * 0.25, 0.0, 0.0), 12.0)
    plant.deactivate()
    r, arm = vehicle.wheels[0].radius, vehicle.links[0].length
    face = scene.sign * scene.step_distance
    elevation = math.degrees(math.asin(STEP / arm))
    checked = {"one_up": 0, "two_up": 0}
    prev = samples[0]
    for s in samples[1:]:
        xs = [s.body.link_poses[k][0] for k in wheel_idx]
        ahead = [scene.sign * (x - face) for x in xs]  # > 0: over the step
        for w, k in zip(vehicle.wheels, wheel_idx, strict=True):
            x, z = s.body.link_poses[k][0], s.body.link_poses[k][2]
            assert penetration(scene, w.radius, x, z) < 0.002, (s.t, w.name)
        rates = [(a - b) * plant.control_hz for a, b in zip(s.body.link_angles, prev.body.link_angles, strict=True)]
        assert max(abs(q) for q in rates) < 6.0, s.t  # rad/s: an arm flung, not carried
        assert max(abs(w.omega) for w in s.wheels) < 1.5 * vehicle.motor.no_load_speed
        prev = s
        # The two arms' angles add up to the terrain's step seen between their tips, however the
        # body pitches: +asin(h/L) with the leading pair up alone, -asin(h/L) with only the
        # trailing pair still down (checked where every wheel is clear of the edge).
        groups = {
            g: [a for a, w in zip(ahead, vehicle.wheels, strict=True) if w.group.value == g]
            for g in ("front", "middle", "rear")
        }
        lead, trail = ("front", "rear") if direction == "forward" else ("rear", "front")
        clear = all(abs(a) > 2.0 * r for a in ahead)
        total = math.degrees(sum(s.body.link_angles))
        if clear and min(groups[lead]) > 0 and max(groups["middle"]) < 0:
            assert abs(total - elevation) < 5.0, (s.t, total)
            checked["one_up"] += 1
        if clear and min(groups["middle"]) > 0 and max(groups[trail]) < 0:
            assert abs(total + elevation) < 5.0, (s.t, total)
            checked["two_up"] += 1
    assert min(checked.values()) >= 5, checked
    end = samples[-1]
    assert end.body.pose[2] == pytest.approx(samples[0].body.pose[2] + STEP, abs=0.005)
    assert min(scene.sign * (end.body.link_poses[k][0] - face) for k in wheel_idx) > r  # all wheels on top


def test_same_seed_gives_bit_identical_samples(vehicle):
    scene = Scene(kind="step", step_distance=0.4, start=StartPerturbation(seed=3, position_sigma=0.02, yaw_sigma=0.05))
    runs = []
    for _ in range(2):
        plant = started(vehicle, scene, seed=7)
        runs.append(drive(plant, (0.25, 0.05, 0.1), 1.5))
        plant.deactivate()
    assert runs[0] == runs[1]
    assert type(runs[0][-1].wheels[0].omega) is float and type(runs[0][-1].body.pose[0]) is float


def test_two_plants_in_one_process_do_not_interfere(vehicle):
    a, b = started(vehicle, Scene(kind="flat")), started(vehicle, Scene(kind="flat"))
    before = b.read()
    moved = drive(a, (0.25, 0.0, 0.0), 0.5)[-1]
    after = b.read()
    a.deactivate()
    b.deactivate()
    assert moved.body.pose[0] > 0.05 and after == before


def ring_downs(vehicle: Vehicle, height: float = STEP) -> dict[str, float]:
    """Per group, the pitch-rate ring-down after it climbs (lab.ringing), up to the
    moment the next group meets the face; groups with under 1 s before that are left out."""
    scene = Scene(kind="step", step_height=height, step_distance=0.6)
    plant = started(vehicle, scene)
    names = plant.link_names
    samples = drive(plant, (0.25, 0.0, 0.0), 9.0)
    plant.deactivate()
    r = vehicle.wheels[0].radius
    t, pitch = [s.t for s in samples], [s.body.pitch for s in samples]
    meets, up = {}, {}
    for g in ("front", "middle", "rear"):
        ks = [names.index(w.name) for w in vehicle.wheels if w.group.value == g]
        meets[g] = next(s.t for s in samples if max(s.body.link_poses[k][0] for k in ks) > 0.6 - r - 0.002)
        up[g] = next(s.t for s in samples if min(s.body.link_poses[k][2] for k in ks) > height + r - 0.003)
    # the next group's wheels meet the face a few ticks after they come within 2 mm of it
    until = {"front": meets["middle"] - 0.05, "middle": meets["rear"] - 0.05, "rear": t[-1]}
    return {g: ring_down_s(t, pitch, up[g], until[g]) for g in up if until[g] - up[g] >= 0.9}


@pytest.mark.parametrize("name", ["default.yaml", "paper-calibrated.yaml"])
def test_the_body_stops_swinging_within_a_second_of_each_group_climbing(name):
    rings = ring_downs(load_vehicle(DEFAULT.parent / name))
    assert set(rings) >= {"front", "rear"}, rings
    assert all(s <= 1.0 for s in rings.values()), rings


def test_the_old_light_damper_rings_longer(vehicle):
    """The control: the measure fails a linkage damped at 1 N m s/rad without bearing friction."""
    light = vehicle.model_copy(
        update={"links": [lk.model_copy(update={"damping": 1.0, "friction": 0.0}) for lk in vehicle.links]}
    )
    assert max(ring_downs(light).values()) > 1.0
