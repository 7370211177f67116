"""The filtered slip figures: wheels off the ground or barely turning do not count, slip is smoothed
over 0.3 s, peaks are per group, the mean is of |S|."""

import pytest

from services.recorder.slip_metrics import WheelInfo, slip_figures

DT = 0.005
WHEELS = [WheelInfo("a", "front", 0.066, 1.0), WheelInfo("b", "rear", 0.066, 1.0)]


def run(n, slip, normal, omega, vx=0.2):
    t = [k * DT for k in range(n)]
    return slip_figures(t, [slip(k) for k in range(n)], [normal(k) for k in range(n)],
                        [omega(k) for k in range(n)], [vx] * n, WHEELS, peak_slip=0.15)  # fmt: skip


def test_a_wheel_in_the_air_or_creeping_does_not_count():
    rolling = 0.2 / 0.066
    # wheel a spins at 100 % in the air from tick 100 on; wheel b creeps at 0.01 m/s (100 % by eq. 6)
    f = run(
        400,
        slip=lambda k: [1.0 if k >= 100 else 0.0, 1.0],
        normal=lambda k: [30.0 if k < 100 else 1.0, 30.0],
        omega=lambda k: [rolling, 0.01 / 0.066],
    )
    assert f["contact"]["peak_contact"] == pytest.approx(0.0)
    assert f["contact"]["per_group"] == {"front": 0.0, "rear": None}
    assert f["filter"]["counted_fraction"] == pytest.approx(100 / 800)


def test_a_one_tick_spike_is_smoothed_and_the_mean_is_of_magnitudes():
    rolling = 0.2 / 0.066
    f = run(
        400,
        slip=lambda k: [0.9 if k == 200 else (0.1 if k % 2 else -0.1), 0.3],
        normal=lambda k: [30.0, 30.0],
        omega=lambda k: [rolling, rolling],
    )
    c = f["contact"]
    assert c["per_wheel_peak"][0] < 0.1  # 0.9 for one tick of 60 is 0.015 above the window's mean
    assert c["per_wheel_peak"][1] == pytest.approx(0.3)
    assert c["mean_abs"] == pytest.approx((399 * 0.1 + 0.9 + 400 * 0.3) / 800)
    assert c["time_above_peak_grip_s"] == {"a": 0.0, "b": pytest.approx(400 * DT)}


def test_body_speed_slip_is_eq_6_with_the_wheels_flat_floor_ratio():
    f = run(100, slip=lambda k: [0.0, 0.0], normal=lambda k: [30.0, 30.0], omega=lambda k: [0.4 / 0.066] * 2, vx=0.2)
    assert f["body"]["peak_contact"] == pytest.approx(0.5)
    assert f["body"]["mean_abs"] == pytest.approx(0.5)


def test_slip_peaks_are_spans_above_30_percent_joined_across_gaps_shorter_than_the_window():
    rolling = 0.2 / 0.066

    def bumps(k):  # 0.5 s at 0.8 from 1 s, two 0.2 s bursts 0.1 s apart from 2.5 s, 0.25 at 4 s
        t = k * DT
        s = 0.8 if 1.0 <= t < 1.5 or 2.5 <= t < 2.7 or 2.8 <= t < 3.0 else (0.25 if 4.0 <= t < 4.5 else 0.0)
        return [s, 0.0]

    f = run(1200, slip=bumps, normal=lambda k: [30.0, 30.0], omega=lambda k: [rolling, rolling])
    eps = f["contact"]["episodes"]
    assert len(eps) == 2, eps  # the 25 % span is no peak; the two bursts are one
    assert eps[0]["peak"] == pytest.approx(0.8) and 1.0 < eps[0]["start_s"] < 1.2 < 1.5 < eps[0]["end_s"] < 1.8
    assert 2.5 < eps[1]["start_s"] < 2.7 and 3.0 < eps[1]["end_s"] < 3.3, eps[1]
