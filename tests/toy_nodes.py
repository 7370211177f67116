"""Small test nodes for the runtime: a toy plant, N answering agents, a mixer with a delayed consumer.

Nonlinear on purpose, so any difference in delivery order or timing shows up in the hash.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

from pydantic import BaseModel, ConfigDict

from schemas.messages import SlipEstimate, WheelCommand, WheelStates
from stack.node import Input, Node, NodeContext, Output


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    ticks: int = 2000
    n: int = 7


class ToyPlant(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.n = ctx.settings.n
        self.ticks = ctx.settings.ticks
        self.inputs = [Input("commands", WheelCommand, "wheel/*/command", delay=1, count=self.n)]
        self.outputs = [Output("state", WheelStates, "wheels/state")]
        self.x = [0.1 * i for i in range(self.n)]
        self.hash = hashlib.sha256()
        self.dt = ctx.dt

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        if inputs["commands"]:
            for cmd in inputs["commands"]:
                x = self.x[cmd.wheel]
                self.x[cmd.wheel] = x + self.dt * (cmd.torque - 0.3 * x**3 + 0.05 * math.sin(3 * x))
        self.hash.update(repr(self.x).encode())
        if tick == self.ticks:
            digest = self.hash.hexdigest()
            (self.ctx.run_dir / "summary.txt").write_text(f"trajectory_hash: {digest}\nfinal: {self.x!r}\n")
            self.emit("run.finished", f"{tick} ticks", ok=True, trajectory_hash=digest)
            return {}
        t = tick * self.dt
        return {"state": WheelStates(tick=tick, t=t, angle=list(self.x), omega=list(self.x), load=[0.0] * self.n)}


class ToyAgent(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.inputs = [
            Input("state", WheelStates, "wheels/state", trigger=True),
            Input("gain", SlipEstimate, "toy/gain", delay=1),
        ]
        self.outputs = [Output("command", WheelCommand, "wheel/{i}/command")]

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        state = inputs["state"]
        gain = inputs["gain"].c if inputs["gain"] is not None else 1.0
        target = math.sin(0.01 * tick + self.ctx.index)
        return {
            "command": WheelCommand(
                tick=tick,
                wheel=self.ctx.index,
                torque=(tau := 4.0 * gain * (target - state.angle[self.ctx.index])),
                v_ref=0.0,
                v=0.0,
                tau=tau,
            )
        }

    def on_fault(self, tick: int, reason: str) -> dict[str, Any]:
        return {"command": WheelCommand(tick=tick, wheel=self.ctx.index, torque=0.0, v_ref=0.0, v=0.0, tau=0.0)}


class ToyMixer(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        n = ctx.settings.n
        self.inputs = [Input("commands", WheelCommand, "wheel/*/command", count=n)]
        self.outputs = [Output("gain", SlipEstimate, "toy/gain")]

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        u = [c.torque for c in inputs["commands"]]
        c = 0.5 + 0.5 / (1.0 + sum(abs(v) for v in u) / len(u))
        n = len(u)
        return {
            "gain": SlipEstimate(tick=tick, method="toy", e=u, cond1=[False] * n, cond2=[False] * n, c_i=[c] * n, c=c)
        }


def build(ctx: NodeContext) -> Node:
    return {"plant": ToyPlant, "agent": ToyAgent, "mixer": ToyMixer}[ctx.service](ctx)
