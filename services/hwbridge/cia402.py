"""CiA 402 (drives and motion control) as pure functions: states, controlwords, units.

Both sides of the bus use this module: the bridge decodes statuswords and picks the
controlword that moves a drive towards OPERATION ENABLED; the emulator runs the device
side of the same state machine. Keeping it pure lets the tests walk every transition
without a bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

# Object indices (CiA 402 / CiA 301) the bridge uses, named once.
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
MODE_OF_OPERATION = 0x6060
MODE_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
VELOCITY_ACTUAL = 0x606C
TARGET_TORQUE = 0x6071
MAX_TORQUE = 0x6072
RATED_TORQUE = 0x6076
TORQUE_ACTUAL = 0x6077
ENCODER_RESOLUTION = 0x608F
ERROR_CODE = 0x603F
HEARTBEAT_TIME = 0x1017

MODE_PROFILE_TORQUE = 4
MODE_CYCLIC_SYNC_TORQUE = 10


class State(Enum):
    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


# Statusword (mask, value) per state, CiA 402 table "state coding".
_STATUS_CODING: list[tuple[int, int, State]] = [
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
]

# The statusword a device reports in each state (bit 4 voltage enabled, bit 9 remote).
STATUSWORD_OF: dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0240,
    State.READY_TO_SWITCH_ON: 0x0231,
    State.SWITCHED_ON: 0x0233,
    State.OPERATION_ENABLED: 0x0237,
    State.QUICK_STOP_ACTIVE: 0x0217,
    State.FAULT_REACTION_ACTIVE: 0x021F,
    State.FAULT: 0x0218,
}

# Controlword commands (bits 0-3 and 7).
SHUTDOWN = 0x0006
SWITCH_ON = 0x0007
ENABLE_OPERATION = 0x000F
DISABLE_VOLTAGE = 0x0000
QUICK_STOP = 0x0002
DISABLE_OPERATION = 0x0007
FAULT_RESET = 0x0080


def decode_status(statusword: int) -> State:
    for mask, value, state in _STATUS_CODING:
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} codes no CiA 402 state")


def towards_enabled(state: State) -> int:
    """The controlword that takes a drive one transition closer to OPERATION ENABLED.

    FAULT gets DISABLE VOLTAGE, never FAULT RESET: a faulted drive is re-enabled only
    after an explicit reset (`fault_reset_sequence`), so a fault cannot clear itself.
    A quick-stopped drive goes the long way round (via SWITCH ON DISABLED) rather than
    by transition 16, which not every drive implements.
    """
    return {
        State.SWITCH_ON_DISABLED: SHUTDOWN,
        State.READY_TO_SWITCH_ON: SWITCH_ON,
        State.SWITCHED_ON: ENABLE_OPERATION,
        State.OPERATION_ENABLED: ENABLE_OPERATION,
    }.get(state, DISABLE_VOLTAGE)


def device_transition(state: State, controlword: int, quick_stop_done: bool = False) -> State:
    """The device side: the state after `controlword` (CiA 402 transitions 2-12, 15, 16).

    FAULT REACTION ACTIVE -> FAULT (14) and the entry into it (13) are the device's own
    doing, not a controlword's; `quick_stop_done` is the end of the quick-stop ramp,
    which with quick stop option code 2 leads to SWITCH ON DISABLED.
    """
    cw = controlword
    fault_reset = bool(cw & 0x80)
    disable_voltage = cw & 0x02 == 0
    quick_stop = cw & 0x06 == 0x02
    shutdown = cw & 0x07 == 0x06
    switch_on = cw & 0x0F == 0x07
    enable = cw & 0x0F == 0x0F
    if state is State.FAULT:
        return State.SWITCH_ON_DISABLED if fault_reset else state
    if state in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON):
        return state
    if state is State.SWITCH_ON_DISABLED:
        return State.READY_TO_SWITCH_ON if shutdown and not fault_reset else state
    if disable_voltage or (quick_stop and state is not State.OPERATION_ENABLED):
        if state is State.QUICK_STOP_ACTIVE and not disable_voltage:
            return State.SWITCH_ON_DISABLED if quick_stop_done else state
        return State.SWITCH_ON_DISABLED  # 7, 9, 10, 12
    if state is State.OPERATION_ENABLED:
        if quick_stop:
            return State.QUICK_STOP_ACTIVE  # 11
        if shutdown:
            return State.READY_TO_SWITCH_ON  # 8
        return State.SWITCHED_ON if switch_on else state  # 5
    if state is State.QUICK_STOP_ACTIVE:
        if quick_stop_done:
            return State.SWITCH_ON_DISABLED
        return State.OPERATION_ENABLED if enable else state  # 16
    if state is State.READY_TO_SWITCH_ON:
        return State.SWITCHED_ON if switch_on or enable else state  # 3 (enable implies switch on)
    if state is State.SWITCHED_ON:
        if shutdown:
            return State.READY_TO_SWITCH_ON  # 6
        return State.OPERATION_ENABLED if enable else state  # 4
    return state


@dataclass(frozen=True)
class Scaling:
    """Drive units <-> wheel SI units for one wheel.

    Position 0x6064 and velocity 0x606C are in encoder increments (per second), the
    encoder on the motor shaft: 0x608F gives increments per motor revolution and the
    gearbox `gear_ratio` motor revolutions per wheel revolution. Torques 0x6071/0x6077
    are per mille of the motor's rated torque 0x6076 (mN m); the wheel sees it times the
    gear ratio (losses are the drive agent's business, as in the sim). `polarity` -1
    flips a drive mounted mirror-wise so that positive is always the wheel's drive
    direction.
    """

    increments_per_motor_rev: float
    gear_ratio: float
    rated_torque_nm: float  # motor side
    polarity: int = 1

    @property
    def increments_per_rad(self) -> float:
        return self.increments_per_motor_rev * self.gear_ratio / (2.0 * math.pi)

    def angle(self, increments: int) -> float:
        return self.polarity * increments / self.increments_per_rad

    def omega(self, increments_per_s: int) -> float:
        return self.polarity * increments_per_s / self.increments_per_rad

    def load(self, per_mille: int) -> float:
        return self.polarity * per_mille / 1000.0 * self.rated_torque_nm * self.gear_ratio

    def per_mille(self, wheel_torque: float) -> int:
        """Target torque 0x6071 for a wheel torque (N m), rounded and held to INTEGER16."""
        raw = round(self.polarity * wheel_torque / (self.rated_torque_nm * self.gear_ratio) * 1000.0)
        return max(-32768, min(32767, raw))


def unwrap32(previous: int, raw: int) -> int:
    """Extend a wrapping INTEGER32 reading so a wheel's angle stays continuous past 2^31 increments."""
    delta = (raw - previous + 2**31) % 2**32 - 2**31
    return previous + delta
