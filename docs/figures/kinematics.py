"""Draws docs/figures/kinematics.png: the body configuration on the step and each wheel's reference.

It replays a recorded run (default: the in-process step125 run it makes itself) and, at a
tick where the front link is swinging up the step face, draws the side view from the
vehicle file's geometry with each wheel centre's velocity from `wheel_speeds`' terms.
Run: .venv/bin/python docs/figures/kinematics.py
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lab.inspect import read  # noqa: E402
from services.vehicle import flat_wheel_speeds, load_vehicle, wheel_positions, wheel_speeds  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    vehicle = load_vehicle(ROOT / "compose/vehicles/default.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [
                sys.executable,
                "-m",
                "stack.cli",
                "run",
                "compose/step125.yaml",
                "--inprocess",
                "--set",
                "estimator.method=standard",
                "--run-dir",
                tmp,
            ],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        rec = read(Path(tmp) / "recording.rrd")
    front = rec.scalar("/body/link_angle/0")
    rates = {k: (front[k][1] - front[k - 1][1]) * 200 for k in front if k - 1 in front}
    tick = max(rates, key=lambda k: rates[k])  # the front link rising fastest: the face climb
    angles = [rec.scalar(f"/body/link_angle/{j}")[tick][1] for j in range(len(vehicle.links))]
    pitch = rec.scalar("/body/pitch")[tick][1]
    link_rates = [
        (rec.scalar(f"/body/link_angle/{j}")[tick][1] - rec.scalar(f"/body/link_angle/{j}")[tick - 1][1]) * 200
        for j in range(len(vehicle.links))
    ]
    v = 0.25
    refs = wheel_speeds(vehicle, angles, pitch, v, 0.0, 0.0, link_rates=link_rates)
    flat = flat_wheel_speeds(vehicle, v, 0.0, 0.0)
    pos = wheel_positions(vehicle, angles)

    fig, ax = plt.subplots(figsize=(9, 4.2))
    hx, hz = vehicle.body.size[0] / 2, vehicle.body.size[2] / 2
    ax.plot([-hx, hx, hx, -hx, -hx], [-hz, -hz, hz, hz, -hz], color="tab:blue", lw=1.5, label="body")
    for j, lk in enumerate(vehicle.links):
        carried = [p for w, p in zip(vehicle.wheels, pos, strict=True) if w.carrier == lk.name]
        tip = np.mean(carried, axis=0)
        ax.plot(
            [lk.pivot[0], tip[0]],
            [lk.pivot[2], tip[2]],
            color="tab:orange",
            lw=2,
            label="passive links" if j == 0 else None,
        )
    shown = set()
    for w, p, ref, fl in zip(vehicle.wheels, pos, refs, flat, strict=True):
        key = (round(p[0], 3), round(p[2], 3))
        if key in shown:
            continue  # wheels behind one another in the side view: label the first
        shown.add(key)
        ax.add_patch(plt.Circle((p[0], p[2]), w.radius, fill=False, color="0.2"))
        ax.annotate(
            f"{w.group}\n{ref:+.3f} m/s\n(flat {fl:+.3f})",
            (p[0], p[2]),
            fontsize=8,
            ha="center",
            xytext=(0, -58),
            textcoords="offset points",
        )
    ax.set(
        xlabel="body x (m)",
        ylabel="body z (m)",
        xlim=(-0.55, 0.6),
        ylim=(-0.42, 0.12),
        title=f"Rim speed references, body frame, tick {tick}: front link {math.degrees(angles[0]):.0f} deg "
        f"rising at {math.degrees(link_rates[0]):.0f} deg/s, pitch {math.degrees(pitch):.0f} deg",
    )
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out = Path(__file__).with_name("kinematics.png")
    fig.savefig(out, dpi=120)
    print(out)


if __name__ == "__main__":
    main()
