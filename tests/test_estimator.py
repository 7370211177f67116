"""The slip estimator against the paper's equations, its situations, and its invariants."""

from __future__ import annotations

import math
import typing
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from services.estimator.core import _METHODS, Estimate, EstimatorSettings, Method, SlipEstimator, estimate

DEFAULT = EstimatorSettings()
LITERAL = EstimatorSettings.literal()

speeds = st.floats(-5.0, 5.0, allow_nan=False)
loads = st.floats(-50.0, 50.0, allow_nan=False)


@st.composite
def ticks(draw: st.DrawFn, n_min: int = 2, n_max: int = 9) -> tuple[list[float], list[float], list[float]]:
    n = draw(st.integers(n_min, n_max))
    return (
        draw(st.lists(speeds, min_size=n, max_size=n)),
        draw(st.lists(speeds, min_size=n, max_size=n)),
        draw(st.lists(loads, min_size=n, max_size=n)),
    )


all_settings = st.builds(
    EstimatorSettings,
    method=st.sampled_from(typing.get_args(Method)),
    sign=st.sampled_from(["excess", "printed"]),
    orient_by_command=st.booleans(),
    min_mean_load=st.floats(0.0, 2.0),
    speed_margin=st.floats(0.0, 0.2),
    load_margin=st.floats(0.0, 0.9),
    c_floor=st.floats(0.0, 1.0),
    filter_tau=st.floats(0.0, 1.0),
    recovery_rate=st.none() | st.floats(0.01, 10.0),
)


def slipping(est: Estimate) -> list[int]:
    return [i for i, s in enumerate(est.cond2) if s]


# --- the equations by hand ---------------------------------------------------------------------

# Seven wheels, all commanded 0.25 m/s (dyadic numbers, so every step below is exact):
#   v   = [0.25, 0.25, 0.25, 0.125, 0.375, 0.5, 0.25]
#   tau = [2,    2,    2,    3,     2.5,   1,   2   ]     sum tau = 14.5
# excess sign, e_i = v_i - v_ref:
#   e   = [0, 0, 0, -0.125, 0.125, 0.25, 0]                sum e = 0.25
#   (2) e_i > (0.25 - e_i) / 6  <=>  7 e_i > 0.25  <=>  e_i > 0.0357:  wheels 5, 6 (index 4, 5)
#   (3) wheel 5: 2.5 < (14.5 - 2.5) / 6 = 2.0 ?  no   -> fast but heavy: not slipping
#       wheel 6: 1.0 < (14.5 - 1.0) / 6 = 2.25 ? yes  -> slipping
#   (4) c_6 = 6 * 1 / 13.5 = 4/9 = 0.444..., every other c_i = 1;  (5) c = 4/9
# printed sign, e_i = v_ref - v_i:
#   e   = [0, 0, 0, 0.125, -0.125, -0.25, 0]               sum e = -0.25
#   (2) 7 e_i > -0.25  <=>  e_i > -0.0357: wheels 1, 2, 3, 4, 7 (the normal ones and the slow one)
#   (3) wheels 1, 2, 3, 7: 2 < 12.5 / 6 = 2.083 ? yes;  wheel 4: 3 < 11.5 / 6 = 1.917 ? no
#   (4) c_1 = c_2 = c_3 = c_7 = 12 / 12.5 = 0.96;  c = 0.96, and the fast light wheel 6 is missed.
HAND_V_REF = [0.25] * 7
HAND_V = [0.25, 0.25, 0.25, 0.125, 0.375, 0.5, 0.25]
HAND_TAU = [2.0, 2.0, 2.0, 3.0, 2.5, 1.0, 2.0]


def test_hand_computed_excess() -> None:
    est = estimate(HAND_V_REF, HAND_V, HAND_TAU, LITERAL)
    assert est.e == [0.0, 0.0, 0.0, -0.125, 0.125, 0.25, 0.0]
    assert est.cond1 == [False, False, False, False, True, True, False]
    assert est.cond2 == [False, False, False, False, False, True, False]
    assert est.c_i == pytest.approx([1, 1, 1, 1, 1, 4 / 9, 1])
    assert est.c == pytest.approx(4 / 9)


