"""Lockstep survives a put that reached no one.

A real router and two nodes on their own Zenoh sessions: a producer that steps tick 0 at once,
and a consumer whose subscription is declared only after that put has gone. The producer waits
for the consumer's answer to tick 0; after `RESEND_S` it puts tick 0 again, and the run goes on.
With re-sends pushed out past the timeout, the same start stalls into a timeout fault, which
shows the first put really was lost.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from schemas.codec import encode
from schemas.messages import RunInfo, WheelCommand, WheelStates
from stack import keys, runner
from stack.node import Input, Node, NodeContext, Output
from stack.runner import LockstepRunner, NodeRunner
from stack.session import open_client, open_router

ROBOT = "resend"
TICKS = 20


class Producer(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.inputs = [Input("pong", WheelCommand, "toy/pong", delay=1)]
        self.outputs = [Output("ping", WheelStates, "toy/ping")]

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        return {"ping": WheelStates(tick=tick, t=0.01 * tick, angle=[0.0], omega=[float(tick)], load=[0.0])}


class Consumer(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.inputs = [Input("ping", WheelStates, "toy/ping")]
        self.outputs = [Output("pong", WheelCommand, "toy/pong")]

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        omega = inputs["ping"].omega[0]
        return {"pong": WheelCommand(tick=tick, wheel=0, torque=0.0, v_ref=0.0, v=omega, tau=0.0)}


def start_node(cls: type[Node], name: str, endpoint: str, run_dir: Path, timeout_s: float):
    ctx = NodeContext(service=name, index=0, replicas=1, settings=None, run_dir=run_dir)
    session = open_client([endpoint])
    node_runner = LockstepRunner(cls(ctx), session, ROBOT, "lockstep", 100.0, timeout_s, timeout_s)
    node_runner.declare()
    thread = threading.Thread(target=node_runner.run, daemon=True)
    thread.start()
    return node_runner, session, thread


def start_run(router, node_runner: NodeRunner) -> None:
    """run/start until the node has it: its subscription reaches the router a moment after
    declare() returns (the launcher waits for liveliness tokens instead); a started node
    ignores the later ones."""
    info = RunInfo(run="resend", robot=ROBOT, mode="lockstep", seed=0, control_hz=100.0, nodes=["producer", "consumer"])
    payload, encoding = encode(info)

    def started() -> bool:
        router.put(keys.absolute(ROBOT, keys.RUN_START), payload, encoding=encoding)
        return node_runner.started.wait(0.05)

    assert wait_until(started, 10.0), f"{node_runner.node_id} never got run/start"


def wait_until(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def late_consumer_run(tmp_path: Path, timeout_s: float, watch_s: float) -> tuple[NodeRunner, NodeRunner]:
    router, endpoint = open_router()
    started = []
    try:
        producer = start_node(Producer, "producer", endpoint, tmp_path, timeout_s)
        started.append(producer)
        start_run(router, producer[0])
        assert wait_until(lambda: producer[0].stats.steps >= 1, 10.0), "the producer never stepped tick 0"
        consumer = start_node(Consumer, "consumer", endpoint, tmp_path, timeout_s)  # after tick 0 went out
        started.append(consumer)
        start_run(router, consumer[0])
        wait_until(lambda: consumer[0].stats.steps >= TICKS and producer[0].stats.steps >= TICKS, watch_s)
    finally:
        for node_runner, _, _ in started:
            node_runner.stop.set()
            with node_runner.cond:
                node_runner.cond.notify_all()
        for node_runner, session, thread in started:
            thread.join(timeout=5.0)
            node_runner.close()
            session.close()
        router.close()
    return producer[0], consumer[0]


def test_a_tick_put_before_its_consumer_subscribed_is_put_again_and_the_run_goes_on(tmp_path):
    producer, consumer = late_consumer_run(tmp_path, timeout_s=5.0, watch_s=10.0)
    assert consumer.stats.steps >= TICKS and producer.stats.steps >= TICKS, (producer.stats, consumer.stats)
    assert producer.stats.resent >= 1
    assert producer.stats.faults == 0 and consumer.stats.faults == 0


def test_without_the_re_send_the_same_start_is_a_timeout_fault(tmp_path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(runner, "RESEND_S", 60.0)
    producer, consumer = late_consumer_run(tmp_path, timeout_s=1.0, watch_s=2.5)
    assert consumer.stats.steps == 0 and producer.stats.steps == 1, (producer.stats, consumer.stats)
    assert producer.stats.faults == 1 and producer.stats.resent == 0
