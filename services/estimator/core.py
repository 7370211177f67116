"""Plural-wheel slip estimation, the paper's eqs. (1)-(5), as a pure function plus a small filter.

Kept free of any transport so that the estimator service, the sim's in-process
composition and the tests all run the very same arithmetic (lockstep runs must
match the pure cores bit for bit). See docs/estimator.md for the equations as
implemented and the reasons behind each setting.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field

Method = Literal["standard", "proposed", "perwheel"]
Sign = Literal["excess", "printed"]

# A reading beyond this is a sensor or transport fault, not a wheel; rejecting it
# also keeps every sum below overflow, which is what makes the no-NaN promise hold.
MAX_READING = 1e9


class EstimatorSettings(BaseModel):
    """How the conditions are evaluated; the defaults are the conditioned mode used on the vehicle.

    Every conditioning knob has a value that switches it off (see each field), and
    `literal()` switches all of them off at once to get exactly the paper's equations.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    method: Method = Field(
        default="proposed",
        description="'standard': c = 1 always (the paper's baseline); 'proposed': eqs. (1)-(5); "
        "'perwheel': eq. (4) applied to the slipping wheel(s) only, every other wheel keeps factor 1",
    )
    sign: Sign = Field(
        default="excess",
        description="'excess': e_i = v_i - v_i_ref, the speed excess the paper's argument needs; "
        "'printed': e_i = v_i_ref - v_i, the paper's printed eq. (1)",
    )
    orient_by_command: bool = Field(
        default=True,
        description="multiply e_i by the sign of wheel i's command (of its speed if the command is 0), "
        "so that 'faster than commanded' means the same when a wheel is driven backwards; "
        "false = the paper's unsigned form",
    )
    min_mean_load: float = Field(
        default=0.3,
        ge=0.0,
        description="N m; while the mean load magnitude is below this, nothing is flagged "
        "(cruising loads are noise); 0 = off",
    )
    speed_margin: float = Field(
        default=0.03,
        ge=0.0,
        description="m/s; condition (2) needs e_i to exceed the others' mean by this much; 0 = off",
    )
    load_margin: float = Field(
        default=0.5,
        ge=0.0,
        lt=1.0,
        description="condition (3) needs |tau_i| below (1 - load_margin) times the others' mean, "
        "so a normal wheel beside overloaded, stuck wheels is not called light; 0 = off",
    )
    c_floor: float = Field(
        default=0.4,
        ge=0.0,
        le=1.0,
        description="lower bound of c, so one wheel cannot cap every motor to a stall; 0 = off",
    )
    filter_tau: float = Field(
        default=0.05,
        ge=0.0,
        description="s; time constant of the low-pass that c follows while a wheel slips; 0 = off",
    )
    recovery_rate: float | None = Field(
        default=1.0,
        gt=0.0,
        description="1/s; rate at which c climbs back to 1 while nothing slips; None = at once",
    )

    @classmethod
    def literal(cls, **overrides: object) -> Self:
        """The paper's equations with no conditioning; pass `method` or `sign` to choose those."""
        off: dict[str, object] = {
            "orient_by_command": False,
            "min_mean_load": 0.0,
            "speed_margin": 0.0,
            "load_margin": 0.0,
            "c_floor": 0.0,
            "filter_tau": 0.0,
            "recovery_rate": None,
        }
        return cls.model_validate(off | overrides)


@dataclass(frozen=True)
class Estimate:
    """One tick's verdict; plain Python values so it serialises and compares exactly."""

    e: list[float]  # m/s, per wheel, e_i in the configured sign
    cond1: list[bool]  # per wheel, speed condition (2)
    cond2: list[bool]  # per wheel, load condition (3) on top of (2): judged slipping
    c_i: list[float]  # per wheel, eq. (4)
    c_raw: float  # min(c_i) clipped to [c_floor, 1], this tick alone
    c: float  # the factor to apply: c_raw from `estimate`, filtered from `SlipEstimator.step`
    # Per-wheel methods only: each wheel's own factor in [c_floor, 1] (filtered from `SlipEstimator.step`),
    # applied by that wheel's drive instead of c; c is then min(scale), kept for the record.
    scale: list[float] | None = None


def _speed_error(v_ref: float, v: float, s: EstimatorSettings) -> float:
    e = v - v_ref if s.sign == "excess" else v_ref - v
    if s.orient_by_command and (v_ref < 0.0 or (v_ref == 0.0 and v < 0.0)):
        return -e
    return e


def _lead(x: Sequence[float], i: int) -> float:
    """x_i minus the mean of the other entries.

    Summed as differences with fsum, because then equal wheels give exactly 0 and the
    result does not depend on wheel order: ties cannot flicker and permuting the wheels
    cannot change a flag.
    """
    return math.fsum(x[i] - x[j] for j in range(len(x)) if j != i) / (len(x) - 1)


def _others_mean(x: Sequence[float], i: int) -> float:
    return math.fsum(x[j] for j in range(len(x)) if j != i) / (len(x) - 1)


def _standard(loads: Sequence[float], slipping: Sequence[bool]) -> list[float]:
    """The baseline leaves the output alone whatever the detector says."""
    return [1.0] * len(loads)