def test_hand_computed_printed() -> None:
    est = estimate(HAND_V_REF, HAND_V, HAND_TAU, EstimatorSettings.literal(sign="printed"))
    assert est.e == [0.0, 0.0, 0.0, 0.125, -0.125, -0.25, 0.0]
    assert est.cond1 == [True, True, True, True, False, False, True]
    assert est.cond2 == [True, True, True, False, False, False, True]
    assert est.c_i == pytest.approx([0.96, 0.96, 0.96, 1, 1, 1, 0.96])
    assert est.c == pytest.approx(0.96)


def test_hand_computed_with_default_conditioning() -> None:
    # Same tick: wheel 6 leads the others' mean by 0.25 - 0 = 0.29 > 0.03 m/s, carries
    # 1 < 0.5 * 2.25 N m, the mean load 14.5/7 clears 0.3 N m; c = 4/9 is above the 0.4 floor.
    # Wheel 5 (lead 0.125 - 0.125/6 = 0.104) passes (2) and is again cleared by (3).
    est = estimate(HAND_V_REF, HAND_V, HAND_TAU, DEFAULT)
    assert slipping(est) == [5]
    assert est.cond1 == [False, False, False, False, True, True, False]
    assert est.c == pytest.approx(4 / 9)


def raw_equations(v_ref: list[float], v: list[float], tau: list[float], sign: str) -> tuple:
    """Eqs. (1)-(5) written out directly, in exact rational arithmetic."""
    n = len(v)
    e = [
        Fraction(m) - Fraction(r) if sign == "excess" else Fraction(r) - Fraction(m)
        for r, m in zip(v_ref, v, strict=True)
    ]
    t = [Fraction(x) for x in tau]
    cond1 = [e[i] > (sum(e) - e[i]) / (n - 1) for i in range(n)]
    cond2 = [cond1[i] and t[i] < (sum(t) - t[i]) / (n - 1) for i in range(n)]
    c_i = [(n - 1) * t[i] / (sum(t) - t[i]) if cond2[i] else Fraction(1) for i in range(n)]
    return cond1, cond2, c_i, min(c_i)


# Multiples of 1/64 keep every float operation exact, so the comparison with the
# rational equations is exact too (no rounding can decide a tie).
dyadic = st.integers(-64, 64).map(lambda k: k / 64)
dyadic_load = st.integers(0, 256).map(lambda k: k / 64)


@given(st.data(), st.sampled_from(["excess", "printed"]))
def test_literal_preset_is_the_raw_equations(data: st.DataObject, sign: str) -> None:
    n = data.draw(st.integers(2, 9))
    v_ref, v = (data.draw(st.lists(dyadic, min_size=n, max_size=n)) for _ in range(2))
    tau = data.draw(st.lists(dyadic_load, min_size=n, max_size=n))
    est = estimate(v_ref, v, tau, EstimatorSettings.literal(sign=sign))
    cond1, cond2, c_i, c = raw_equations(v_ref, v, tau, sign)
    assert est.cond1 == cond1
    assert est.cond2 == cond2
    assert est.c_i == pytest.approx([float(x) for x in c_i], rel=1e-12)
    assert est.c == pytest.approx(float(c), rel=1e-12)


def test_literal_turns_every_conditioning_off() -> None:
    s = EstimatorSettings.literal()
    assert (s.min_mean_load, s.speed_margin, s.load_margin, s.c_floor, s.filter_tau) == (0, 0, 0, 0, 0)
    assert s.recovery_rate is None and not s.orient_by_command
    assert s.method == "proposed" and s.sign == "excess"
    assert EstimatorSettings.literal(method="standard").method == "standard"


def test_defaults_are_documented_choices() -> None:
    assert DEFAULT.method == "proposed" and DEFAULT.sign == "excess"
    with pytest.raises(ValidationError):
        EstimatorSettings(unknown=1)  # type: ignore[call-arg]
    with pytest.raises(ValidationError):
        EstimatorSettings(c_floor=math.nan)


