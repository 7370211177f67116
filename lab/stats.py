"""P(climb | h) by logistic regression, h50 with a bootstrap interval, exact paired tests.

Near its limit a climb is chaotic in the start pose, so a height is judged by many seeded starts,
never one run. Outcomes of a trial set are often completely separated (every climb below some
height, every failure above): there the maximum-likelihood slope is infinite, so the fit is
Firth's penalised likelihood (D. Firth, Biometrika 80, 1993; for separation G. Heinze and
M. Schemper, Stat. Med. 21, 2002), which stays finite and is the usual remedy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

H0, SCALE = 0.125, 0.01  # heights are fitted as (h - 125 mm) / 10 mm, for conditioning
RESAMPLES = 1000
LEVEL = 0.95


@dataclass(frozen=True)
class Fit:
    b0: float
    b1: float  # per SCALE of height; negative when higher steps are harder

    def p(self, h: np.ndarray | float) -> np.ndarray:
        return 1.0 / (1.0 + np.exp(-(self.b0 + self.b1 * (np.asarray(h) - H0) / SCALE)))

    @property
    def h50(self) -> float:
        return H0 - SCALE * self.b0 / self.b1 if self.b1 != 0.0 else float("nan")


def firth_logit(h: Sequence[float], y: Sequence[bool]) -> Fit:
    """Logistic regression of outcome y on height h (m) by Firth's penalised likelihood."""
    x = np.column_stack([np.ones(len(h)), (np.asarray(h, dtype=float) - H0) / SCALE])
    yy = np.asarray(y, dtype=float)

    def loss(b: np.ndarray) -> float:
        eta = x @ b
        p = 1.0 / (1.0 + np.exp(-eta))
        w = np.clip(p * (1.0 - p), 1e-12, None)
        sign, logdet = np.linalg.slogdet(x.T @ (w[:, None] * x))
        ll = np.sum(yy * eta - np.logaddexp(0.0, eta))
        return -(ll + 0.5 * logdet) if sign > 0 else np.inf

    res = optimize.minimize(loss, np.zeros(2), method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-9})
    return Fit(float(res.x[0]), float(res.x[1]))


@dataclass(frozen=True)
class Climbability:
    fit: Fit
    h50: float
    h50_ci: tuple[float, float]
    curve_h: list[float]
    curve_p: list[float]
    curve_lo: list[float]
    curve_hi: list[float]


def climbability(
    h: Sequence[float], y: Sequence[bool], seed: int = 0, grid: Sequence[float] | None = None
) -> Climbability:
    """The fit, h50 and its percentile bootstrap interval (trials resampled with replacement), and
    P(climb | h) on a grid with a pointwise band from the same resamples."""
    hh, yy = np.asarray(h, dtype=float), np.asarray(y, dtype=bool)
    grid_h = np.asarray(grid if grid is not None else np.linspace(hh.min() - 0.02, hh.max() + 0.02, 41))

    def statistic(hs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        f = firth_logit(hs, ys)
        return np.concatenate([[f.h50], f.p(grid_h)])

    fit = firth_logit(hh, yy)
    boot = stats.bootstrap(
        (hh, yy),
        statistic,
        paired=True,
        vectorized=False,
        n_resamples=RESAMPLES,
        confidence_level=LEVEL,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    lo, hi = boot.confidence_interval
    return Climbability(
        fit=fit,
        h50=fit.h50,
        h50_ci=(float(lo[0]), float(hi[0])),
        curve_h=grid_h.tolist(),
        curve_p=fit.p(grid_h).tolist(),
        curve_lo=lo[1:].tolist(),
        curve_hi=hi[1:].tolist(),
    )


def mcnemar_exact(a: dict, b: dict) -> dict:
    """Exact McNemar test on the trials both methods ran (same height and seed): of the pairs where
    one climbed and the other did not, is either side more often the one that climbed?"""
    common = sorted(set(a) & set(b))
    a_only = sum(a[k] and not b[k] for k in common)
    b_only = sum(b[k] and not a[k] for k in common)
    n = a_only + b_only
    p = stats.binomtest(a_only, n, 0.5).pvalue if n else 1.0
    return {"pairs": len(common), "a_only": a_only, "b_only": b_only, "p_value": float(p)}


def rate_ci(k: int, n: int) -> tuple[float, float]:
    """Clopper-Pearson 95 % interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=LEVEL, method="exact")
    return (float(ci.low), float(ci.high))
