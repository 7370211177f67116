"""`holostep experiment faceload`: the wheel torque the vehicle needs to lift its leading pair up a
step face, measured on the whole vehicle in pybullet (docs/vehicle.md, The face-load rig).

The calibration found a torque threshold (about 2.15-2.4 N m at the wheel) below which nothing
climbs and above which the height hardly matters; this rig measures the threshold directly. The
vehicle starts with its front wheels 2 mm from a step face. Every wheel gets one torque, signed by
its flat-floor ratio (the direction a speed loop pushes it at a standstill), ramped slowly from 0
with the motor's limit lifted. The torque at which the front wheels' centres have risen LIFT_M is
the lift torque, and the torque at which they are on top of the step is the climb torque. Two grip
cases: the vehicle's own friction curve, and AMPLE times it, where friction cannot be what stops
the lift, so what is left is the torque the linkage and the weight ask for.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from services.sim.plant import SimPlant
from services.sim.scene import Scene
from services.vehicle import Vehicle, flat_wheel_speeds

HEIGHTS_MM = (75, 95, 105, 115, 125, 135, 145, 155)
RAMP_NM_PER_S = 0.25  # slow against the body's dynamics: the lift is quasi-static
TAU_CEILING = 5.0  # N m: the ramp's end, over twice any vehicle's limit
LIFT_M = 0.010  # the front centres this far above their start: the pair has left the floor
GAP_M = 0.002  # front rims to the face at the start
AMPLE = 2.0  # the ample-grip case: peak and sliding mu times this


@dataclass(frozen=True)
class Point:
    height_mm: int
    grip: str
    lift_nm: float | None  # torque at which the front centres had risen LIFT_M; None: never
    top_nm: float | None  # torque at which they were above the step's top; None: never
    front_slip_at_lift: float | None  # the front wheels' mean slip then
    max_rise_mm: float  # the highest the front centres got above their start


def _front(vehicle: Vehicle) -> list[int]:
    return [i for i, w in enumerate(vehicle.wheels) if w.group.value == "front"]


def one(vehicle: Vehicle, height_mm: int, grip: str, physics_hz: int = 1000, control_hz: int = 200) -> Point:
    fric = vehicle.friction
    scale = AMPLE if grip == "ample" else 1.0
    grip_curve = {"peak_mu": fric.peak_mu * scale, "sliding_mu": fric.sliding_mu * scale}
    rig_vehicle = vehicle.model_copy(
        update={
            "motor": vehicle.motor.model_copy(update={"torque_limit": TAU_CEILING, "no_load_speed": None}),
            "friction": fric.model_copy(update=grip_curve),
        }
    )
    front = _front(vehicle)
    names = [vehicle.wheels[i].name for i in front]
    radius = vehicle.wheels[front[0]].radius
    # the front centres' x at rest: the body origin plus the front link's reach (read from the sim)
    probe = SimPlant(rig_vehicle, Scene(kind="flat"), physics_hz, control_hz)
    probe.activate()
    rest = {n: p for n, p in zip(probe.link_names, probe.read().body.link_poses, strict=True)}
    probe.deactivate()
    reach = max(rest[n][0] for n in names)
    z0 = sum(rest[n][2] for n in names) / len(names)
    scene = Scene(kind="step", step_height=height_mm / 1000, step_distance=reach + radius + GAP_M)
    plant = SimPlant(rig_vehicle, scene, physics_hz, control_hz)
    plant.activate()
    signs = [1.0 if r >= 0 else -1.0 for r in flat_wheel_speeds(vehicle, 1.0, 0.0, 0.0)]
    lift = top = slip = None
    rise = 0.0
    dt = 1.0 / control_hz
    tau, k = 0.0, 0
    try:
        while tau < TAU_CEILING and top is None:
            k += 1
            tau = RAMP_NM_PER_S * k * dt
            plant.write([s * tau for s in signs])
            sample = plant.read()
            poses = dict(zip(plant.link_names, sample.body.link_poses, strict=True))
            z = sum(poses[n][2] for n in names) / len(names)
            rise = max(rise, z - z0)
            if lift is None and z - z0 >= LIFT_M:
                lift = tau
                slips = sample.body.slip_ratio or []
                slip = sum(slips[i] for i in front) / len(front) if slips else None
            if z >= height_mm / 1000 + 0.9 * radius:
                top = tau
    finally:
        plant.deactivate()
    return Point(height_mm, grip, lift, top, slip, round(1000 * rise, 1))


def faceload(vehicle: Vehicle, heights_mm: tuple[int, ...] = HEIGHTS_MM, progress=None) -> dict[str, Any]:
    points = []
    for grip in ("vehicle", "ample"):
        for h in heights_mm:
            points.append(one(vehicle, h, grip))
            if progress is not None:
                progress()
    return {
        "vehicle": vehicle.name,
        "torque_limit_nm": vehicle.motor.torque_limit,
        "peak_mu": vehicle.friction.peak_mu,
        "ramp_nm_per_s": RAMP_NM_PER_S,
        "lift_m": LIFT_M,
        "ample": AMPLE,
        "points": [asdict(p) for p in points],
    }


def plot(result: dict[str, Any], path: Path) -> None:
    """Lift and climb torque against height, both grips, with the motor's limit: where a person would look."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for grip, colour in (("vehicle", "C0"), ("ample", "C1")):
        pts = [p for p in result["points"] if p["grip"] == grip]
        label = "own grip" if grip == "vehicle" else f"grip x {result['ample']:g}"
        for key, style, what in (("lift_nm", "o-", "lift"), ("top_nm", "s--", "on top")):
            ax.plot([p["height_mm"] for p in pts], [p[key] for p in pts], style, color=colour, label=f"{label}: {what}")
    ax.axhline(result["torque_limit_nm"], color="k", lw=1, label=f"motor limit {result['torque_limit_nm']:.2f} N m")
    ax.set_xlabel("step height (mm)")
    ax.set_ylabel("wheel torque, every wheel (N m)")
    ax.set_title(f"Face-load rig, {result['vehicle']}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
