"""The supervisor's node: the mission's inputs and outputs on the dataflow, its events emitted.

What it decides lives in services.supervisor.mission, free of any runtime. References for tick k
come from the body state of tick k and reach the drives one tick late, as every non-plant input
does in lockstep.
"""

from __future__ import annotations

import threading
from typing import Any

import pydantic

from services import dataflow as df
from services.sim.scene import Scene
from services.supervisor.mission import Mission, MissionSettings, Notice
from services.vehicle import load_vehicle
from stack.compose import describe_all
from stack.node import EventBudget, Input, Node, NodeContext, Output

ROLE = df.SUPERVISOR
REFUSED_EVENTS = EventBudget(in_full=20)
Settings = MissionSettings  # stack.compose validates a service's settings by its module's `Settings`


class Supervisor(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        vehicle = load_vehicle(ctx.vehicle)
        scene = Scene.model_validate(ctx.scene)
        realtime = ctx.mode == "realtime"
        self.mission = Mission(ctx.settings, vehicle, scene, ctx.step_dt, restarted=ctx.restarted, realtime=realtime)
        self.lock = threading.Lock()  # liveliness arrives on Zenoh's thread, steps on the runner's
        self.watches_liveliness = True
        self.inputs = [
            Input.of(df.FLOW, df.BODY_STATE, ROLE, "body", trigger=True),
            Input.of(df.FLOW, df.ESTOP, ROLE, "estop"),
            Input.of(df.FLOW, df.BODY_COMMAND, ROLE, "command"),
            Input.of(df.FLOW, df.RESUME, ROLE, "resume"),
        ]
        self.outputs = [
            Output.of(df.WHEEL_REFERENCES, "ref"),
            Output.of(df.SUPERVISOR_STATUS, "status"),
        ]

    def on_liveliness(self, node_id: str, alive: bool) -> None:
        """Told under the lock, so a safe stop and the step beside it are emitted in the order they happened."""
        with self.lock:
            self._tell(self.mission.liveliness(node_id, alive))

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        with self.lock:
            decided = self.mission.step(tick, inputs["body"], inputs["estop"], inputs["command"], inputs["resume"])
            self._tell(decided.notices)
        return {"ref": decided.ref, "status": decided.status}

    def _tell(self, notices: list[Notice]) -> None:
        for n in notices:
            # every refusal counts, but a flood of bad input (a rogue, a broken peer) is told in samples
            if n.kind == "input.refused" and not REFUSED_EVENTS.allows(n.data["count"]):
                continue
            self.emit(n.kind, n.text, level=n.level, tick=n.tick, **n.data)


def build(ctx: NodeContext) -> Node:
    return Supervisor(ctx)


def check(compose) -> None:
    """A restarted supervisor would start driving with no memory of the fault it restarted
    from (and the plant would hold for a fault it never hears), so it is not restartable. It reads
    the scene, which a set without the sim would otherwise not check before it starts."""
    problems = []
    for name, svc in compose.services.items():
        if svc.module == __name__ and svc.restart.policy != "no":
            problems.append(
                f"services.{name}.restart: the supervisor cannot be restarted mid-run (it would drive "
                "without its safe stop); set policy: no"
            )
    try:
        Scene.model_validate(compose.scene)
    except pydantic.ValidationError as exc:
        problems += [f"scene.{line}" for line in describe_all(exc, Scene)]
    if problems:
        raise ValueError("\n".join(problems))
