"""The scene built in a pybullet client."""

from __future__ import annotations

import pybullet as pb

from services.sim.scene import Scene


def build_scene(scene: Scene, client: int) -> dict[str, int]:
    """Create floor (and step) in `client`; returns body ids by name. Friction on the world side is
    the multiplier itself, since Bullet multiplies the two bodies' coefficients."""
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    floor = pb.createMultiBody(0.0, plane, physicsClientId=client)
    pb.changeDynamics(floor, -1, lateralFriction=scene.floor_friction, physicsClientId=client)
    ids = {"floor": floor}
    box = scene.step_box()
    if box is not None:
        centre, half = box
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        step = pb.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=client)
        pb.changeDynamics(step, -1, lateralFriction=scene.step_friction, physicsClientId=client)
        ids["step"] = step
    return ids
