"""The plant interface: whatever owns the wheels (the pybullet sim or the hardware bridge).

Modelled on ros2_control's hardware components so that swapping the sim for real
drives changes one service and nothing else: the plant service wraps any `Plant`
and publishes the same keys either way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol


@dataclass(frozen=True)
class WheelSample:
    """One wheel at one control tick. Positive omega drives the body along the wheel's drive direction."""

    angle: float  # rad, wheel joint angle
    omega: float  # rad/s, measured rotation speed
    load: float  # N m, torque actually applied after limits


@dataclass(frozen=True)
class BodySample:
    """Configuration and ground truth; `truth` fields are None on hardware, which cannot know them."""

    link_angles: list[float] | None  # rad, passive link angles in vehicle-file order; None if unknown
    pitch: float  # rad
    roll: float  # rad
    pose: list[float] | None = None  # world x, y, z (m), qx, qy, qz, qw
    twist: list[float] | None = None  # world vx, vy, vz (m/s), wx, wy, wz (rad/s)
    link_poses: list[list[float]] | None = None  # per multibody link: x, y, z, qx, qy, qz, qw
    contact_forces: list[float] | None = None  # N, per wheel, normal force summed over contacts
    slip_ratio: list[float] | None = None  # per wheel, the paper's eq. (6) from ground truth


@dataclass(frozen=True)
class PlantSample:
    t: float  # s, plant time
    wheels: list[WheelSample]
    body: BodySample
    faults: list[str] = field(default_factory=list)  # plant-detected faults since the last read
    stopped: bool = False  # the plant has stopped every wheel itself (e.g. a drive lost): the run cannot go on


class Plant(Protocol):
    """configure -> activate -> (read, write)* -> deactivate."""

    def configure(self) -> None: ...

    def activate(self) -> None: ...

    def read(self) -> PlantSample: ...

    def write(self, torques: Sequence[float]) -> None:
        """Apply one torque per wheel (N m). A lockstep sim advances one control period here."""
        ...

    def deactivate(self) -> None: ...

    # Optional: `estop(reason)`, the plant's own emergency stop (a hardware bridge quick-stops its
    # drives); PlantNode calls it on the e-stop key and sends zero torque from then on either way.
