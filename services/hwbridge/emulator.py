"""Emulated CiA 402 wheel drives: CANopen slaves for tests and demos without hardware.

python-canopen ships no drive emulator, and its LocalNode keeps its PDO objects apart
from its object dictionary: what a master writes by SDO into 0x1400/0x1600/0x1800/0x1A00
never reaches `LocalNode.rpdo`/`tpdo`. So each `EmulatedDrive` is a LocalNode (SDO
server, NMT slave, heartbeat producer, EMCY producer, from `drive.eds`) plus what a
real drive's firmware adds: it reads the PDO configuration the master wrote from its
own object dictionary on entering OPERATIONAL, decodes RPDOs and encodes TPDOs from
it, serves the process values (statusword, actual values) by SDO from the same model
the PDOs carry, and runs the CiA 402 state machine and a motor-and-wheel model one
step per SYNC. Nothing in the bridge knows it talks to this rather than a real drive.

One process hosts every drive of the bus (one socket instead of seven, on a machine
with two cores); `inject` schedules a fault for the tests: `silent` (heartbeat, PDOs
and SDO stop, as a drive whose power is cut), `cut` (the drive hears and sends nothing but
runs on, its own watchdogs included, as behind a cut bus cable), `reset` (an NMT reset:
boot-up, then pre-operational and disabled, as after a brown-out) or `emcy` (an EMCY frame
with the code, then FAULT, as an over-current trip).
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import canopen
import pydantic
from canopen.sdo import SdoAbortedError
from pydantic import BaseModel, ConfigDict, Field

from services.hwbridge import cia402
from services.hwbridge.bus import open_bus
from services.hwbridge.cia402 import State
from services.hwbridge.settings import Settings as BridgeSettings
from services.hwbridge.settings import node_ids
from services.vehicle import load_vehicle
from stack.node import Node, NodeContext

EDS = Path(__file__).with_name("drive.eds")
SYNC_ID = 0x80
PDO_COMMS = (0x1400, 0x1401, 0x1800, 0x1801)  # the PDOs drive.eds has
NO_RTR = 0x40000000  # CiA 301 PDO COB-ID bit 30
VALUE_RANGE_EXCEEDED = 0x06090030
OBJECT_MISSING = 0x06020000
WATCH_OBJECTS = {(0x1016, 1), (0x6007, 0)}  # what `watch: false` leaves out
RPDO_DEADLINE = (0x1400, 5)  # CiA 301 event timer of RPDO1: its deadline; what `rpdo_deadline: false` leaves out
SUB_MISSING = 0x06090011
EMCY_RPDO_TIMEOUT = 0x8250  # CiA 301 error code: RPDO timeout
WATCHDOG_S = 0.005  # the drive's own clock for its watchdogs, which must run without the master's SYNC
EMCY_HEARTBEAT = 0x8130  # CiA 301 error code: life guard or heartbeat error
MAX_STEP_S = 0.05  # a late SYNC advances the model at most this much: a stall is not a teleport
STOPPED_OMEGA = 0.05  # rad/s below which a quick stop has stopped the wheel
EventSink = Callable[..., None]


class Injection(BaseModel):
    model_config = ConfigDict(extra="forbid")
    node_id: int = Field(ge=1, le=127)
    at_s: float = Field(ge=0, description="s after the drive entered `after`")
    after: Literal["enabled", "operational"] = Field(
        "enabled",
        description="enabled: OPERATION ENABLED, mid-run; operational: NMT OPERATIONAL, while the bridge "
        "supervises the start-up with the drives still disabled",
    )
    kind: Literal["silent", "cut", "reset", "emcy"]
    code: int = Field(0x2310, ge=1, le=0xFFFF, description="EMCY error code (emcy); default: continuous over-current")


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bridge: str = Field("hwbridge", description="the bridge these drives answer: its bus and node IDs are theirs")
    interface: str = Field("udp_multicast", description="python-can interface, as the bridge's")
    channel: str = Field("239.74.163.2", description="the bus, as the bridge's channel")
    node_ids: list[int] = Field([1, 2, 3, 4, 5, 6, 7], description="the drives' CANopen node IDs, as the bridge's")
    rated_torque_mnm: int = Field(150, gt=0, description="0x6076, motor side, mN m")
    max_torque_permille: int = Field(1200, gt=0, le=32767, description="0x6072: torque limit, per mille of rated")
    encoder_increments: int = Field(4096, gt=0, description="0x608F.1, per motor revolution")
    gear_ratio: float = Field(20.0, gt=0, description="motor revolutions per wheel revolution")
    inertia: float = Field(
        0.0033,
        gt=0,
        description="kg m^2 at the wheel: the free wheel, wheel and rotor (services.vehicle.wheel_inertia); "
        "on the ground a seventh of the body adds to it (loaded: 0.017)",
    )
    damping: float = Field(0.05, ge=0, description="N m s/rad at the wheel: rolling and bearing losses")
    friction: float = Field(0.05, ge=0, description="N m at the wheel: Coulomb friction")
    supported_modes: list[int] = Field(
        [cia402.MODE_CYCLIC_SYNC_TORQUE, cia402.MODE_PROFILE_TORQUE],
        description="0x6060 values the drives switch to; another is stored but 0x6061 keeps the old mode "
        "and the motor gets no torque, as a drive without that mode does",
    )
    rtr: bool = Field(
        True,
        description="false: PDO COB-IDs carry bit 30 (no RTR) and one written without it "
        "is refused with abort 0x06090030, as on a drive without remote requests",
    )
    watch: bool = Field(
        True,
        description="the drives watch their master (heartbeat consumer 0x1016, abort connection option 0x6007); "
        "false: those objects are absent, as on a drive without them",
    )
    rpdo_deadline: bool = Field(
        True,
        description="the drives monitor RPDO1's deadline (event timer 0x1400.5): none within it takes the "
        "abort connection action; false: sub-index 5 is absent",
    )
    inject: list[Injection] = Field(default_factory=list)


@dataclass
class Pdo:
    """One PDO as configured by the master: COB-ID, transmission type, mapped (index, subindex, bits)."""

    cob_id: int
    transmission: int
    entries: list[tuple[int, int, int]]
    syncs: int = 0


@dataclass
class Motor:
    """The wheel as one rigid inertia with viscous and Coulomb friction, driven at its shaft."""

    inertia: float
    damping: float
    friction: float
    angle: float = 0.0  # rad, wheel
    omega: float = 0.0  # rad/s, wheel

    def step(self, torque: float, dt: float, brake: bool = False) -> None:
        """`brake`: the torque only opposes the motion and stops the wheel, never reverses it."""
        drag = self.damping * self.omega + math.copysign(self.friction, self.omega) * (self.omega != 0.0)
        if self.omega == 0.0 and (brake or abs(torque) <= self.friction):
            return  # stiction or the brake holds
        new = self.omega + (torque - drag) * dt / self.inertia
        if self.omega != 0.0 and new * self.omega < 0.0 and (brake or abs(torque) <= self.friction):
            new = 0.0  # friction or a brake stops the wheel, it does not reverse it
        self.angle += 0.5 * (self.omega + new) * dt
        self.omega = new


@dataclass
class EmulatedDrive:
    node: canopen.LocalNode
    s: Settings
    emit: EventSink
    motor: Motor
    state: State = State.SWITCH_ON_DISABLED
    controlword: int = 0
    target: int = 0  # per mille
    applied: int = 0  # per mille, what the motor got this period
    mode: int = 0  # what 0x6060 holds
    active_mode: int = 0  # what the drive runs and 0x6061 shows
    error_code: int = 0
    rpdos: list[Pdo] = field(default_factory=list)
    tpdos: list[Pdo] = field(default_factory=list)
    pending: dict[tuple[int, int], int] = field(default_factory=dict)
    operational_at: float | None = None
    enabled_at: float | None = None  # first OPERATION ENABLED since NMT OPERATIONAL
    last_sync: float | None = None
    silent: bool = False
    cut: bool = False  # behind a cut cable: deaf and mute on the bus, its own clock still running
    injections: list[Injection] = field(default_factory=list)
    master_heard: float | None = None  # the consumed heartbeat's last arrival; monitoring starts with the first
    rpdo_heard: float | None = None  # RPDO1's last arrival; its deadline is monitored from the first
    aborted: bool = False  # the connection to the master was lost and 0x6007's action taken

    @property
    def increments_per_rad(self) -> float:
        return self.s.encoder_increments * self.s.gear_ratio / (2.0 * math.pi)

    # ---- the object dictionary as the model's window ------------------------------------------
    def value(self, index: int, subindex: int = 0) -> int | None:
        """Process values straight from the model, for SDO reads and TPDOs alike: one source of truth."""
        k = self.increments_per_rad
        return {
            cia402.STATUSWORD: cia402.STATUSWORD_OF[self.state],
            cia402.CONTROLWORD: self.controlword,
            cia402.TARGET_TORQUE: self.target,
            cia402.MODE_OF_OPERATION: self.mode,
            cia402.MODE_DISPLAY: self.active_mode,
            cia402.POSITION_ACTUAL: _int32(round(self.motor.angle * k)),
            cia402.VELOCITY_ACTUAL: _int32(round(self.motor.omega * k)),
            cia402.TORQUE_ACTUAL: self.applied,
            cia402.ERROR_CODE: self.error_code,
        }.get(index)

    def on_sdo_read(self, index: int, subindex: int, od: Any) -> int | None:
        if not self.s.watch and (index, subindex) in WATCH_OBJECTS:
            raise SdoAbortedError(OBJECT_MISSING)
        if not self.s.rpdo_deadline and (index, subindex) == RPDO_DEADLINE:
            raise SdoAbortedError(SUB_MISSING)
        return None if self.silent else self.value(index, subindex)

    def on_sdo_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        if not self.s.watch and (index, subindex) in WATCH_OBJECTS:
            raise SdoAbortedError(OBJECT_MISSING)
        if not self.s.rpdo_deadline and (index, subindex) == RPDO_DEADLINE:
            raise SdoAbortedError(SUB_MISSING)
        self.write(index, subindex, od.decode_raw(data))
        if (index, subindex) == (0x1016, 1) and (master := od.decode_raw(data) >> 16 & 0x7F):
            self.node.network.subscribe(0x700 + master, self.on_master_heartbeat)

    def on_master_heartbeat(self, _can_id: int, _data: bytes, _ts: float) -> None:
        if not self.cut:
            self.master_heard = time.monotonic()

    def write(self, index: int, subindex: int, value: int) -> None:
        if index == cia402.CONTROLWORD:
            self.controlword = value
        elif index == cia402.TARGET_TORQUE:
            self.target = value
        elif index == cia402.MODE_OF_OPERATION:
            self.mode = value
            if value in self.s.supported_modes:
                self.active_mode = value
        elif not self.s.rtr and index in PDO_COMMS and subindex == 1 and not value & NO_RTR:
            raise SdoAbortedError(VALUE_RANGE_EXCEEDED)

    # ---- PDOs from the dictionary the master wrote ----------------------------------------------
    def load_pdos(self) -> None:
        self.rpdos = [p for p in (self._pdo(0x1400 + n, 0x1600 + n) for n in range(2)) if p is not None]
        self.tpdos = [p for p in (self._pdo(0x1800 + n, 0x1A00 + n) for n in range(2)) if p is not None]

    def _pdo(self, comm: int, mapping: int) -> Pdo | None:
        cob_id = self._stored(comm, 1)
        if cob_id & 0x80000000:
            return None
        entries = []
        for sub in range(1, self._stored(mapping, 0) + 1):
            raw = self._stored(mapping, sub)
            entries.append((raw >> 16, (raw >> 8) & 0xFF, raw & 0xFF))
        return Pdo(cob_id & 0x7FF, self._stored(comm, 2), entries)

    def _stored(self, index: int, subindex: int) -> int:
        return _od_var(self.node, index, subindex).decode_raw(self.node.get_data(index, subindex))

    def on_rpdo(self, pdo: Pdo, data: bytes) -> None:
        if self.silent or self.cut:
            return
        if pdo.cob_id == self._stored(0x1400, 1) & 0x7FF:
            self.rpdo_heard = time.monotonic()
        offset = 0
        for index, sub, bits in pdo.entries:
            od = _od_var(self.node, index, sub)
            n = bits // 8
            if offset + n <= len(data):
                self.pending[(index, sub)] = od.decode_raw(bytes(data[offset : offset + n]))
            offset += n

    def transmit(self, pdo: Pdo) -> None:
        payload = b""
        for index, sub, _bits in pdo.entries:
            v = self.value(index, sub)
            od = _od_var(self.node, index, sub)
            payload += od.encode_raw(v if v is not None else od.decode_raw(self.node.get_data(index, sub)))
        self.node.network.send_message(pdo.cob_id, payload)

    # ---- one SYNC ---------------------------------------------------------------------------------
    def on_sync(self, now: float) -> None:
        """Advance the motor under last period's torque, send the actual values, then take the new
        controlword and target for the coming period: sample at SYNC, apply at SYNC, as a drive does."""
        if self.node.nmt.state != "OPERATIONAL":
            if self.operational_at is not None:
                for pdo in self.rpdos:
                    self.node.network.unsubscribe(pdo.cob_id)
                self.operational_at, self.enabled_at, self.rpdo_heard = None, None, None
            return
        if self.operational_at is None:
            self.operational_at, self.last_sync = now, now
            self.load_pdos()
            for pdo in self.rpdos:
                self.node.network.subscribe(pdo.cob_id, lambda _id, data, _ts, pdo=pdo: self.on_rpdo(pdo, data))
        self._inject(now)
        if self.silent or self.cut:
            return
        dt = min(now - self.last_sync, MAX_STEP_S)
        self.last_sync = now
        torque = self.applied / 1000.0 * self.s.rated_torque_mnm / 1000.0 * self.s.gear_ratio
        self.motor.step(torque, dt, brake=self.state is State.QUICK_STOP_ACTIVE)
        for pdo in self.tpdos:
            if 1 <= pdo.transmission <= 240:
                pdo.syncs += 1
                if pdo.syncs % pdo.transmission == 0:
                    self.transmit(pdo)
        for (index, sub), value in self.pending.items():
            self.write(index, sub, value)
        self.pending.clear()
        self._state_machine()
        if self.aborted and self.state is not State.QUICK_STOP_ACTIVE:
            self.aborted = False  # the master's SYNC carried the state on: watch it again
        self.applied = self._torque()

    # ---- watching the master (CiA 301 heartbeat consumer, CiA 402 0x6007) ----------------------------
    def watchdog(self, now: float) -> None:
        """On the drive's own clock: a lost master heartbeat or a missed RPDO deadline takes the abort
        connection action; after it, the drive runs its motor on its own until the action is done."""
        if self.aborted:
            if now - (self.last_sync or now) > MAX_STEP_S:
                self._free_run(now)
            return
        if self.state is not State.OPERATION_ENABLED or self.silent:
            return
        consumer = self._stored(0x1016, 1) if self.s.watch else 0
        limit_ms = consumer & 0xFFFF
        if limit_ms and self.master_heard is not None and now - self.master_heard > limit_ms / 1000:
            self._abort(now, f"heartbeat of node {consumer >> 16 & 0x7F} lost ({limit_ms} ms)", EMCY_HEARTBEAT)
            return
        deadline_ms = self._stored(*RPDO_DEADLINE) if self.s.rpdo_deadline else 0
        if deadline_ms and self.rpdo_heard is not None and now - self.rpdo_heard > deadline_ms / 1000:
            self._abort(now, f"RPDO1 deadline missed ({deadline_ms} ms)", EMCY_RPDO_TIMEOUT)

    def _abort(self, now: float, why: str, emcy: int) -> None:
        action = self._stored(0x6007, 0)
        self.emit("emulator.abort", f"node {self.node.id}: {why}; abort connection option {action}", level="warning")
        self.aborted, self.master_heard, self.rpdo_heard, self.last_sync = True, None, None, now
        if action == 1:
            self.error_code = emcy
            self.node.emcy.send(emcy, register=0x11)  # generic + communication
            self._enter(State.FAULT)
        elif action == 2:
            self._enter(State.SWITCH_ON_DISABLED)
        elif action == 3:
            self._enter(State.QUICK_STOP_ACTIVE)
        self.applied = self._torque()

    def _free_run(self, now: float) -> None:
        """The motor under the drive's own control, without SYNC: braking to a stop, then disabled."""
        dt = min(now - self.last_sync, MAX_STEP_S)
        self.last_sync = now
        torque = self.applied / 1000.0 * self.s.rated_torque_mnm / 1000.0 * self.s.gear_ratio
        self.motor.step(torque, dt, brake=self.state is State.QUICK_STOP_ACTIVE)
        if self.state is State.QUICK_STOP_ACTIVE and abs(self.motor.omega) < STOPPED_OMEGA:
            self._enter(State.SWITCH_ON_DISABLED)
        self.applied = self._torque()
        if self.state in (State.SWITCH_ON_DISABLED, State.FAULT):
            self.aborted = False  # the action is done; a master that comes back starts the watch again

    def _state_machine(self) -> None:
        stopped = self.state is State.QUICK_STOP_ACTIVE and abs(self.motor.omega) < STOPPED_OMEGA
        new = cia402.device_transition(self.state, self.controlword, quick_stop_done=stopped)
        if new is State.SWITCH_ON_DISABLED and self.state is State.FAULT:
            self.error_code = 0
            self.node.emcy.reset()
        self._enter(new)

    def _enter(self, new: State) -> None:
        if new is not self.state:
            self.emit("emulator.state", f"node {self.node.id}: {self.state.value} -> {new.value}", level="info")
            self.state = new

    def _torque(self) -> int:
        """Per mille for the coming period: the target in a torque mode when enabled, full braking
        while quick-stopping, nothing otherwise (the brake of a disabled drive is not modelled)."""
        limit = self.s.max_torque_permille
        if self.state is State.OPERATION_ENABLED and self.active_mode in (
            cia402.MODE_CYCLIC_SYNC_TORQUE,
            cia402.MODE_PROFILE_TORQUE,
        ):
            return max(-limit, min(limit, self.target))
        if self.state is State.QUICK_STOP_ACTIVE and abs(self.motor.omega) >= STOPPED_OMEGA:
            return -limit if self.motor.omega > 0 else limit
        return 0

    def _inject(self, now: float) -> None:
        if self.enabled_at is None and self.state is State.OPERATION_ENABLED:
            self.enabled_at = now
        since = {"operational": self.operational_at, "enabled": self.enabled_at}
        due = [j for j in self.injections if since[j.after] is not None and now - since[j.after] >= j.at_s]
        for j in due:
            self.injections.remove(j)
            if j.kind == "silent":
                self.silent = True
                self.node.nmt.stop_heartbeat()
                self.node.network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
                self.emit("emulator.silent", f"node {self.node.id}: silent (injected)", level="warning")
            elif j.kind == "cut":
                self.cut = True
                self.node.nmt.stop_heartbeat()
                self.emit("emulator.cut", f"node {self.node.id}: cut off the bus (injected)", level="warning")
            elif j.kind == "reset":
                self.target, self.applied, self.controlword = 0, 0, 0
                self._enter(State.SWITCH_ON_DISABLED)
                self.node.nmt.send_command(0x81)  # reset node: INITIALISING, boot-up frame
                self.node.nmt.send_command(0x80)  # then PRE-OPERATIONAL, heartbeat on again
                self.emit("emulator.reset", f"node {self.node.id}: NMT reset (injected)", level="warning")
            else:
                self.error_code = j.code
                self.node.emcy.send(j.code, register=0x03)  # generic + current
                self._enter(State.FAULT_REACTION_ACTIVE)
                self.applied = 0
                self._enter(State.FAULT)
                self.emit("emulator.emcy", f"node {self.node.id}: EMCY 0x{j.code:04X} (injected)", level="warning")


