"""The world a sim run happens in: flat floor, or a step ahead of or behind the vehicle.

The vehicle always starts at the origin facing +x; a `backward` step sits behind it (at -x) so the
same vehicle file climbs it reversing, as in the paper's "forward or backward" claim.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
import pybullet as pb
from pydantic import BaseModel, ConfigDict, Field

STEP_WIDTH = 4.0  # m, across the path: far wider than the vehicle and any yaw drift
STEP_DEPTH = 3.0  # m, along the path: the whole vehicle fits on top


class StartPerturbation(BaseModel):
    """Random start offsets: outcomes near the climbing limit are chaotic, so judge by several seeds."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    seed: int = 0
    position_sigma: Annotated[float, Field(ge=0)] = 0.0  # m, x and y
    yaw_sigma: Annotated[float, Field(ge=0)] = 0.0  # rad


class Scene(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["flat", "step"] = "flat"
    step_height: Annotated[float, Field(gt=0, le=0.5)] = 0.125  # m
    step_distance: Annotated[float, Field(gt=0)] = 0.6  # m, body origin at start -> step face
    direction: Literal["forward", "backward"] = "forward"
    floor_friction: Annotated[float, Field(gt=0)] = 1.0  # multiplies the wheel's curve value
    step_friction: Annotated[float, Field(gt=0)] = 1.0
    start: StartPerturbation = StartPerturbation()

    def start_offset(self, seed: int | None = None) -> tuple[float, float, float]:
        """(dx, dy, yaw) drawn from the perturbation; `seed` overrides the scene's."""
        s = self.start
        if s.position_sigma == 0.0 and s.yaw_sigma == 0.0:
            return 0.0, 0.0, 0.0
        rng = np.random.default_rng(s.seed if seed is None else seed)
        dx, dy = rng.normal(0.0, s.position_sigma, 2) if s.position_sigma > 0 else (0.0, 0.0)
        yaw = rng.normal(0.0, s.yaw_sigma) if s.yaw_sigma > 0 else 0.0
        return float(dx), float(dy), float(yaw)

    @property
    def sign(self) -> float:
        """+1 when travel toward the step is +x, -1 when it is -x."""
        return 1.0 if self.direction == "forward" else -1.0


def build_scene(scene: Scene, client: int) -> dict[str, int]:
    """Create floor (and step) in `client`; returns body ids by name. Friction on the world side is
    the multiplier itself, since Bullet multiplies the two bodies' coefficients."""
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    floor = pb.createMultiBody(0.0, plane, physicsClientId=client)
    pb.changeDynamics(floor, -1, lateralFriction=scene.floor_friction, physicsClientId=client)
    ids = {"floor": floor}
    if scene.kind == "step":
        half = [STEP_DEPTH / 2, STEP_WIDTH / 2, scene.step_height / 2]
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        cx = scene.sign * (scene.step_distance + STEP_DEPTH / 2)
        step = pb.createMultiBody(0.0, box, basePosition=[cx, 0.0, scene.step_height / 2], physicsClientId=client)
        pb.changeDynamics(step, -1, lateralFriction=scene.step_friction, physicsClientId=client)
        ids["step"] = step
    return ids
