"""The central slip estimator: every wheel's command of a tick (it carries the loop's report) in,
one factor c out."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import ConfigDict

from schemas.messages import SlipEstimate, WheelCommand
from services import dataflow as df
from services.estimator.core import EstimatorSettings, SlipEstimator
from services.vehicle import load_vehicle
from stack.node import Input, MaxAgePeriods, Node, NodeContext, Output

ROLE = df.ESTIMATOR


class Settings(EstimatorSettings):
    """The core's settings, plus `preset: literal` for the paper's equations with no conditioning."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    preset: Literal["conditioned", "literal"] = "conditioned"
    max_age_periods: MaxAgePeriods = 3.0  # the drives' reports

    def core(self) -> EstimatorSettings:
        fields = self.model_dump(exclude={"preset", "max_age_periods"})
        if self.preset == "literal":
            return EstimatorSettings.literal(method=self.method, sign=self.sign)
        return EstimatorSettings(**fields)


class EstimatorNode(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        n = len(load_vehicle(ctx.vehicle).wheels)
        self.settings = ctx.settings.core()
        self.core = SlipEstimator(self.settings, n, ctx.step_dt)
        age = ctx.seconds(ctx.settings.max_age_periods)
        self.inputs = [Input.of(df.FLOW, df.WHEEL_COMMAND, ROLE, "reports", count=n, trigger=True, max_age=age)]
        self.outputs = [Output.of(df.SLIP_ESTIMATE, "estimate")]

    def step(self, tick: int, inputs: dict[str, Any]) -> dict[str, Any]:
        reports: list[WheelCommand] | None = inputs["reports"]
        if reports is None:
            return {}  # realtime: no complete, fresh set of reports; the drives' deadman covers it
        est = self.core.step([r.v_ref for r in reports], [r.v for r in reports], [r.tau for r in reports])
        return {
            "estimate": SlipEstimate(
                tick=tick,
                method=self.settings.method,
                e=est.e,
                cond1=est.cond1,
                cond2=est.cond2,
                c_i=est.c_i,
                c=est.c,
                scale=est.scale,
            )
        }


def build(ctx: NodeContext) -> Node:
    return EstimatorNode(ctx)