def _od_var(node: canopen.LocalNode, index: int, sub: int) -> Any:
    obj = node.object_dictionary[index]
    return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]


def _int32(v: int) -> int:
    return (v + 2**31) % 2**32 - 2**31


class DriveEmulator(Node):
    """A node with no keys: it only serves the CAN bus, in python-can's notifier thread."""

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        s: Settings = ctx.settings
        ids = s.node_ids
        logging.getLogger("canopen").setLevel(logging.WARNING)  # one line per SDO transfer otherwise
        self.network = canopen.Network(open_bus(s.interface, s.channel))
        self.network.NOTIFIER_CYCLE = 0.1  # a quick shutdown
        self.network.connect()
        self.drives: list[EmulatedDrive] = []
        for node_id in ids:
            node = canopen.LocalNode(node_id, str(EDS))
            self.network.add_node(node)
            motor = Motor(s.inertia, s.damping, s.friction)
            drive = EmulatedDrive(node, s, self._emit, motor, injections=[j for j in s.inject if j.node_id == node_id])
            node.set_data(cia402.RATED_TORQUE, 0, struct.pack("<I", s.rated_torque_mnm))
            node.set_data(cia402.MAX_TORQUE, 0, struct.pack("<H", s.max_torque_permille))
            node.set_data(cia402.ENCODER_RESOLUTION, 1, struct.pack("<I", s.encoder_increments))
            if not s.rtr:
                for comm in PDO_COMMS:
                    cob = int.from_bytes(node.get_data(comm, 1), "little")
                    node.set_data(comm, 1, struct.pack("<I", cob | NO_RTR))
            node.add_read_callback(drive.on_sdo_read)
            node.add_write_callback(drive.on_sdo_write)
            node.nmt.send_command(0x80)  # INITIALISING -> PRE-OPERATIONAL
            self.network.send_message(0x700 + node_id, b"\x00")  # boot-up
            self.drives.append(drive)
        self.network.subscribe(SYNC_ID, self._on_sync)
        self.lock = threading.Lock()  # SYNC on the notifier's thread, the watchdogs on their own
        self.done = threading.Event()
        self.watcher = threading.Thread(target=self._watch, name="drive-watchdogs", daemon=True)
        self.watcher.start()

    def _watch(self) -> None:
        while not self.done.wait(WATCHDOG_S):
            now = time.monotonic()
            with self.lock:
                for drive in self.drives:
                    drive.watchdog(now)

    def _emit(self, *args: Any, **kwargs: Any) -> None:
        self.emit(*args, **kwargs)  # late-bound: the runtime sets self.emit after build()

    def _on_sync(self, _can_id: int, _data: bytes, _ts: float) -> None:
        now = time.monotonic()
        with self.lock:
            for drive in self.drives:
                drive.on_sync(now)

    def close(self) -> None:
        self.done.set()
        self.watcher.join(timeout=1.0)
        for drive in self.drives:
            drive.node.nmt.stop_heartbeat()
        self.network.disconnect()