def test_every_method_is_registered() -> None:
    assert set(_METHODS) == set(typing.get_args(Method))


# --- the paper's situations --------------------------------------------------------------------

V_REF = [0.25] * 7
NORMAL_V = [0.25, 0.252, 0.249, 0.251, 0.25, 0.248, 0.25]
NORMAL_TAU = [2.0, 2.1, 1.9, 2.0, 2.05, 1.95, 2.0]


def spinning(wheel: int = 2, speed: float = 0.6, load: float = 0.3) -> tuple[list[float], list[float]]:
    v, tau = list(NORMAL_V), list(NORMAL_TAU)
    v[wheel], tau[wheel] = speed, load
    return v, tau


def stuck(wheel: int = 0, speed: float = 0.02, load: float = 4.0) -> tuple[list[float], list[float]]:
    return spinning(wheel, speed, load)


@pytest.mark.parametrize("s", [DEFAULT, LITERAL], ids=["default", "literal"])
def test_spinning_wheel_is_flagged(s: EstimatorSettings) -> None:
    v, tau = spinning()
    est = estimate(V_REF, v, tau, s)
    assert slipping(est) == [2]
    assert est.c_i[2] == pytest.approx(0.3 / (sum(tau[:2] + tau[3:]) / 6))
    assert est.c < 1.0
    assert est.c >= s.c_floor


def test_spinning_wheel_with_printed_sign() -> None:
    # The printed e_i = v_ref - v_i makes a fast wheel the *most negative* one, so (2)
    # can never hold for it; instead the normal wheels pass (2) and only (3) saves them.
    # The printed sign flags a light wheel only if it lags its command more than the
    # others do, which a spinning wheel never does: nothing is reduced.
    v, tau = spinning()
    for s in (EstimatorSettings.literal(sign="printed"), EstimatorSettings(sign="printed")):
        est = estimate(V_REF, v, tau, s)
        assert not est.cond1[2]
        assert all(est.cond1[i] for i in range(7) if i != 2)
        assert slipping(est) == []
        assert est.c == 1.0
    lagging_light = estimate(V_REF, *spinning(speed=0.1), EstimatorSettings(sign="printed"))
    assert slipping(lagging_light) == [2]


@given(st.floats(0.26, 3.0), st.floats(0.0, 1.0))
def test_printed_sign_never_flags_a_fast_wheel(speed: float, load: float) -> None:
    v, tau = spinning(speed=speed, load=load)
    for s in (EstimatorSettings.literal(sign="printed"), EstimatorSettings(sign="printed")):
        assert not estimate(V_REF, v, tau, s).cond2[2]


def test_stuck_overloaded_wheel_does_not_make_normal_wheels_slip() -> None:
    # The stuck wheel's large negative excess drags the mean down, so every normal wheel
    # passes (2): the misjudgement the paper warns about. (3) with its load margin
    # clears them: each carries ~2 N m against an others' mean of ~2.33 N m, not light.
    v, tau = stuck()
    est = estimate(V_REF, v, tau, DEFAULT)
    assert not est.cond1[0]
    assert all(est.cond1[1:])
    assert slipping(est) == []
    assert est.c == 1.0


def test_a_stuck_group_does_not_make_the_turning_wheels_slip() -> None:
    # On a step a whole group sits against the face and the wheels pushing it saturate too:
    # four wheels stalled at the 3.5 N m limit, three still turning at their reference with
    # 1.5 N m. Each turning wheel leads the others' mean speed by ~0.15 m/s, so (2) holds, and
    # carries 1.5 of an others' mean of 2.83 N m (0.53): the default margin clears it, a margin of
    # 0.25 would not (0.53 < 0.75). A light spinning wheel in the same tick is still flagged.
    v = [0.25, 0.25, 0.25, 0.02, 0.02, 0.02, 0.02]
    tau = [1.5, 1.5, 1.5, 3.5, 3.5, 3.5, 3.5]
    est = estimate(V_REF, v, tau, DEFAULT)
    assert est.cond1[:3] == [True] * 3
    assert slipping(est) == [] and est.c == 1.0
    assert slipping(estimate(V_REF, v, tau, EstimatorSettings(load_margin=0.25))) == [0, 1, 2]
    v[0], tau[0] = 0.6, 0.3
    assert slipping(estimate(V_REF, v, tau, DEFAULT)) == [0]


