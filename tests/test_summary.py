"""The run summary: hand-computed slip figures, the finish cut-off, and a hash blind to interleaving."""

from __future__ import annotations

import random

from services.recorder.summary import RunSummary, render


def _feed(summary: RunSummary, rows: list[tuple], order_seed: int | None = None) -> None:
    calls = []
    for tick, slips, states, c in rows:
        calls.append(("body", (tick, tick * 0.005, slips)))
        calls.append(("estimate", (tick, c)))
        for wheel, (a, w, load) in enumerate(states):
            calls.append(("wheel_state", (tick, wheel, a, w, load)))
    if order_seed is not None:
        random.Random(order_seed).shuffle(calls)
    for name, args in calls:
        getattr(summary, name)(*args)


ROWS = [
    (0, [0.0, 0.0], [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)], 1.0),
    (1, [0.5, 0.1], [(0.1, 1.0, 2.0), (0.1, 1.0, 2.5)], 0.8),
    (2, [0.9, -0.2], [(0.2, 1.5, 3.0), (0.2, 1.2, 2.0)], 0.6),
    (3, [1.0, 0.4], [(0.3, 2.0, 1.0), (0.3, 1.0, 1.0)], 1.0),
]


def test_peaks_and_means_by_hand():
    s = RunSummary(2, ["a", "b"])
    _feed(s, ROWS)
    r = s.result()
    assert [w["peak_slip"] for w in r["wheels"]] == [1.0, 0.4]
    assert r["wheels"][0]["mean_slip"] == (0.0 + 0.5 + 0.9 + 1.0) / 4
    assert r["wheels"][1]["mean_slip"] == (0.0 + 0.1 - 0.2 + 0.4) / 4
    assert r["c"]["min"] == 0.6 and r["c"]["fraction_below_1"] == 0.5
    assert r["ticks"] == 4 and not r["finished"]


def test_ticks_after_the_finish_do_not_count():
    s = RunSummary(2)
    _feed(s, ROWS)
    s.event("run.finished", "info", "supervisor", "done", 2, {"ok": True, "climbed": True})
    r = s.result()
    assert r["ticks"] == 3 and r["climbed"] and r["ok"]
    assert r["wheels"][0]["peak_slip"] == 0.9
    cut = RunSummary(2)
    _feed(cut, ROWS[:3])
    cut.event("run.finished", "info", "supervisor", "done", 2, {"ok": True, "climbed": True})
    assert cut.result()["trajectory_hash"] == r["trajectory_hash"]


def test_hash_ignores_arrival_order_but_not_values():
    hashes = set()
    for seed in (None, 1, 2, 3):
        s = RunSummary(2)
        _feed(s, ROWS, seed)
        hashes.add(s.result()["trajectory_hash"])
    assert len(hashes) == 1
    changed = [list(r) for r in ROWS]
    changed[2][2] = [(0.2, 1.5, 3.0000000000000004), (0.2, 1.2, 2.0)]
    s = RunSummary(2)
    _feed(s, [tuple(r) for r in changed])
    assert s.result()["trajectory_hash"] not in hashes


def test_faults_and_render():
    s = RunSummary(2, ["a", "b"])
    _feed(s, ROWS)
    s.event("fault.timeout", "critical", "drive.1", "no state", 3, {})
    s.event("input.rejected", "warning", "drive.1", "bad", None, {})
    r = s.result()
    assert r["faults"] == ["drive.1: fault.timeout no state"]
    text = render(r)
    assert "trajectory_hash: " + r["trajectory_hash"] in text and "100.0%" in text


def test_without_ground_truth_ticks_count_and_slip_is_not_available():
    s = RunSummary(2, ["a", "b"])
    for tick in range(5):
        s.body(tick, tick * 0.005, None)
    r = s.result()
    assert r["ticks"] == 5 and r["duration_s"] == 0.02
    assert all(w["peak_slip"] is None and w["mean_slip"] is None for w in r["wheels"])
    assert "n/a" in render(r)
