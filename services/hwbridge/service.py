"""The hardware bridge as the plant process: CiA 402 wheel drives on CANopen behind the sim's keys.

Swapping `services.sim.service` for this module in a compose file takes the stack to
the robot; nothing else changes. Wheel i (0-based, vehicle-file order) is the drive
with node ID `node_ids[i]`, by default i + 1. docs/hardware.md has the bring-up.
"""

from __future__ import annotations

from services import dataflow as df
from services.hwbridge.settings import Settings, node_ids
from services.plant_node import PlantNode
from services.vehicle import load_vehicle
from stack.node import Node, NodeContext

ROLE = df.PLANT


def check(compose) -> None:
    """A bad node map or a lockstep run is refused before any process starts."""
    if compose.vehicle is None:
        raise ValueError("vehicle: the hardware bridge needs a vehicle file")
    if compose.mode != "realtime":
        raise ValueError("mode: the hardware bridge runs on the wall clock; set mode: realtime")
    vehicle = load_vehicle(compose.vehicle)
    name = next(n for n, svc in compose.services.items() if svc.module == __name__)
    s = Settings.model_validate(compose.services[name].settings)
    n = len(vehicle.wheels)
    ids = node_ids(s, n)
    where = f"services.{name}.settings"
    if len(ids) != n:
        raise ValueError(f"{where}.node_ids: {len(ids)} given, the vehicle has {n} wheels")
    if s.polarity is not None and len(s.polarity) != n:
        raise ValueError(f"{where}.polarity: {len(s.polarity)} given, the vehicle has {n} wheels")
    if s.link_encoders is not None and len(s.link_encoders) != len(vehicle.links):
        raise ValueError(
            f"{where}.link_encoders: {len(s.link_encoders)} given, the vehicle has {len(vehicle.links)} links"
        )
    every = ids + [e.node_id for e in s.link_encoders or []] + [s.master_id]
    if any(not 1 <= i <= 127 for i in every) or len(set(every)) != len(every):
        raise ValueError(
            f"{where}.node_ids: node IDs (the drives', the encoders', master_id) must be distinct and in 1..127 "
            f"(given: {every})"
        )
    if s.heartbeat_misses * s.heartbeat_ms > 0xFFFF:
        raise ValueError(f"{where}.heartbeat_ms: heartbeat_misses x heartbeat_ms must fit 0x1016's 16 bits (65535 ms)")
    if s.heartbeat_misses * s.heartbeat_ms / 1000.0 <= 1.0 / compose.rates.control_hz:
        raise ValueError(f"{where}.heartbeat_ms: the heartbeat timeout must be longer than a control period")
    if s.rpdo_deadline_periods * 1000.0 / compose.rates.control_hz > 0xFFFF:
        raise ValueError(f"{where}.rpdo_deadline_periods: the deadline must fit 0x1400.5's 16 bits (65535 ms)")


def build(ctx: NodeContext) -> Node:
    from services.hwbridge.plant import HwPlant  # canopen loads here, not when a compose file is checked

    vehicle = load_vehicle(ctx.vehicle)
    n = len(vehicle.wheels)
    plant = HwPlant(ctx.settings, node_ids(ctx.settings, n), control_hz=ctx.control_hz)
    max_age = ctx.seconds(ctx.settings.max_age_periods)
    return PlantNode(ctx, plant, n, max_age, vehicle.motor.torque_limit)