def test_stuck_wheel_literal_shows_why_the_load_margin_exists() -> None:
    # Literally, a normal wheel is always below a mean that includes the overloaded wheel,
    # so (3) flags the lighter normal wheels; the reduction stays small (c_i near 1).
    v, tau = stuck()
    est = estimate(V_REF, v, tau, LITERAL)
    assert all(est.cond1[1:])
    assert slipping(est)
    assert 0.8 < est.c < 1.0


def test_stuck_wheel_with_printed_sign() -> None:
    # Printed sign: the stuck wheel has the largest e_i, passes (2) and is rejected by (3).
    v, tau = stuck()
    est = estimate(V_REF, v, tau, EstimatorSettings(sign="printed"))
    assert est.cond1[0] and not est.cond2[0]
    assert est.c == 1.0


@given(st.integers(2, 9), speeds, loads)
def test_all_equal_flags_nothing(n: int, v: float, tau: float) -> None:
    for s in (DEFAULT, LITERAL, EstimatorSettings.literal(sign="printed")):
        est = estimate([0.25] * n, [v] * n, [tau] * n, s)
        assert not any(est.cond1) and not any(est.cond2)
        assert est.c == 1.0


def test_cruising_noise_is_not_flagged_by_default() -> None:
    # Loads near zero while cruising: a literal reading flags the noise, the default does not.
    v = [0.25, 0.27, 0.24, 0.25, 0.26, 0.25, 0.25]
    tau = [0.05, 0.01, 0.06, 0.04, 0.05, 0.05, 0.04]
    assert slipping(estimate(V_REF, v, tau, LITERAL)) == [1]
    assert slipping(estimate(V_REF, v, tau, DEFAULT)) == []


def test_driving_backwards_needs_the_command_orientation() -> None:
    v, tau = spinning()
    neg = [-x for x in V_REF], [-x for x in v], [-x for x in tau]
    assert slipping(estimate(*neg, DEFAULT)) == [2]
    assert slipping(estimate(*neg, LITERAL)) == []  # the unsigned excess misses a backward spin


def test_standard_method_detects_but_never_reduces() -> None:
    est = estimate(V_REF, *spinning(), EstimatorSettings(method="standard"))
    assert slipping(est) == [2]
    assert est.c_i == [1.0] * 7 and est.c == 1.0


def test_bad_shapes_are_rejected() -> None:
    with pytest.raises(ValueError):
        estimate([0.0], [0.0], [0.0], DEFAULT)
    with pytest.raises(ValueError):
        estimate([0.0, 0.0], [0.0, 0.0], [0.0], DEFAULT)
    with pytest.raises(ValueError):
        SlipEstimator(DEFAULT, 7, 0.001).step([0.0] * 6, [0.0] * 6, [0.0] * 6)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300])
def test_faulty_reading_flags_nothing(bad: float) -> None:
    v, tau = spinning()
    for arr in (v, tau):
        saved, arr[4] = arr[4], bad
        est = estimate(V_REF, v, tau, DEFAULT)
        assert not any(est.cond2) and est.c == 1.0
        arr[4] = saved


def test_absurd_finite_readings_still_make_a_valid_message() -> None:
    """1.8e308 against -1.8e308 overflows the speed error to inf: the fuzz test crashed the
    estimator's SlipEstimate with it. The tick flags nothing and reports finite numbers."""
    from schemas.messages import SlipEstimate

    big = 1.7976931348623157e308
    v_ref, v, tau = [-big] + V_REF[1:], [big] + [0.25] * 6, [big] + [0.5] * 6
    est = SlipEstimator(DEFAULT, 7, 0.001).step(v_ref, v, tau)
    assert not any(est.cond2) and est.c == 1.0
    SlipEstimate(tick=0, method="proposed", e=est.e, cond1=est.cond1, cond2=est.cond2, c_i=est.c_i, c=est.c)


