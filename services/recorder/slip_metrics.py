"""Slip figures with a definition: only wheels that touch the ground and turn, smoothed as the paper's
figures are read, per wheel group (docs/telemetry.md, Slip metrics).

The unfiltered maximum over every tick and wheel is 100 % in nearly every run (a wheel in the air, a
rim creeping at 0.01 m/s), and a signed mean lets -100 % cancel +100 %; neither tells methods apart.
Here a sample counts only while its wheel carries more than CONTACT_SHARE of its static load (the
first STATIC_TICKS ticks, at rest) and its rim turns faster than TURNING_M_S; each wheel's slip is
averaged over a WINDOW_S moving window (the paper's Fig. 4 spacing) of counted samples; peaks are
taken per group; the mean is of |S|; and the time above the peak-grip slip says how long a wheel
spent on the falling side of its curve. Two slips: the plant's, against the wheel's contact-point
speed, and the paper's eq. (6), against the body's travel speed (times the wheel's flat-floor ratio
of rim speed to forward speed, so a rolling wheel reads 0 on flat floor).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from services.vehicle import Vehicle, flat_wheel_speeds

CONTACT_SHARE = 0.2
TURNING_M_S = 0.05
WINDOW_S = 0.3
STATIC_TICKS = 10
MIN_COUNTED = 0.5  # a window speaks only if at least half of its samples count
EPISODE_SLIP = 0.3  # a slip peak: smoothed slip above this, well clear of rolling's few per cent


@dataclass(frozen=True)
class WheelInfo:
    """What the metrics need of a wheel, stored in the recording's summary so `inspect` has it."""

    name: str
    group: str
    radius: float
    forward_ratio: float  # rim speed per unit forward body speed on flat floor


def wheel_infos(vehicle: Vehicle) -> list[WheelInfo]:
    ratios = flat_wheel_speeds(vehicle, 1.0, 0.0, 0.0)
    return [WheelInfo(w.name, w.group.value, w.radius, r) for w, r in zip(vehicle.wheels, ratios, strict=True)]


def _smoothed(values: np.ndarray, counted: np.ndarray, width: int) -> np.ndarray:
    """Per column, the mean of counted samples over a trailing window of `width` rows; NaN where
    fewer than MIN_COUNTED of the window's rows count."""
    v = np.where(counted, values, 0.0)
    pad = np.zeros((1, v.shape[1]))
    sums = np.cumsum(np.vstack([pad, v]), axis=0)
    counts = np.cumsum(np.vstack([pad, counted.astype(float)]), axis=0)
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(idx - width, 0)
    n = counts[idx] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (sums[idx] - sums[lo]) / n
    return np.where(n >= MIN_COUNTED * np.minimum(idx - lo, width)[:, None], mean, np.nan)


def _figures(slip: np.ndarray, counted: np.ndarray, wheels: list[WheelInfo], t: np.ndarray, peak_slip: float):
    dt = float(np.median(np.diff(t)))
    smooth = _smoothed(slip, counted, max(1, round(WINDOW_S / dt)))

    def peak(cols: list[int]) -> float | None:
        part = smooth[:, cols]
        return float(np.nanmax(part)) if np.isfinite(part).any() else None

    groups = sorted({w.group for w in wheels}, key=[w.group for w in wheels].index)
    above = np.abs(np.nan_to_num(smooth, nan=0.0)) > peak_slip  # the curve ignores the sign
    return {
        "episodes": episodes(smooth, t, dt),
        "peak_contact": peak(list(range(len(wheels)))),
        "mean_abs": float(np.abs(slip[counted]).mean()) if counted.any() else None,
        "per_group": {g: peak([i for i, w in enumerate(wheels) if w.group == g]) for g in groups},
        "per_wheel_peak": [peak([i]) for i in range(len(wheels))],
        "time_above_peak_grip_s": {w.name: float(above[:, i].sum() * dt) for i, w in enumerate(wheels)},
    }


def episodes(smooth: np.ndarray, t: np.ndarray, dt: float) -> list[dict[str, float]]:
    """The slip peaks of a run, as the paper counts them (three: front, middle, rear groups meeting
    the step): spans where some counted wheel's smoothed slip exceeds EPISODE_SLIP, joined across
    gaps shorter than the smoothing window, each with its start, its peak and when it peaked."""
    top = np.nanmax(np.where(np.isfinite(smooth), smooth, -np.inf), axis=1) if smooth.size else np.array([])
    hot = np.flatnonzero(top > EPISODE_SLIP)
    if hot.size == 0:
        return []
    joined = max(1, round(WINDOW_S / dt))
    cuts = np.flatnonzero(np.diff(hot) > joined)
    spans = zip(np.r_[hot[0], hot[cuts + 1]], np.r_[hot[cuts], hot[-1]], strict=True)
    out = []
    for lo, hi in spans:
        at = lo + int(np.argmax(top[lo : hi + 1]))
        out.append({"start_s": float(t[lo]), "end_s": float(t[hi]), "peak_s": float(t[at]), "peak": float(top[at])})
    return out


def slip_figures(
    t: list[float],
    contact_slip: list[list[float]],
    normal: list[list[float]],
    omega: list[list[float]],
    body_vx: list[float],
    wheels: list[WheelInfo],
    peak_slip: float,
) -> dict[str, Any] | None:
    """Both slips' figures over the rows given (one per plant tick, in tick order); None without rows."""
    if len(t) <= STATIC_TICKS:
        return None
    times = np.asarray(t, dtype=float)
    n_arr = np.asarray(normal, dtype=float)
    rim = np.asarray(omega, dtype=float) * np.array([w.radius for w in wheels])
    static = n_arr[:STATIC_TICKS].mean(axis=0)
    counted = (n_arr > CONTACT_SHARE * static) & (np.abs(rim) > TURNING_M_S)
    ground = np.asarray(body_vx, dtype=float)[:, None] * np.array([w.forward_ratio for w in wheels])
    body = np.clip((rim - ground) / np.where(rim < 0, -1.0, 1.0) / np.maximum(np.abs(rim), TURNING_M_S), -1.0, 1.0)
    return {
        "filter": {
            "contact_share": CONTACT_SHARE,
            "turning_m_s": TURNING_M_S,
            "window_s": WINDOW_S,
            "peak_grip_slip": peak_slip,
            "counted_fraction": float(counted.mean()),
        },
        "contact": _figures(np.asarray(contact_slip, dtype=float), counted, wheels, times, peak_slip),
        "body": _figures(body, counted, wheels, times, peak_slip),
    }
