"""Stand-ins for the drive agents: a constant torque per wheel, to run the sim with nothing else."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict

from schemas.messages import WheelCommand, WheelStates
from stack.node import Input, Node, NodeContext, Output


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    torque: float = 0.5
    seconds: float = 1.0


class StandinDrive(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.dt = ctx.dt
        self.inputs = [Input("state", WheelStates, "wheels/state", trigger=True, max_age=0.1)]
        self.outputs = [Output("command", WheelCommand, "wheel/{i}/command")]
        self.done = False

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        state: WheelStates | None = inputs["state"]
        if state is not None and state.t >= self.ctx.settings.seconds and self.ctx.index == 0 and not self.done:
            self.done = True
            self.emit(
                "run.finished",
                f"wheel 0 at {state.omega[0]:.4f} rad/s after {state.t:.2f} s",
                ok=True,
                omega=state.omega[0],
                t=state.t,
            )
        return {
            "command": WheelCommand(
                tick=tick, wheel=self.ctx.index, torque=self.ctx.settings.torque, v_ref=0.0, v=0.0, tau=0.0
            )
        }


def build(ctx: NodeContext) -> Node:
    return StandinDrive(ctx)