# --- invariants --------------------------------------------------------------------------------


@given(ticks(), all_settings)
def test_c_within_floor_and_one_and_finite(tick: tuple, s: EstimatorSettings) -> None:
    est = estimate(*tick, s)
    assert s.c_floor <= est.c_raw == est.c <= 1.0
    assert all(math.isfinite(x) and x >= 0.0 for x in est.c_i)
    assert all(c2 <= c1 for c1, c2 in zip(est.cond1, est.cond2, strict=True))


@given(ticks(), all_settings)
def test_c_is_one_when_nothing_slips(tick: tuple, s: EstimatorSettings) -> None:
    est = estimate(*tick, s)
    if not any(est.cond2):
        assert est.c == 1.0 and est.c_i == [1.0] * len(est.c_i)


@given(ticks(), all_settings, st.randoms(use_true_random=False))
def test_permuting_wheels_permutes_the_verdict(tick: tuple, s: EstimatorSettings, rnd) -> None:
    n = len(tick[0])
    perm = list(range(n))
    rnd.shuffle(perm)
    a = estimate(*tick, s)
    b = estimate(*([x[p] for p in perm] for x in tick), s)
    assert b.e == [a.e[p] for p in perm]
    assert b.cond1 == [a.cond1[p] for p in perm]
    assert b.cond2 == [a.cond2[p] for p in perm]
    assert b.c_i == [a.c_i[p] for p in perm]
    assert b.c == a.c


@given(st.data(), all_settings)
def test_zero_and_negative_loads_never_give_nan(data: st.DataObject, s: EstimatorSettings) -> None:
    n = data.draw(st.integers(2, 9))
    v_ref, v = (data.draw(st.lists(speeds, min_size=n, max_size=n)) for _ in range(2))
    tau = data.draw(st.lists(st.floats(-50.0, 0.0) | st.just(0.0), min_size=n, max_size=n))
    est = estimate(v_ref, v, tau, s)
    assert all(math.isfinite(x) for x in (*est.c_i, est.c))
    assert all(math.isfinite(x) for x in est.e)


@given(ticks(), all_settings.map(lambda s: s.model_copy(update={"method": "standard"})))
def test_standard_method_is_always_one(tick: tuple, s: EstimatorSettings) -> None:
    assert estimate(*tick, s).c == 1.0
    est = SlipEstimator(s, len(tick[0]), 0.01)
    assert est.step(*tick).c == 1.0


# --- the stateful filter -----------------------------------------------------------------------


@settings(max_examples=50)
@given(st.integers(2, 7).flatmap(lambda n: st.lists(ticks(n, n), min_size=1, max_size=30)), all_settings)
def test_filtered_c_stays_in_range(seq: list, s: EstimatorSettings) -> None:
    est = SlipEstimator(s, len(seq[0][0]), 0.01)
    for tick in seq:
        out = est.step(*tick)
        assert s.c_floor <= out.c <= 1.0
        assert out.c == est.c


@given(st.lists(ticks(7, 7), min_size=1, max_size=20))
def test_literal_filter_is_the_raw_estimate(seq: list) -> None:
    est = SlipEstimator(LITERAL, 7, 0.001)
    for tick in seq:
        assert est.step(*tick) == estimate(*tick, LITERAL)


def test_filter_attacks_then_recovers_at_the_rate() -> None:
    dt = 0.01
    s = EstimatorSettings(filter_tau=0.04, recovery_rate=0.5, c_floor=0.2)
    est = SlipEstimator(s, 7, dt)
    v, tau = spinning()
    target = estimate(V_REF, v, tau, s).c_raw
    alpha = dt / (0.04 + dt)
    c = 1.0
    for _ in range(50):
        c = (1 - alpha) * c + alpha * target
        assert est.step(V_REF, v, tau).c == pytest.approx(c)
    assert est.c == pytest.approx(target, abs=1e-4)
    start = est.c
    for k in range(1, 200):
        expected = min(1.0, start + 0.5 * dt * k)
        assert est.step(V_REF, NORMAL_V, NORMAL_TAU).c == pytest.approx(expected)
    assert est.c == 1.0
    est.step(V_REF, v, tau)
    est.reset()
    assert est.c == 1.0


