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
