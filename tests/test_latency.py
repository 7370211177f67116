"""The realtime loop-latency counter: what bench/latency.py reports."""

from __future__ import annotations

import pytest

from stack.latency import LoopLatency


def test_a_tick_counts_when_its_last_reply_arrives_and_late_or_lost_ticks_are_missed():
    loop = LoopLatency(replies=3, period_s=0.005)
    loop.sent_at(0, 1.000)
    for t in (1.0002, 1.0004, 1.0010):
        loop.arrived(0, t)
    loop.sent_at(1, 1.005)
    for t in (1.006, 1.007, 1.0125):  # the last command came 7.5 ms after: past the 5 ms period
        loop.arrived(1, t)
    loop.sent_at(2, 1.010)
    loop.arrived(2, 1.011)  # two replies never came
    loop.sent_at(3, 1.015)
    loop.arrived(9, 1.016)  # a reply to a tick never sent is ignored
    out = loop.summary()
    assert out["ticks"] == 4 and out["complete"] == 2
    assert out["max_us"] == pytest.approx(7500) and out["p50_us"] == pytest.approx(4250)
    # tick 1 late; ticks 2 and 3 still open, not yet counted missed
    assert out["missed_deadlines"] == 1


def test_ticks_that_never_complete_are_missed_once_they_age_out():
    loop = LoopLatency(replies=2, period_s=0.001)
    for k in range(1200):
        loop.sent_at(k, k * 0.001)
    assert loop.summary()["missed_deadlines"] == 1200 - 1000
