"""Hold the straight line a mission starts on: heading and cross-track feedback onto the body twist.

Driven open loop, a vehicle whose wheels slip on one side at the step yaws, turns along the edge
and never climbs, so a climb's outcome measures heading stability instead of traction
(docs/kinematics.md, Holding the line). A holonomic base corrects both errors directly: yaw rate
against the heading error, lateral speed against the offset from the line; proportional gains
suffice for a slow drift.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field

from services.pose import line_offset, yaw


class TrackSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    heading_gain: float = Field(2.0, ge=0.0, description="rad/s of yaw rate per rad of heading error")
    lateral_gain: float = Field(1.0, ge=0.0, description="m/s of lateral speed per m off the line")
    max_yaw_rate: float = Field(0.5, gt=0.0, description="rad/s; the correction's bound")
    max_lateral_speed: float = Field(0.15, gt=0.0, description="m/s; the correction's bound")


@dataclass(frozen=True)
class Line:
    """Where the mission started: a point and the heading the line follows (rad)."""

    x: float
    y: float
    heading: float


def line_from(pose: Sequence[float]) -> Line:
    return Line(float(pose[0]), float(pose[1]), yaw(pose[3:7]))


def correction(line: Line, pose: Sequence[float], s: TrackSettings) -> tuple[float, float, float]:
    """(dvx, dvy, dwz) in the body frame to add to the mission's twist, each bounded."""
    psi = yaw(pose[3:7])
    heading_error = math.remainder(psi - line.heading, math.tau)
    offset = line_offset((line.x, line.y), line.heading, pose[0], pose[1])
    lateral = _clip(-s.lateral_gain * offset, s.max_lateral_speed)
    # the correction points along the line's normal; the body's axes are turned by psi from the world's
    nx, ny = -math.sin(line.heading) * lateral, math.cos(line.heading) * lateral
    dvx = math.cos(psi) * nx + math.sin(psi) * ny
    dvy = -math.sin(psi) * nx + math.cos(psi) * ny
    return dvx, dvy, _clip(-s.heading_gain * heading_error, s.max_yaw_rate)


def _clip(x: float, bound: float) -> float:
    return min(bound, max(-bound, x))
