"""The plant as a node: any `Plant` (sim or hardware bridge) behind the same keys.

lockstep: tick k applies the commands of tick k-1 for one control period, then
publishes the state of tick k. realtime: each period it writes the newest commands;
a wheel whose command is older than `command_max_age` gets zero torque (deadman).

The plant is the last hop before the motors, so it also refuses what no drive should
send: a torque beyond the motor's limit is clamped to it, and a non-finite one is
zero, each with a logged event. And it watches every node's liveliness: a lost node
means zero torque from the next tick, without waiting for the supervisor's safe stop to
travel through the drives (on a loaded machine those two hops took up to 70 ms); the
hold ends when the supervisor, having reported the fault, drives again (a resume).
"""

from __future__ import annotations

import math
import threading
from typing import Any

from schemas.messages import BodyState, EStop, SupervisorStatus, WheelCommand, WheelStates
from services import dataflow as df
from services.plant import Plant
from stack.node import EventBudget, Input, Node, NodeContext, Output

CLAMP_EVENTS = EventBudget(in_full=20)


class PlantNode(Node):
    def __init__(
        self,
        ctx: NodeContext,
        plant: Plant,
        n_wheels: int,
        command_max_age: float,
        torque_limit: float = math.inf,
    ) -> None:
        super().__init__(ctx)
        self.plant = plant
        self.n = n_wheels
        self.torque_limit = torque_limit
        self.clamped = 0  # commands clamped or zeroed so far
        self.faulted = False  # a lockstep timeout latched zero torque
        self.inputs = [
            Input.of(
                df.FLOW, df.WHEEL_COMMAND, df.PLANT, "commands", count=n_wheels, max_age=command_max_age, partial=True
            ),
            Input.of(df.FLOW, df.ESTOP, df.PLANT, "estop"),
            Input.of(df.FLOW, df.SUPERVISOR_STATUS, df.PLANT, "status"),
        ]
        self.estopped = False
        self.watches_liveliness = True
        self.held: str | None = None  # why torque is held at zero after a lost node
        self.seen_fault = False  # the supervisor has reported it since: its next drive is a resume
        self.outputs = [
            Output.of(df.WHEEL_STATES, "state"),
            Output.of(df.BODY_STATE, "body"),
        ]
        self._hold = threading.Lock()  # on_liveliness comes on a Zenoh thread, steps on the loop's

    def configure(self) -> None:
        self.plant.configure()

    def activate(self) -> None:
        self.plant.activate()

    def deactivate(self) -> None:
        self.plant.deactivate()

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        estop: EStop | None = inputs["estop"]
        if estop is not None and not self.estopped:
            self.estopped = True
            self.emit("plant.estop", f"from {estop.source}: {estop.reason}; zero torque", level="critical", tick=tick)
            stop = getattr(self.plant, "estop", None)
            if stop is not None:
                stop(estop.reason)
        with self._hold:
            self._release(tick, inputs.get("status"))
            held = self.held is not None
        if tick > 0:
            stopped = self.estopped or self.faulted or held
            self.plant.write([0.0] * self.n if stopped else self._torques(tick, inputs["commands"]))
        sample = self.plant.read()
        for fault in sample.faults:
            self.emit("plant.fault", fault, level="critical" if sample.stopped else "error", tick=tick)
        b = sample.body
        return {
            "state": WheelStates(
                tick=tick,
                t=sample.t,
                angle=[w.angle for w in sample.wheels],
                omega=[w.omega for w in sample.wheels],
                load=[w.load for w in sample.wheels],
            ),
            "body": BodyState(
                tick=tick,
                t=sample.t,
                link_angles=b.link_angles,
                pitch=b.pitch,
                roll=b.roll,
                pose=b.pose,
                twist=b.twist,
                link_poses=b.link_poses,
                link_names=getattr(self.plant, "link_names", None) if tick == 0 else None,
                contact_forces=b.contact_forces,
                slip_ratio=b.slip_ratio,
            ),
        }

    def _torques(self, tick: int, commands: list[WheelCommand] | None) -> list[float]:
        """Zero for a wheel with no fresh command: the deadman lives in the plant, the last hop."""
        torques = [0.0] * self.n
        for cmd in commands or []:
            if 0 <= cmd.wheel < self.n:
                torques[cmd.wheel] = self._limit(tick, cmd)
        return torques

    def _limit(self, tick: int, cmd: WheelCommand) -> float:
        tau = cmd.torque
        if math.isfinite(tau) and abs(tau) <= self.torque_limit:
            return tau
        safe = math.copysign(self.torque_limit, tau) if math.isfinite(tau) else 0.0
        self.clamped += 1
        if CLAMP_EVENTS.allows(self.clamped):
            self.emit(
                "command.clamped",
                f"wheel {cmd.wheel}: torque {tau!r} N m beyond the motor limit {self.torque_limit:g}; applied {safe:g}",
                level="warning",
                tick=tick,
                wheel=cmd.wheel,
                torque=str(tau),
                applied=safe,
                count=self.clamped,
            )
        return safe

    def on_liveliness(self, node_id: str, alive: bool) -> None:
        with self._hold:
            if alive or self.held is not None:
                return
            self.held, self.seen_fault = f"lost node {node_id}", False
        self.emit("plant.zero_torque", f"{self.held}: zero torque until the supervisor resumes", level="warning")

    def _release(self, tick: int, status: SupervisorStatus | None) -> None:
        if self.held is None or status is None:
            return
        if status.phase == "fault":
            self.seen_fault = True
        elif self.seen_fault:
            self.emit("plant.released", f"the supervisor drives again (was: {self.held})", tick=tick)
            self.held = None

    def on_fault(self, tick: int, reason: str) -> dict[str, Any]:
        """A lockstep tick whose commands did not come: zero torque from now on. A sim is frozen
        while it waits, so nothing was applied meanwhile; a hardware plant quick-stops its drives."""
        self.faulted = True
        stop = getattr(self.plant, "estop", None)
        if stop is not None:
            stop(reason)
        self.emit("plant.zero_torque", f"latched zero torque: {reason}", level="error", tick=tick)
        return {}
