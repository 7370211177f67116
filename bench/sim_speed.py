"""Physics steps per second of the default vehicle driving into and over a 125 mm step, in-process.

Prints one JSON object. The figure includes everything the plant does per physics step (slip from
contacts, per-wheel friction update, springs, motor limits), because that is what a run pays.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from services.sim.plant import SimPlant
from services.sim.scene import Scene
from services.vehicle import flat_wheel_speeds, load_vehicle

ROOT = Path(__file__).resolve().parents[1]


def one_run(vehicle_path: Path, seconds: float) -> float:
    vehicle = load_vehicle(vehicle_path)
    plant = SimPlant(vehicle, Scene(kind="step", step_height=0.125, step_distance=0.5))
    plant.configure()
    plant.activate()
    refs = [v / w.radius for v, w in zip(flat_wheel_speeds(vehicle, 0.25, 0.0, 0.0), vehicle.wheels, strict=True)]
    lim = vehicle.motor.torque_limit
    ticks = round(seconds * plant.control_hz)
    t0 = time.perf_counter()
    for _ in range(ticks):
        s = plant.read()
        plant.write([max(-lim, min(lim, 1.0 * (r - w.omega))) for r, w in zip(refs, s.wheels, strict=True)])
    wall = time.perf_counter() - t0
    plant.deactivate()
    return ticks * plant.substeps / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vehicle", type=Path, default=ROOT / "compose/vehicles/default.yaml")
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated seconds per repetition")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rates = [one_run(args.vehicle, args.seconds) for _ in range(args.repeats)]
    print(
        json.dumps(
            {
                "bench": "sim_speed",
                "scene": "step 125 mm, 0.25 m/s",
                "physics_hz": 1000,
                "repeats": args.repeats,
                "steps_per_s_median": round(statistics.median(rates)),
                "steps_per_s_all": [round(r) for r in rates],
                "realtime_factor": round(statistics.median(rates) / 1000, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
