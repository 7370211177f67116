"""The pybullet sim as the plant process."""

from __future__ import annotations

import pydantic
from pydantic import BaseModel, ConfigDict

from services import dataflow as df
from services.plant_node import PlantNode
from services.sim.scene import Scene
from services.vehicle import VehicleFileError, load_vehicle
from stack.compose import describe_all
from stack.node import MaxAgePeriods, Node, NodeContext

ROLE = df.PLANT


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    max_age_periods: MaxAgePeriods = 3.0  # the wheels' commands


def check(compose) -> None:
    """Scene and vehicle belong to the sim: refuse a bad one before any process starts."""
    problems = []
    if compose.vehicle is None:
        problems.append("vehicle: the sim needs a vehicle file")
    else:
        try:
            load_vehicle(compose.vehicle)
        except VehicleFileError as exc:
            problems.append(str(exc))
    try:
        Scene.model_validate(compose.scene)
    except pydantic.ValidationError as exc:
        problems += [f"scene.{line}" for line in describe_all(exc, Scene)]
    physics, control = compose.rates.physics_hz, compose.rates.control_hz
    if physics % control:
        problems.append(f"rates: physics_hz ({physics:g}) must be a multiple of control_hz ({control:g})")
    if problems:
        raise ValueError("\n".join(problems))


def build(ctx: NodeContext) -> Node:
    from services.sim.plant import SimPlant  # pybullet loads here, not when a compose file is checked

    vehicle = load_vehicle(ctx.vehicle)
    plant = SimPlant(
        vehicle,
        Scene.model_validate(ctx.scene),
        physics_hz=int(ctx.physics_hz),
        control_hz=int(ctx.control_hz),
        seed=ctx.seed,
    )
    max_age = ctx.seconds(ctx.settings.max_age_periods)
    return PlantNode(ctx, plant, len(vehicle.wheels), max_age, vehicle.motor.torque_limit)