def _proposed(loads: Sequence[float], slipping: Sequence[bool]) -> list[float]:
    """Eq. (4): a slipping wheel's load over the mean load of the others.

    Only evaluated where (3) held, so the others' mean exceeds a non-negative load and
    the division is always by a positive number.
    """
    return [loads[i] / _others_mean(loads, i) if slip else 1.0 for i, slip in enumerate(slipping)]


# A method turns the per-wheel slip verdict into the per-wheel factors c_i of eq. (4).
_METHODS: dict[str, Callable[[Sequence[float], Sequence[bool]], list[float]]] = {
    "standard": _standard,
    "proposed": _proposed,
    # Same c_i as eq. (4), but each wheel gets its own (see PER_WHEEL): only the light, fast wheel is
    # reduced, and the stalled, loaded wheels beside it keep their full torque.
    "perwheel": _proposed,
}
# Methods whose factors are applied wheel by wheel (Estimate.scale) instead of as one global c.
PER_WHEEL: frozenset[str] = frozenset({"perwheel"})


def estimate(v_ref: Sequence[float], v: Sequence[float], tau: Sequence[float], settings: EstimatorSettings) -> Estimate:
    """Evaluate conditions (1)-(3) and factors (4)-(5) for one tick of N >= 2 wheels.

    Loads enter as magnitudes |tau_i|: a wheel driven backwards or braking still
    transmits force, and a slipping wheel is light in either direction. On the paper's
    own data (motoring torques, tau_i >= 0) this is the printed equation. A tick with any
    non-finite or absurd reading flags nothing: the estimator must not invent a slip
    from a fault, and the drive agents guard their own inputs.
    """
    n = len(v_ref)
    if n < 2 or len(v) != n or len(tau) != n:
        raise ValueError(f"need N >= 2 wheels with equal lengths, got {n}, {len(v)}, {len(tau)}")
    s = settings
    e = [_speed_error(float(r), float(m), s) for r, m in zip(v_ref, v, strict=True)]
    loads = [abs(float(t)) for t in tau]
    usable = all(math.isfinite(x) and abs(x) <= MAX_READING for x in (*v_ref, *v, *loads))
    if usable and math.fsum(loads) / n >= s.min_mean_load:
        cond1 = [_lead(e, i) > s.speed_margin for i in range(n)]
        cond2 = [c1 and loads[i] < (1.0 - s.load_margin) * _others_mean(loads, i) for i, c1 in enumerate(cond1)]
    else:
        cond1, cond2 = [False] * n, [False] * n
    if not usable:
        # finite but absurd readings (1e308 - -1e308) overflow to inf, which no message may carry
        e = [x if math.isfinite(x) else 0.0 for x in e]
    c_i = _METHODS[s.method](loads, cond2)
    c_raw = min(1.0, max(s.c_floor, min(c_i)))
    scale = [min(1.0, max(s.c_floor, x)) for x in c_i] if s.method in PER_WHEEL else None
    return Estimate(e=e, cond1=cond1, cond2=cond2, c_i=c_i, c_raw=c_raw, c=c_raw, scale=scale)


class SlipEstimator:
    """`estimate` over consecutive ticks: c follows slips through a low-pass and recovers at a bounded rate.

    Filtering lives here rather than in `estimate` so the per-tick verdict stays a pure
    function of one tick's readings and can be checked against the equations directly.
    """

    def __init__(self, settings: EstimatorSettings, n: int, dt: float) -> None:
        if n < 2:
            raise ValueError(f"need at least 2 wheels, got {n}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        self.settings = settings
        self.n = n
        self.dt = dt
        self._alpha = dt / (settings.filter_tau + dt)
        self._c = 1.0
        self._scale = [1.0] * n if settings.method in PER_WHEEL else None

    @property
    def c(self) -> float:
        return self._c

    def reset(self) -> None:
        self._c = 1.0
        if self._scale is not None:
            self._scale = [1.0] * self.n

    def step(self, v_ref: Sequence[float], v: Sequence[float], tau: Sequence[float]) -> Estimate:
        if len(v_ref) != self.n:
            raise ValueError(f"expected {self.n} wheels, got {len(v_ref)}")
        raw = estimate(v_ref, v, tau, self.settings)
        if self._scale is not None and raw.scale is not None:
            # Per wheel: each wheel's factor follows its own verdict, the same filter as the global c.
            pairs = zip(self._scale, raw.cond2, raw.scale, strict=True)
            self._scale = [self._follow(x, slip, target) for x, slip, target in pairs]
            self._c = min(self._scale)
            return replace(raw, c=self._c, scale=list(self._scale))
        self._c = self._follow(self._c, any(raw.cond2), raw.c_raw)
        return replace(raw, c=self._c)

    def _follow(self, c: float, slipping: bool, target: float) -> float:
        """One tick of the filter: low-pass toward target while slipping, bounded recovery otherwise."""
        s = self.settings
        if slipping:
            # Written as a convex combination so that alpha = 1 (filter off) yields the target exactly.
            c = (1.0 - self._alpha) * c + self._alpha * target
        elif s.recovery_rate is None:
            c = 1.0
        else:
            c = c + s.recovery_rate * self.dt
        return min(1.0, max(s.c_floor, c))