def check(compose) -> None:
    """The drives must sit on the bridge's bus with the bridge's node IDs, or the bridge waits for drives
    that never answer; each service has its own copy, so a --set of one alone is named here."""
    problems = []
    for name, svc in compose.services.items():
        if svc.module != __name__:
            continue
        try:
            s = Settings.model_validate(svc.settings)
        except pydantic.ValidationError:
            continue  # the loader reports this service's own settings
        bridge = compose.services.get(s.bridge)
        if bridge is None or bridge.module != "services.hwbridge.service":
            problems.append(
                f"services.{name}.settings.bridge: {s.bridge!r} is not a hardware bridge service in this file"
            )
            continue
        try:
            b = BridgeSettings.model_validate(bridge.settings)
        except pydantic.ValidationError:
            continue  # the bridge's own mistakes are reported as its own
        theirs: dict[str, Any] = {"interface": b.interface, "channel": b.channel}
        if compose.vehicle is not None:  # else the bridge's own check says so
            theirs["node_ids"] = node_ids(b, len(load_vehicle(compose.vehicle).wheels))
        for key, value in theirs.items():
            if getattr(s, key) != value:
                problems.append(
                    f"services.{name}.settings.{key}: {getattr(s, key)!r} is not the bridge's "
                    f"(services.{s.bridge}.settings.{key}: {value!r}); set both"
                )
    if problems:
        raise ValueError("\n".join(problems))


def build(ctx: NodeContext) -> Node:
    return DriveEmulator(ctx)
