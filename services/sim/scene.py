"""The world a sim run happens in: flat floor, or a step ahead of or behind the vehicle.

Pure (no pybullet), so validating a compose file does not load the physics engine;
services.sim.world builds it.

The vehicle always starts at the origin facing +x; a `backward` step sits behind it (at -x) so the
same vehicle file climbs it reversing, as in the paper's "forward or backward" claim.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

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
    step_friction: Annotated[float, Field(gt=0)] = 1.0  # the face and the top
    edge_friction: Annotated[float, Field(gt=0)] = 1.0  # the rounded edge between them
    edge_radius: Annotated[float, Field(ge=0, le=0.05)] = 0.005  # m: a cast concrete step's arris
    start: StartPerturbation = StartPerturbation()

    @model_validator(mode="after")
    def _edge_fits(self) -> Scene:
        if self.kind == "step" and self.edge_radius >= self.step_height:
            raise ValueError(f"edge_radius ({self.edge_radius:g} m) must be below step_height ({self.step_height:g} m)")
        return self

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

    def step_box(self) -> tuple[list[float], list[float]] | None:
        """(centre, half extents) of the step in the world, or None on flat floor; the sim builds it
        and the recorder draws it from this one place."""
        if self.kind != "step":
            return None
        half = [STEP_DEPTH / 2, STEP_WIDTH / 2, self.step_height / 2]
        centre = [self.sign * (self.step_distance + STEP_DEPTH / 2), 0.0, self.step_height / 2]
        return centre, half