def test_filter_is_deterministic() -> None:
    v, tau = spinning()
    runs = []
    for _ in range(2):
        est = SlipEstimator(DEFAULT, 7, 0.001)
        runs.append([est.step(V_REF, v if k % 7 else NORMAL_V, tau).c for k in range(100)])
    assert runs[0] == runs[1]


# --- the per-wheel method ----------------------------------------------------------------------

per_wheel_settings = all_settings.map(lambda s: s.model_copy(update={"method": "perwheel"}))


def test_perwheel_scales_only_the_slipping_wheel() -> None:
    v, tau = spinning()
    s = DEFAULT.model_copy(update={"method": "perwheel"})
    est = estimate(V_REF, v, tau, s)
    proposed = estimate(V_REF, v, tau, DEFAULT)
    assert slipping(est) == [2] and est.c_i == proposed.c_i
    assert est.scale is not None and proposed.scale is None
    assert est.scale[2] == pytest.approx(max(s.c_floor, proposed.c_i[2]))
    assert [x for i, x in enumerate(est.scale) if i != 2] == [1.0] * 6  # the loaded wheels keep full torque
    assert est.c == min(est.scale)


@given(ticks(), per_wheel_settings)
def test_perwheel_factors_within_floor_and_one(tick: tuple, s: EstimatorSettings) -> None:
    est = estimate(*tick, s)
    assert est.scale is not None and len(est.scale) == len(tick[0])
    assert all(s.c_floor <= x <= 1.0 and math.isfinite(x) for x in est.scale)
    assert all(x == 1.0 for x, slip in zip(est.scale, est.cond2, strict=True) if not slip)
    assert est.c == min(est.scale)


@given(ticks(), per_wheel_settings)
def test_perwheel_is_one_when_nothing_slips(tick: tuple, s: EstimatorSettings) -> None:
    est = estimate(*tick, s)
    if not any(est.cond2):
        assert est.scale == [1.0] * len(tick[0]) and est.c == 1.0


@given(ticks(), per_wheel_settings, st.randoms(use_true_random=False))
def test_perwheel_permuting_wheels_permutes_the_factors(tick: tuple, s: EstimatorSettings, rnd) -> None:
    n = len(tick[0])
    perm = list(range(n))
    rnd.shuffle(perm)
    a = estimate(*tick, s)
    b = estimate(*([x[p] for p in perm] for x in tick), s)
    assert b.scale == [a.scale[p] for p in perm]


@settings(max_examples=50)
@given(st.integers(2, 7).flatmap(lambda n: st.lists(ticks(n, n), min_size=1, max_size=30)), per_wheel_settings)
def test_perwheel_filtered_factors_stay_in_range(seq: list, s: EstimatorSettings) -> None:
    est = SlipEstimator(s, len(seq[0][0]), 0.01)
    for tick in seq:
        out = est.step(*tick)
        assert out.scale is not None and all(s.c_floor <= x <= 1.0 for x in out.scale)
        assert out.c == min(out.scale) == est.c
    est.reset()
    assert est.step(*seq[0]).scale == SlipEstimator(s, len(seq[0][0]), 0.01).step(*seq[0]).scale


def test_perwheel_filter_recovers_each_wheel_on_its_own() -> None:
    dt = 0.01
    s = EstimatorSettings(method="perwheel", filter_tau=0.0, recovery_rate=0.5, c_floor=0.2)
    est = SlipEstimator(s, 7, dt)
    v, tau = spinning(2)
    first = est.step(V_REF, v, tau)
    assert first.scale[2] == pytest.approx(estimate(V_REF, v, tau, s).scale[2]) and first.scale.count(1.0) == 6
    v, tau = spinning(4)  # wheel 2 recovers at the rate while wheel 4 is cut
    second = est.step(V_REF, v, tau)
    assert second.scale[2] == pytest.approx(first.scale[2] + 0.5 * dt)
    assert second.scale[4] == pytest.approx(estimate(V_REF, v, tau, s).scale[4])
