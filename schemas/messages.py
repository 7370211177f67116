"""One pydantic model per message type of the architecture. Units are SI (m, s, rad, N m)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from schemas.base import Message, Ticked

Vec = list[float]


class WheelStates(Ticked):
    """Every wheel's sample of a tick in one message. The plant puts once per tick, not once per
    wheel: in a lockstep run CPU per put and per delivery is what sets the rate."""

    TYPE = "WheelStates"
    VERSION = 1
    t: float = Field(ge=0, description="plant time, s")
    angle: Vec = Field(description="per wheel, in vehicle-file order: wheel joint angle, rad")
    omega: Vec = Field(
        description="per wheel: measured rotation speed, rad/s; positive drives along the drive direction"
    )
    load: Vec = Field(description="per wheel: torque actually applied after the motor's limits, N m")

    @model_validator(mode="after")
    def _one_per_wheel(self) -> WheelStates:
        if not len(self.angle) == len(self.omega) == len(self.load):
            raise ValueError("angle, omega and load need one entry per wheel each")
        return self


class WheelReferences(Ticked):
    """Every wheel's reference of a tick in one message, for the same reason as WheelStates."""

    TYPE = "WheelReferences"
    VERSION = 1
    v_ref: Vec = Field(description="per wheel, in vehicle-file order: rim speed reference, m/s")
    torque_off: bool = Field(
        False,
        description="the supervisor's safe stop: torque off, not braking to v_ref (it rides on the "
        "references so that a drive needs no extra delivery per tick to hear it)",
    )


class WheelCommand(Ticked):
    """The drive's torque for its wheel and, in the same message, what its loop saw: the plant
    and the estimator read one delivery per agent per tick instead of a command and a report."""

    TYPE = "WheelCommand"
    VERSION = 2
    wheel: int = Field(ge=0, description="wheel index")
    torque: float = Field(description="torque command sent to the motor, c * tau, N m")
    v_ref: float = Field(description="rim speed reference the loop used, m/s")
    v: float = Field(description="measured rim speed r*omega, m/s")
    tau: float = Field(description="velocity loop output before slip scaling (the paper's load tau_i), N m")


class SlipEstimate(Ticked):
    TYPE = "SlipEstimate"
    VERSION = 1
    method: str = Field(description="estimator method that produced it")
    e: Vec = Field(description="per-wheel speed error e_i (sign per the estimator's setting), m/s")
    cond1: list[bool] = Field(description="per wheel: speed condition (2) holds")
    cond2: list[bool] = Field(description="per wheel: load condition (3) holds too, i.e. judged slipping")
    c_i: Vec = Field(description="per-wheel factor, eq. (4), dimensionless")
    c: float = Field(ge=0, le=1, description="factor applied to every wheel, eq. (5), dimensionless")
    scale: Vec | None = Field(None, description="per-wheel output factors of methods that scale wheels apart")


class BodyState(Ticked):
    TYPE = "BodyState"
    VERSION = 1
    t: float = Field(ge=0, description="plant time, s")
    link_angles: Vec | None = Field(description="passive link angles in vehicle-file order, rad; null: unknown")
    pitch: float = Field(description="body pitch, rad")
    roll: float = Field(description="body roll, rad")
    pose: Vec | None = Field(None, description="ground truth x, y, z (m), qx, qy, qz, qw")
    twist: Vec | None = Field(None, description="ground truth vx, vy, vz (m/s), wx, wy, wz (rad/s), world frame")
    link_poses: list[Vec] | None = Field(None, description="ground truth pose of every multibody link")
    link_names: list[str] | None = Field(None, description="names for link_poses; sent on tick 0 only")
    contact_forces: Vec | None = Field(None, description="per-wheel contact normal force, N")
    slip_ratio: Vec | None = Field(None, description="per-wheel true slip ratio, the paper's eq. (6)")


class BodyCommand(Message):
    TYPE = "BodyCommand"
    VERSION = 1
    vx: float = Field(description="body forward speed, m/s")
    vy: float = Field(description="body lateral speed, m/s")
    wz: float = Field(description="body yaw rate, rad/s")


class SupervisorStatus(Ticked):
    TYPE = "SupervisorStatus"
    VERSION = 1
    t: float = Field(ge=0, description="plant time, s")
    phase: Literal["waiting", "driving", "stopping", "done", "fault"]
    distance: float = Field(description="distance travelled along the mission direction, m")
    fault: str | None = Field(None, description="why the supervisor stopped the vehicle")


class Event(Message):
    TYPE = "Event"
    VERSION = 1
    source: str = Field(description="node id that emitted it")
    kind: str = Field(description="dotted event kind, e.g. fault.timeout, input.rejected, run.finished")
    level: Literal["debug", "info", "warning", "error", "critical"] = "info"
    text: str = ""
    wall_time: float = Field(description="emitter's wall clock, s since the epoch")
    tick: int | None = Field(None, ge=0, lt=2**63, description="tick it refers to, if any")
    data: dict[str, Any] = Field(default_factory=dict)


class EStop(Message):
    TYPE = "EStop"
    VERSION = 1
    source: str = Field(description="who pressed it")
    reason: str = ""


class Resume(Message):
    """The operator's go-ahead after a recoverable safe stop (a lost node that came back)."""

    TYPE = "Resume"
    VERSION = 1
    source: str = Field(description="who resumed")
    reason: str = ""


class RunInfo(Message):
    TYPE = "RunInfo"
    VERSION = 1
    run: str = Field(description="run name")
    robot: str = Field(description="robot name: the namespace holostep/<robot>")
    mode: Literal["lockstep", "realtime"]
    seed: int
    control_hz: float = Field(gt=0, description="control rate, Hz")
    nodes: list[str] = Field(description="node ids of the run")


class TelemetryBatch(Message):
    """Several ticks of one node's outputs in one delivery to the recorder, which would otherwise
    take every per-tick message a second time (CPU per delivery is what limits a lockstep run)."""

    TYPE = "TelemetryBatch"
    VERSION = 1
    source: str = Field(description="node id that published the entries")
    entries: list[tuple[str, int, float, str, dict[str, Any]]] = Field(
        description="(key relative to the namespace, per-key sequence number, wall time of its put in s since "
        "the epoch, 'Type/version', message), in publishing order"
    )


ALL_TYPES: tuple[type[Message], ...] = (
    WheelStates,
    WheelReferences,
    WheelCommand,
    SlipEstimate,
    BodyState,
    BodyCommand,
    SupervisorStatus,
    Event,
    EStop,
    Resume,
    RunInfo,
    TelemetryBatch,
)
