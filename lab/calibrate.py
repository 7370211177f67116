"""`holostep experiment calibrate`: a vehicle of a chosen regime whose standard controller climbs
125 mm with probability 0.5, found on the standard controller only, on calibration seeds.

The regime is tau_max / (mu N r) at the face (lab.paper.regime): above 1 a wheel's
motor can spin it (friction limits the climb), below 1 the motor stalls first (torque limits it).
Calibration keeps that ratio fixed and scales grip and torque together, mu_peak and mu_sliding by
s and tau_max with them, searching s until the standard's h50 is within TOLERANCE of 125 mm: a
geometric bisection until both ends of the bracket have a fitted h50, then the interpolation
between them (regula falsi), since h50 rises steeply over a few per cent of grip near the target.
Judging runs never use these seeds (lab.paper.JUDGE_SEED).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from lab.cluster import Runner
from lab.stats import climbability
from lab.trials import Trial, job_for
from services.vehicle import Vehicle, load_vehicle, wheel_share

TARGET, TOLERANCE = 0.125, 0.005
HEIGHTS = tuple(round(0.095 + 0.01 * k, 3) for k in range(7))  # 95 ... 155 mm
SEEDS = range(1, 9)  # calibration seeds
MAX_ROUNDS = 8


def variant(base: dict[str, Any], vehicle: Vehicle, ratio: float, scale: float) -> dict[str, Any]:
    """The base vehicle's YAML with grip scaled by `scale` and the torque limit set for `ratio`."""
    data = yaml.safe_load(yaml.safe_dump(base))
    fr = data["friction"]
    fr["peak_mu"] = round(vehicle.friction.peak_mu * scale, 4)
    fr["sliding_mu"] = round(vehicle.friction.sliding_mu * scale, 4)
    data["motor"]["torque_limit"] = round(ratio * fr["peak_mu"] * wheel_share(vehicle) * vehicle.wheels[0].radius, 4)
    return data


def h50_of(runner: Runner, compose_file: Path, vehicle_file: Path, out: Path) -> tuple[float, tuple[float, float]]:
    """The standard's h50 over HEIGHTS; +inf (-inf) when every trial climbed (failed), since no fit
    then places it: it lies beyond the heights tried."""
    jobs = [job_for(compose_file, vehicle_file, Trial("standard", h, s), out) for h in HEIGHTS for s in SEEDS]
    results = runner.run(jobs, f"calibrate {vehicle_file.stem}")
    climbed = [r["climbed"] for r in results]
    if all(climbed):
        return math.inf, (max(HEIGHTS), math.inf)
    if not any(climbed):
        return -math.inf, (-math.inf, min(HEIGHTS))
    fit = climbability([r["trial"]["height"] for r in results], climbed)
    return fit.h50, fit.h50_ci


def calibrate(
    compose_file: Path,
    base_file: Path,
    ratio: float,
    target_file: Path,
    out: Path,
    jobs: int | None,
    cluster: str | None,
) -> dict[str, Any]:
    base = yaml.safe_load(base_file.read_text())
    vehicle = load_vehicle(base_file)
    lo, hi = (0.4, None), (2.5, None)  # scale bracket, each end with its h50 once measured
    scale = 1.0
    rounds: list[dict[str, Any]] = []
    runner = Runner(out, jobs, cluster)
    try:
        for _ in range(MAX_ROUNDS):
            data = variant(base, vehicle, ratio, scale)
            data["name"] = target_file.stem
            target_file.write_text(_header(base_file, ratio, scale) + yaml.safe_dump(data, sort_keys=False))
            h50, ci = h50_of(runner, compose_file, target_file, out)
            finite = math.isfinite(h50)
            rounds.append(
                {
                    "scale": scale,
                    "h50_m": h50 if finite else None,
                    "h50_ci_m": [c if math.isfinite(c) else None for c in ci],
                    "beyond": None if finite else ("above" if h50 > 0 else "below"),
                    "vehicle": data["friction"] | data["motor"],
                }
            )
            if abs(h50 - TARGET) <= TOLERANCE:
                break
            inside = h50 if min(HEIGHTS) <= h50 <= max(HEIGHTS) else None  # a fit beyond the data is no guide
            if h50 < TARGET:
                lo = (scale, inside)
            else:
                hi = (scale, inside)
            scale = next_scale(lo, hi)
    finally:
        runner.close()
    return {
        "ratio": ratio,
        "file": str(target_file),
        "rounds": rounds,
        "calibrated": rounds[-1]["h50_m"] is not None and abs(rounds[-1]["h50_m"] - TARGET) <= TOLERANCE,
    }


def next_scale(lo: tuple[float, float | None], hi: tuple[float, float | None]) -> float:
    """Where the target lies between the bracket's ends: interpolated once both have an h50, else the
    geometric middle. Kept a tenth of the bracket inside its ends, so a bad fit cannot stall the search."""
    (s_lo, h_lo), (s_hi, h_hi) = lo, hi
    if h_lo is None or h_hi is None or h_hi <= h_lo:
        return math.sqrt(s_lo * s_hi)
    s = s_lo + (TARGET - h_lo) / (h_hi - h_lo) * (s_hi - s_lo)
    margin = 0.1 * (s_hi - s_lo)
    return min(s_hi - margin, max(s_lo + margin, s))


def _header(base_file: Path, ratio: float, scale: float) -> str:
    return (
        f"# Generated by `holostep experiment calibrate` from {base_file.name}: tau_max / (mu N r) = {ratio:g},\n"
        f"# grip scaled by {scale:.4f} so that the standard controller's h50 is 125 mm on calibration seeds\n"
        "# (docs/vehicle.md, The regime family). Edit the base file and calibrate again, not this one.\n"
    )
