"""The tick rules as a pure buffer: what tick k waits for, and what it gets."""

from __future__ import annotations

from schemas.messages import WheelCommand, WheelReferences
from stack.gate import TickGate
from stack.node import Input


def cmd(tick, wheel, torque=0.0):
    return WheelCommand(tick=tick, wheel=wheel, torque=torque, v_ref=0.0, v=0.0, tau=torque)


def test_fan_in_waits_for_every_replica_and_orders_by_index():
    gate = TickGate([Input("c", WheelCommand, "wheel/*/command", count=3)])
    assert not gate.ready(0)
    for w in (10, 2, 2):
        gate.offer("c", f"wheel/{w}/command", cmd(0, w))
    assert not gate.ready(0), "a repeated key does not count twice"
    gate.offer("c", "wheel/1/command", cmd(0, 1))
    assert gate.ready(0)
    assert [m.wheel for m in gate.take(0)["c"]] == [1, 2, 10]


def test_delayed_input_uses_the_previous_tick_and_none_before_start():
    gate = TickGate([Input("r", WheelReferences, "wheels/ref", delay=1)])
    assert gate.ready(0)
    assert gate.take(0) == {"r": None}
    assert not gate.ready(1)
    gate.offer("r", "wheels/ref", WheelReferences(tick=1, v_ref=[2.0]))
    assert not gate.ready(1), "tick 1 needs the reference of tick 0"
    gate.offer("r", "wheels/ref", WheelReferences(tick=0, v_ref=[1.0]))
    assert gate.take(1)["r"].v_ref == [1.0]
    assert gate.take(2)["r"].v_ref == [2.0]


def test_late_copies_of_consumed_ticks_are_dropped():
    gate = TickGate([Input("c", WheelCommand, "wheel/0/command")])
    gate.offer("c", "wheel/0/command", cmd(0, 0))
    gate.take(0)
    gate.offer("c", "wheel/0/command", cmd(0, 0, torque=9.0))
    assert not gate.ready(1)
    gate.offer("c", "wheel/0/command", cmd(1, 0, torque=1.0))
    assert gate.take(1)["c"].torque == 1.0


def test_side_inputs_are_latest_and_never_waited_for():
    gate = TickGate([Input("c", WheelCommand, "x", waited=False)])
    assert gate.ready(5) and gate.take(5) == {"c": None}
    gate.offer("c", "x", cmd(3, 0, 1.0))
    gate.offer("c", "x", cmd(1, 0, 2.0))
    assert gate.take(6)["c"].torque == 2.0


def test_realtime_max_age_makes_an_old_input_missing():
    gate = TickGate([Input("c", WheelCommand, "x", max_age=0.0)])
    gate.offer("c", "x", cmd(0, 0))
    assert gate.latest()["c"] is None
    gate = TickGate([Input("c", WheelCommand, "x", max_age=10.0)])
    gate.offer("c", "x", cmd(0, 0))
    assert gate.latest()["c"] is not None


def est(tick, c):
    return WheelReferences(tick=tick, v_ref=[c])


def test_a_slower_producers_step_serves_each_tick_until_its_next():
    """A producer of period 3 read with delay 1: ticks 1-3 read its tick 0, ticks 4-6 its tick 3."""
    gate = TickGate([Input("r", WheelReferences, "wheels/ref", delay=1, period=3)])
    assert gate.take(0) == {"r": None}
    assert not gate.ready(1)
    gate.offer("r", "wheels/ref", est(0, 1.0))
    got = []
    for k in (1, 2, 3):
        assert gate.ready(k)
        got.append(gate.take(k)["r"].v_ref)
    assert got == [[1.0]] * 3
    assert not gate.ready(4), "tick 4 reads the producer's tick 3"
    gate.offer("r", "wheels/ref", est(3, 2.0))
    assert [gate.take(k)["r"].v_ref for k in (4, 5, 6)] == [[2.0]] * 3
    gate.offer("r", "wheels/ref", est(3, 9.0))  # a late copy of a step no later tick reads
    assert not gate.ready(7)


def test_a_slower_consumer_reads_the_ticks_it_steps_on_and_keeps_nothing_else():
    """A node stepping on even ticks, fed every tick: tick 2 reads tick 2, not the tick 1 before it."""
    gate = TickGate([Input("c", WheelCommand, "wheel/0/command")])
    for t in (0, 1, 2):
        gate.offer("c", "wheel/0/command", cmd(t, 0, torque=float(t)))
    assert gate.take(0)["c"].torque == 0.0
    assert gate.take(2)["c"].torque == 2.0
    assert gate._by_tick["c"] == {}, "ticks it skipped are not held"
