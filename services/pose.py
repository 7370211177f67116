"""Pose arithmetic more than one service needs (the supervisor's line, the recorder's body frame)."""

from __future__ import annotations

import math
from collections.abc import Sequence


def yaw(quaternion: Sequence[float]) -> float:
    """Heading (rad) of an x, y, z, w quaternion: the z angle of its z-y-x Euler decomposition."""
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def line_offset(origin: Sequence[float], heading: float, x: float, y: float) -> float:
    """Metres left of the line through origin (x, y) along heading."""
    return -math.sin(heading) * (x - origin[0]) + math.cos(heading) * (y - origin[1])
