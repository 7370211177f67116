"""The bridge's settings, apart from its service: the bridge's plant, its service and the emulated
drives (which must sit on its bus) all read them, and none of them need the others for it."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from stack.node import MaxAgePeriods


class LinkEncoder(BaseModel):
    """A CiA 406 encoder on a passive link's pivot; position 0x6004 comes by TPDO1 on SYNC."""

    model_config = ConfigDict(extra="forbid")
    node_id: int = Field(ge=1, le=127)
    increments_per_rev: int | None = Field(None, gt=0, description="default: read 0x6001 from the encoder")
    zero: int = Field(0, description="0x6004 reading at link angle 0 (increments)")
    polarity: Literal[1, -1] = Field(1, description="-1 if the encoder counts against the link's positive angle")


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    interface: str = Field("socketcan", description="python-can interface; udp_multicast: the loopback software bus")
    channel: str = Field("can0", description="socketcan device, or the multicast group of the software bus")
    bitrate: int | None = Field(None, gt=0, description="bit/s, for interfaces that set it (socketcan: ip link)")
    node_ids: list[int] | None = Field(None, description="drive node ID per wheel, vehicle-file order; default 1..n")
    mode_of_operation: Literal["cyclic_synchronous_torque", "profile_torque"] = Field(
        "cyclic_synchronous_torque", description="0x6060: 10 (cyclic synchronous torque) or 4 (profile torque)"
    )
    gear_ratio: float = Field(20.0, gt=0, description="motor revolutions per wheel revolution")
    polarity: list[Literal[1, -1]] | None = Field(None, description="per wheel; -1 for a drive mounted mirror-wise")
    heartbeat_ms: int = Field(50, ge=10, le=10000, description="0x1017 written to every drive")
    heartbeat_misses: float = Field(
        3.0, ge=1.5, description="silence of this many heartbeat periods is a fault, on either side"
    )
    master_id: int = Field(127, ge=1, le=127, description="the node ID of the bridge's own heartbeat (0x700 + ID)")
    pdo_misses: int = Field(10, ge=2, description="consecutive SYNCs without a drive's TPDOs that make a fault")
    rpdo_deadline_periods: float = Field(
        20.0,
        ge=2,
        description="RPDO1's deadline in each drive (0x1400.5), control periods: no command within it "
        "quick-stops the drive on its own (100 ms at 200 Hz, inside 3 heartbeat periods; a control loop "
        "stalled that long stops the wheels, as it should)",
    )
    tpdo_wait: float = Field(0.5, ge=0, lt=1, description="control periods read() waits for this SYNC's TPDOs")
    max_age_periods: MaxAgePeriods = 3.0  # the wheels' commands
    boot_timeout_s: float = Field(15.0, gt=0, description="how long configure waits for every drive to answer SDO")
    enable_timeout_s: float = Field(2.0, gt=0, description="activate: time for every drive to OPERATION ENABLED")
    sdo_timeout_s: float = Field(0.5, gt=0, description="one SDO request's answer time")
    reset_faults: bool = Field(False, description="activate resets drives found in FAULT (an explicit operator choice)")
    link_encoders: list[LinkEncoder] | None = Field(None, description="one per vehicle link, in vehicle-file order")


def node_ids(s: Settings, n_wheels: int) -> list[int]:
    """Wheel i (0-based) is node i + 1 unless the compose file says otherwise."""
    return list(s.node_ids) if s.node_ids is not None else [i + 1 for i in range(n_wheels)]
