"""The scene built in a pybullet client."""

from __future__ import annotations

import math

import pybullet as pb

from services.sim.scene import Scene

# A cylinder's axis is its local z; this turns it onto the world's y, along the step edge.
ALONG_Y = pb.getQuaternionFromEuler([math.pi / 2, 0.0, 0.0])


# Bullet stops its solver once the residual falls below 1e-7 (its default); a sliding wheel's friction
# then stays 15-30 % under its limit at slips below 0.3 and the contact realises another curve than
# the model's. Solved to 1e-12 the drawbar rig matches the model within 3 % (docs/vehicle.md).
SOLVER_RESIDUAL = 1e-12


def configure_engine(client: int, physics_hz: int, gravity: float = -9.81) -> None:
    """The engine settings every holostep world uses: the vehicle's and the drawbar rig's."""
    pb.setGravity(0.0, 0.0, gravity, physicsClientId=client)
    pb.setTimeStep(1.0 / physics_hz, physicsClientId=client)
    # cone friction off: with it, sideways sliding on the omni wheel's axle ate the traction
    pb.setPhysicsEngineParameter(
        enableConeFriction=0,
        deterministicOverlappingPairs=1,
        solverResidualThreshold=SOLVER_RESIDUAL,
        physicsClientId=client,
    )


def _static(client: int, shape: int, position, friction: float, orientation=(0.0, 0.0, 0.0, 1.0)) -> int:
    body = pb.createMultiBody(0.0, shape, basePosition=position, baseOrientation=orientation, physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
    return body


def _box(client: int, lo: list[float], hi: list[float], friction: float) -> int:
    half = [(b - a) / 2 for a, b in zip(lo, hi, strict=True)]
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    return _static(client, shape, [(a + b) / 2 for a, b in zip(lo, hi, strict=True)], friction)


def build_scene(scene: Scene, client: int) -> dict[str, int]:
    """Create floor (and step) in `client`; returns body ids by name. Friction on the world side is
    the multiplier itself, since Bullet multiplies the two bodies' coefficients.

    The step's top edge is rounded to `edge_radius`: a box below the round, a box behind it and a
    cylinder for the round itself, which carries the edge's own friction.
    """
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    ids = {"floor": _static(client, plane, [0.0, 0.0, 0.0], scene.floor_friction)}
    box = scene.step_box()
    if box is None:
        return ids
    (cx, cy, cz), (hx, hy, hz) = box
    sign, r = scene.sign, scene.edge_radius
    face, far, h = cx - sign * hx, cx + sign * hx, 2 * hz

    def span(a: float, b: float) -> tuple[float, float]:
        return min(a, b), max(a, b)

    x0, x1 = span(face, far)
    ids["step"] = _box(client, [x0, cy - hy, 0.0], [x1, cy + hy, h - r], scene.step_friction)
    if r > 0.0:
        x0, x1 = span(face + sign * r, far)
        ids["step_top"] = _box(client, [x0, cy - hy, h - r], [x1, cy + hy, h], scene.step_friction)
        edge = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=2 * hy, physicsClientId=client)
        ids["step_edge"] = _static(client, edge, [face + sign * r, cy, h - r], scene.edge_friction, ALONG_Y)
    return ids
