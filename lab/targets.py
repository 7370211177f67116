"""What the paper reports, which the experiment and its report both measure against."""

from __future__ import annotations

PAPER = {
    "standard": {"peak_slip": 1.0, "mean_slip": None, "max_step_m": 0.125},
    "proposed": {"peak_slip": 0.68, "mean_slip": 0.37, "max_step_m": 0.182},
}
WHEEL_DIAMETER_M = 0.132
SLIP_HEIGHT = 0.125  # m: the step the paper's slip figures (Fig. 3, 4) are from
