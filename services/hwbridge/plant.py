"""`HwPlant`: the Plant interface (services.plant) spoken to CiA 402 drives over CANopen.

The bridge is the SYNC producer, and its SYNC is the control tick: `write()` sends each
drive's RPDO (controlword, target torque) and then one SYNC; the drives apply the
targets and answer with their TPDOs (statusword, torque, velocity, position), which
`read()` waits for up to `tpdo_wait` of a period. One SYNC per PlantNode step keeps
the command, the bus and the published state in one rhythm, at the price of the
runner's timer jitter on the SYNC period (documented in docs/hardware.md).

Everything the bridge needs from a drive is in CiA 301/402 objects configured by SDO
in `configure()`; it makes no assumption about who answers.

Lifecycle (the runtime calls it, docs/hardware.md, Start-up): `configure()` brings every device
up and starts them (NMT start); from then on a supervision thread SYNCs at the control period and
watches heartbeats, TPDOs and EMCYs, with every drive held disabled. `activate()`, just before the
run's first tick, stops it and enables the drives, so no drive is enabled while nothing commands
it. `deactivate()` brakes and disables.

Safety: a drive silent for `heartbeat_misses` heartbeat periods, an EMCY, a drive in
FAULT, a drive that stops sending TPDOs or an unexpected NMT state latches a stop:
every drive gets QUICK STOP in one burst of RPDOs and a SYNC, and keeps getting it
until `reset()`. A faulted drive is never reset by the bridge on its own.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import can
import canopen
from canopen.emcy import EmcyError
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from services.hwbridge import cia402
from services.hwbridge.bus import open_bus
from services.hwbridge.cia402 import Scaling, State
from services.hwbridge.settings import LinkEncoder, Settings
from services.plant import BodySample, PlantSample, WheelSample
from stack.node import NodeStartError

NMT_START, NMT_PRE_OPERATIONAL = 0x01, 0x80
log = logging.getLogger("holostep.hwbridge")
NMT_OPERATIONAL_STATE = 5
ENCODER_POSITION = 0x6004  # CiA 406 position value
ENCODER_RESOLUTION = 0x6001  # CiA 406 measuring units per revolution
CIA402_PROFILE = 402
OBJECT_MISSING = 0x06020000  # SDO abort: object does not exist
SUB_MISSING = 0x06090011  # SDO abort: subindex does not exist
RPDO_CW_TORQUE = struct.Struct("<Hh")
TPDO1_STATUS = struct.Struct("<Hhi")  # statusword, torque actual, velocity actual
TPDO2_POSITION = struct.Struct("<i")
EMCY_HEAD = struct.Struct("<HB")

# PDO layout written to every drive: (comm index, mapping index, COB-ID base, [(index, bits)]).
RPDO1 = (0x1400, 0x1600, 0x200, [(cia402.CONTROLWORD, 16), (cia402.TARGET_TORQUE, 16)])
TPDO1 = (0x1800, 0x1A00, 0x180, [(cia402.STATUSWORD, 16), (cia402.TORQUE_ACTUAL, 16), (cia402.VELOCITY_ACTUAL, 32)])
TPDO2 = (0x1801, 0x1A01, 0x280, [(cia402.POSITION_ACTUAL, 32)])
UNUSED_PDOS = [0x1401, 0x1402, 0x1403, 0x1802, 0x1803]  # disabled so that no default mapping loads the bus
SYNCHRONOUS = 1  # transmission type: every SYNC
COB_INVALID = 0x80000000  # CiA 301 PDO COB-ID bit 31: the PDO does not exist
COB_NO_RTR = 0x40000000  # bit 30: no remote request allowed; the drive's to say, so it is kept as read
MODE_CONFIRM_S = 0.5  # 0x6061 may follow 0x6060 a few cycles late
CONSUMER_HEARTBEAT = 0x1016  # CiA 301: sub n = master node ID << 16 | consumer time, ms
ABORT_CONNECTION = 0x6007  # CiA 402 abort connection option code
ABORT_QUICK_STOP = 3
RPDO_EVENT_TIMER = 5  # CiA 301: an RPDO's event timer is its deadline, ms
NMT_STATE_OPERATIONAL = 0x05  # a heartbeat's state byte


class BridgeError(NodeStartError):
    """Configuration or activation failed; the message names the drive and what to check."""


@dataclass
class DriveLink:
    """The bridge's view of one drive, updated from the notifier thread under the plant's lock."""

    wheel: int
    node_id: int
    polarity: int
    node: canopen.RemoteNode | None = None
    scaling: Scaling | None = None
    statusword: int | None = None
    torque: int = 0
    velocity: int = 0
    position: int | None = None  # unwrapped increments
    tpdo1_sync: int = -1  # the SYNC count at the last TPDO1
    tpdo2_sync: int = -1
    missed: int = 0  # consecutive SYNCs without TPDO1
    last_heartbeat: float | None = None  # bus time (receive timestamp) of the last heartbeat
    nmt_state: int | None = None
    lost: bool = False
    fault_reported: bool = False
    reset_step: int | None = None  # explicit fault reset in progress: 0 (cw 0) then 1 (cw 0x80)

    @property
    def name(self) -> str:
        return f"drive node {self.node_id} (wheel {self.wheel})"

    @property
    def state(self) -> State | None:
        if self.statusword is None:
            return None
        try:
            return cia402.decode_status(self.statusword)
        except ValueError:
            return None


@dataclass
class EncoderLink:
    config: LinkEncoder
    per_rev: int = 0
    raw: int | None = None
    sync: int = -1


@dataclass
class HwPlant:
    s: Settings
    node_ids: list[int]
    control_hz: float
    drives: list[DriveLink] = field(init=False)
    encoders: list[EncoderLink] = field(init=False)

    def __post_init__(self) -> None:
        polarity = self.s.polarity or [1] * len(self.node_ids)
        self.drives = [DriveLink(i, n, p) for i, (n, p) in enumerate(zip(self.node_ids, polarity, strict=True))]
        self.encoders = [EncoderLink(e) for e in self.s.link_encoders or []]
        self.period = 1.0 / self.control_hz
        self.mode = (
            cia402.MODE_CYCLIC_SYNC_TORQUE
            if self.s.mode_of_operation == "cyclic_synchronous_torque"
            else cia402.MODE_PROFILE_TORQUE
        )
        self.heartbeat_timeout = self.s.heartbeat_misses * self.s.heartbeat_ms / 1000.0
        self.lock = threading.Condition()
        self.network: canopen.Network | None = None
        self.heartbeat: can.broadcastmanager.CyclicSendTaskABC | None = None
        self.syncs = 0
        self.stopped: str | None = None  # why every drive is held in quick stop
        self.faults: list[str] = []
        self.bus_time = 0.0  # the newest receive timestamp of any frame the bridge has processed
        self.t0 = time.monotonic()
        self.enabling = False  # drives are driven toward OPERATION ENABLED only once activate() runs
        self._supervised = threading.Event()  # set: the supervision thread is to stop
        self._supervisor: threading.Thread | None = None

    # ---- configure -------------------------------------------------------------------------------
    def configure(self) -> None:
        self.network = canopen.Network(open_bus(self.s.interface, self.s.channel, self.s.bitrate))
        self.network.NOTIFIER_CYCLE = 0.1  # stop within the runner's shutdown grace
        self.network.connect()
        # the drives watch this heartbeat (0x1016): it stops with the process, however the process ends
        self.heartbeat = self.network.send_periodic(
            0x700 + self.s.master_id, bytes([NMT_STATE_OPERATIONAL]), self.s.heartbeat_ms / 1000.0
        )
        for d in self.drives:
            d.node = self._remote(d.node_id)
            self.network.subscribe(TPDO1[2] + d.node_id, self._on_tpdo1(d))
            self.network.subscribe(TPDO2[2] + d.node_id, self._on_tpdo2(d))
            self.network.subscribe(0x700 + d.node_id, self._on_heartbeat(d))
            self.network.subscribe(0x80 + d.node_id, self._on_emcy(d))
            self._nmt(NMT_PRE_OPERATIONAL, d.node_id)
        for d in self.drives:
            self._wait_for_device(d.node, d.name)
            self._configure_drive(d)
        for e in self.encoders:
            node = self._remote(e.config.node_id)
            self._nmt(NMT_PRE_OPERATIONAL, e.config.node_id)
            self._wait_for_device(node, f"link encoder node {e.config.node_id}")
            self._configure_encoder(node, e)
        for d in self.drives:
            d.last_heartbeat = None  # watched from the first frame after NMT start
        for node_id in [d.node_id for d in self.drives] + [e.config.node_id for e in self.encoders]:
            self._nmt(NMT_START, node_id)
        self._supervised.clear()
        self._supervisor = threading.Thread(target=self._supervise, name="bridge-supervision", daemon=True)
        self._supervisor.start()

    def _supervise(self) -> None:
        """Between configure and activate: SYNC and every check at the control period, drives disabled."""
        zero = [0.0] * len(self.drives)
        while not self._supervised.wait(self.period):
            self.write(zero)

    def _stop_supervising(self) -> None:
        self._supervised.set()
        if self._supervisor is not None:
            self._supervisor.join()
            self._supervisor = None

    def _remote(self, node_id: int) -> canopen.RemoteNode:
        node = canopen.RemoteNode(node_id, None)
        node.sdo.RESPONSE_TIMEOUT = self.s.sdo_timeout_s
        self.network.add_node(node)
        return node

    def _nmt(self, command: int, node_id: int) -> None:
        self.network.send_message(0x000, bytes([command, node_id]))

    def _wait_for_device(self, node: canopen.RemoteNode, name: str) -> None:
        """Device type 0x1000, retried until `boot_timeout_s`: drives power up in their own time.
        The SDO client logs every unanswered try as an error; silenced here, the timeout says it."""
        sdo_log = logging.getLogger("canopen.sdo.client")
        deadline = time.monotonic() + self.s.boot_timeout_s
        sdo_log.disabled = True
        try:
            while True:
                try:
                    node.sdo.upload(0x1000, 0)
                    return
                except SdoAbortedError as exc:
                    raise BridgeError(f"{name}: reading the device type 0x1000: {exc}") from None
                except SdoCommunicationError:
                    if time.monotonic() > deadline:
                        raise BridgeError(
                            f"{name}: no SDO answer within {self.s.boot_timeout_s:g} s on {self.s.interface} "
                            f"{self.s.channel}: powered, wired, terminated, node ID {node.id}, same bitrate?"
                        ) from None
        finally:
            sdo_log.disabled = False

    def _configure_drive(self, d: DriveLink) -> None:
        node = d.node
        device_type = self._upload(node, 0x1000, 0, "<I", d.name)
        if device_type & 0xFFFF != CIA402_PROFILE:
            raise BridgeError(f"{d.name}: device type 0x{device_type:08X} is not a CiA 402 drive")
        rated = self._upload(node, cia402.RATED_TORQUE, 0, "<I", d.name)
        increments = self._upload(node, cia402.ENCODER_RESOLUTION, 1, "<I", d.name)
        revolutions = self._upload(node, cia402.ENCODER_RESOLUTION, 2, "<I", d.name)
        if rated == 0 or increments == 0 or revolutions == 0:
            raise BridgeError(f"{d.name}: rated torque {rated} mN m, encoder {increments}/{revolutions}: not usable")
        d.scaling = Scaling(increments / revolutions, self.s.gear_ratio, rated / 1000.0, d.polarity)
        self._download(node, cia402.MODE_OF_OPERATION, 0, "<b", self.mode, d.name)
        self._confirm_mode(node, d.name)
        for comm in UNUSED_PDOS:
            self._disable_pdo(node, comm, d.name)
        for comm, mapping, base, entries in (RPDO1, TPDO1, TPDO2):
            self._map_pdo(node, comm, mapping, base + d.node_id, [(i, 0, bits) for i, bits in entries], d.name)
        self._download(node, cia402.HEARTBEAT_TIME, 0, "<H", self.s.heartbeat_ms, d.name, verify=True)
        self._watch_the_bridge(node, d.name)
        d.statusword = self._upload(node, cia402.STATUSWORD, 0, "<H", d.name)
        d.position = self._upload(node, cia402.POSITION_ACTUAL, 0, "<i", d.name)

    def _watch_the_bridge(self, node: canopen.RemoteNode, name: str) -> None:
        """Let the drive notice a dead bridge by itself: a heartbeat consumer for the bridge's heartbeat,
        a deadline on the bridge's RPDO (a bridge whose loop hangs while its heartbeat thread goes on,
        or a cut bus), and quick stop as the abort-connection action. Each is used only where the drive
        offers it (read back, never assumed); one it lacks is a warning naming the risk. The drives are
        enabled only when the control loop starts (activate), so the deadline never trips at start-up."""
        consumer_ms = round(self.heartbeat_timeout * 1000)
        deadline_ms = max(1, round(self.s.rpdo_deadline_periods * self.period * 1000))
        wanted = (
            (
                CONSUMER_HEARTBEAT,
                1,
                "<I",
                self.s.master_id << 16 | consumer_ms,
                "heartbeat consumer (0x1016): it keeps its last command if the bridge dies",
            ),
            (
                RPDO1[0],
                RPDO_EVENT_TIMER,
                "<H",
                deadline_ms,
                "RPDO deadline (0x1400.5): a hung control loop or a cut bus leaves it to the heartbeat consumer",
            ),
            (
                ABORT_CONNECTION,
                0,
                "<h",
                ABORT_QUICK_STOP,
                "abort connection option (0x6007): a lost bridge does not quick-stop it",
            ),
        )
        for index, sub, fmt, value, what in wanted:
            try:
                node.sdo.download(index, sub, struct.pack(fmt, value))
            except SdoAbortedError as exc:
                if exc.code not in (OBJECT_MISSING, SUB_MISSING):
                    raise BridgeError(f"{name}: writing 0x{index:04X}.{sub} = {value}: {exc}") from None
                log.warning("%s has no %s", name, what)
                continue
            except SdoCommunicationError as exc:
                raise BridgeError(f"{name}: writing 0x{index:04X}.{sub} = {value}: {exc}") from None
            if (got := self._upload(node, index, sub, fmt, name)) != value:
                raise BridgeError(f"{name}: wrote 0x{index:04X}.{sub} = {value}, the drive reads back {got}")

    def _configure_encoder(self, node: canopen.RemoteNode, e: EncoderLink) -> None:
        name = f"link encoder node {e.config.node_id}"
        e.per_rev = e.config.increments_per_rev or self._upload(node, ENCODER_RESOLUTION, 0, "<I", name)
        self._map_pdo(node, 0x1800, 0x1A00, 0x180 + e.config.node_id, [(ENCODER_POSITION, 0, 32)], name)
        self.network.subscribe(0x180 + e.config.node_id, self._on_encoder(e))

    def _map_pdo(
        self,
        node: canopen.RemoteNode,
        comm: int,
        mapping: int,
        cob_id: int,
        entries: list[tuple[int, int, int]],
        name: str,
    ) -> None:
        """CiA 301 order: invalidate the PDO, clear its map, write the entries and their count, validate.
        The COB-ID is read first and its RTR bit kept: a drive without remote requests refuses a
        COB-ID that claims them (abort 0x06090030). Every value is read back."""
        keep = self._upload(node, comm, 1, "<I", name) & COB_NO_RTR
        self._download(node, comm, 1, "<I", COB_INVALID | keep | cob_id, name, verify=True)
        self._download(node, comm, 2, "<B", SYNCHRONOUS, name, verify=True)
        self._download(node, mapping, 0, "<B", 0, name, verify=True)
        for sub, (index, subindex, bits) in enumerate(entries, start=1):
            self._download(node, mapping, sub, "<I", index << 16 | subindex << 8 | bits, name, verify=True)
        self._download(node, mapping, 0, "<B", len(entries), name, verify=True)
        self._download(node, comm, 1, "<I", keep | cob_id, name, verify=True)

    def _confirm_mode(self, node: canopen.RemoteNode, name: str) -> None:
        """0x6061 must come to show the mode 0x6060 asked for: a drive that takes the write but not the
        mode would run the whole mission with its wheel dead."""
        deadline = time.monotonic() + MODE_CONFIRM_S
        while (shown := self._upload(node, cia402.MODE_DISPLAY, 0, "<b", name)) != self.mode:
            if time.monotonic() >= deadline:
                raise BridgeError(
                    f"{name}: asked for mode of operation {self.mode} (0x6060), the drive shows {shown} "
                    f"(0x6061) after {MODE_CONFIRM_S:g} s: it does not support the mode"
                )
            time.sleep(0.02)

    def _disable_pdo(self, node: canopen.RemoteNode, comm: int, name: str) -> None:
        try:
            cob_id = int.from_bytes(node.sdo.upload(comm, 1)[:4], "little")
        except SdoAbortedError as exc:
            if exc.code == OBJECT_MISSING:
                return  # the drive has fewer PDOs: nothing to disable
            raise BridgeError(f"{name}: reading 0x{comm:04X}.1: {exc}") from None
        if not cob_id & COB_INVALID:
            self._download(node, comm, 1, "<I", cob_id | COB_INVALID, name, verify=True)

    def _upload(self, node: canopen.RemoteNode, index: int, sub: int, fmt: str, name: str) -> int:
        try:
            data = node.sdo.upload(index, sub)
        except (SdoAbortedError, SdoCommunicationError) as exc:
            raise BridgeError(f"{name}: reading 0x{index:04X}.{sub}: {exc}") from None
        return struct.unpack(fmt, data[: struct.calcsize(fmt)])[0]

    def _download(
        self, node: canopen.RemoteNode, index: int, sub: int, fmt: str, value: int, name: str, verify: bool = False
    ) -> None:
        """One SDO write; with `verify`, read back, for a stored parameter a drive may clip or ignore."""
        try:
            node.sdo.download(index, sub, struct.pack(fmt, value))
        except (SdoAbortedError, SdoCommunicationError) as exc:
            raise BridgeError(f"{name}: writing 0x{index:04X}.{sub} = {value}: {exc}") from None
        if verify and (got := self._upload(node, index, sub, fmt, name)) != value:
            raise BridgeError(f"{name}: wrote 0x{index:04X}.{sub} = {value}, the drive reads back {got}")

    # ---- activate --------------------------------------------------------------------------------
    def activate(self) -> None:
        """SYNC cycles at the control rate until every drive is OPERATION ENABLED; a fault seen while
        supervising refuses the start, naming it."""
        self._stop_supervising()
        with self.lock:
            seen, self.faults = self.faults, []
            stopped = self.stopped
        if stopped is not None:
            raise BridgeError(f"a fault during start-up, drives not enabled: {'; '.join(seen) or stopped}")
        for d in self.drives:
            if d.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if not self.s.reset_faults:
                    raise BridgeError(f"{d.name} is in FAULT: clear its cause, then reset it (reset_faults: true)")
                d.reset_step = 0
        self.enabling = True
        deadline = time.monotonic() + self.s.enable_timeout_s
        zero = [0.0] * len(self.drives)
        while any(d.state is not State.OPERATION_ENABLED for d in self.drives):
            if time.monotonic() > deadline:
                states = ", ".join(f"node {d.node_id}: {d.state.value if d.state else '?'}" for d in self.drives)
                why = f"; {'; '.join(self.faults)}" if self.faults else ""
                raise BridgeError(f"drives not OPERATION ENABLED within {self.s.enable_timeout_s:g} s ({states}){why}")
            self.write(zero)
            time.sleep(self.period)
        self.t0 = None  # plant time starts at the first control tick: start-up may take seconds

    # ---- the control tick ------------------------------------------------------------------------
    def write(self, torques: Sequence[float]) -> None:
        with self.lock:
            self._count_misses()
            self._watch()
            for d, tau in zip(self.drives, torques, strict=True):
                self._send_rpdo(d, *self._command(d, tau))
            self._sync()

    def read(self) -> PlantSample:
        deadline = time.monotonic() + self.s.tpdo_wait * self.period
        with self.lock:
            while not all(self._fresh(d) for d in self.drives if not d.lost):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.lock.wait(left)
            self._watch()
            wheels = [self._wheel(d) for d in self.drives]
            faults, self.faults = self.faults, []
            links = self._link_angles()
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        return PlantSample(
            t=now - self.t0,
            wheels=wheels,
            body=BodySample(link_angles=links, pitch=0.0, roll=0.0),
            faults=faults,
            stopped=self.stopped is not None,
        )

    def _fresh(self, d: DriveLink) -> bool:
        return d.tpdo1_sync == self.syncs and d.tpdo2_sync == self.syncs

    def _wheel(self, d: DriveLink) -> WheelSample:
        sc = d.scaling
        return WheelSample(angle=sc.angle(d.position or 0), omega=sc.omega(d.velocity), load=sc.load(d.torque))

    def _command(self, d: DriveLink, torque: float) -> tuple[int, int]:
        """(controlword, target per mille) for this SYNC."""
        if self.stopped is not None:
            return cia402.QUICK_STOP, 0
        state = d.state
        if not self.enabling:
            return cia402.DISABLE_VOLTAGE, 0  # configured and watched, never enabled before activate()
        if d.reset_step is not None and state is State.FAULT:
            cw = cia402.DISABLE_VOLTAGE if d.reset_step == 0 else cia402.FAULT_RESET  # a rising edge of bit 7
            d.reset_step = 1 - d.reset_step
            return cw, 0
        d.reset_step = None
        if state is None:
            return cia402.DISABLE_VOLTAGE, 0
        target = d.scaling.per_mille(torque) if state is State.OPERATION_ENABLED else 0
        return cia402.towards_enabled(state), target

    def _send_rpdo(self, d: DriveLink, controlword: int, target: int) -> None:
        self.network.send_message(RPDO1[2] + d.node_id, RPDO_CW_TORQUE.pack(controlword, target))

    def _sync(self) -> None:
        self.syncs += 1
        self.network.send_message(0x80, b"")

    # ---- safety ----------------------------------------------------------------------------------
    def _watch(self) -> None:
        """Heartbeat consumer and drive states, checked every tick (the check's resolution is one period).

        Silence is measured in bus time, the receive timestamps of the frames processed so far, not
        by this process's clock: a bridge that was itself descheduled has frames queued that it has
        not read yet, and must not call the drives silent for its own stall. A bus where everything
        falls silent at once stops bus time too; the TPDO check (`pdo_misses`) catches that.
        """
        for d in self.drives:
            if d.last_heartbeat is None:
                d.last_heartbeat = self.bus_time or None
                continue
            silent = self.bus_time - d.last_heartbeat
            if not d.lost and silent > self.heartbeat_timeout:
                d.lost = True
                self._fault(
                    f"heartbeat lost: {d.name} silent for {silent * 1000:.0f} ms "
                    f"(limit {self.s.heartbeat_misses:g} x {self.s.heartbeat_ms} ms)"
                )
            state = d.state
            if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if not d.fault_reported and d.reset_step is None:
                    d.fault_reported = True
                    self._fault(f"{d.name} in {state.value} (statusword 0x{d.statusword:04X})")
            else:
                d.fault_reported = False

    def _count_misses(self) -> None:
        """Before the next SYNC: did each drive answer the last one at all (late is not missing)?"""
        if self.syncs == 0:
            return
        for d in self.drives:
            d.missed = 0 if d.tpdo1_sync == self.syncs else d.missed + 1
            if d.missed == self.s.pdo_misses and not d.lost:
                self._fault(f"{d.name}: no TPDO for {d.missed} SYNCs")

    def _fault(self, why: str) -> None:
        """Report, and on the first fault quick-stop every drive at once: one RPDO burst and a SYNC."""
        if self.stopped is None:
            self.stopped = why
            for d in self.drives:
                self._send_rpdo(d, cia402.QUICK_STOP, 0)
            self._sync()
            why += "; quick stop on all drives"
        self.faults.append(why)

    def estop(self, reason: str) -> None:
        """The stack's e-stop key: quick stop on every drive at once, latched until reset()."""
        with self.lock:
            self._fault(f"e-stop: {reason}")

    def reset(self) -> None:
        """The explicit reset: release the quick-stop latch and fault-reset faulted drives.

        Not reachable from the stack yet (no key carries a reset command); an operator tool
        or a future plant-command key calls this.
        """
        with self.lock:
            self.stopped = None
            for d in self.drives:
                d.lost = False
                d.last_heartbeat = None
                if d.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                    d.reset_step = 0

    # ---- bus callbacks (python-can notifier thread) ----------------------------------------------
    def _on_tpdo1(self, d: DriveLink):
        def callback(_can_id: int, data: bytes, ts: float) -> None:
            if len(data) < TPDO1_STATUS.size:
                return
            statusword, torque, velocity = TPDO1_STATUS.unpack_from(data)
            with self.lock:
                self.bus_time = max(self.bus_time, ts)
                d.statusword, d.torque, d.velocity = statusword, torque, velocity
                d.tpdo1_sync = self.syncs
                self.lock.notify_all()

        return callback

    def _on_tpdo2(self, d: DriveLink):
        def callback(_can_id: int, data: bytes, _ts: float) -> None:
            if len(data) < TPDO2_POSITION.size:
                return
            (raw,) = TPDO2_POSITION.unpack_from(data)
            with self.lock:
                d.position = raw if d.position is None else cia402.unwrap32(d.position, raw)
                d.tpdo2_sync = self.syncs
                self.lock.notify_all()

        return callback

    def _on_heartbeat(self, d: DriveLink):
        def callback(_can_id: int, data: bytes, ts: float) -> None:
            if not data:
                return
            state = data[0] & 0x7F
            with self.lock:
                self.bus_time = max(self.bus_time, ts)
                d.last_heartbeat = ts
                previous, d.nmt_state = d.nmt_state, state
                if previous == NMT_OPERATIONAL_STATE and state != NMT_OPERATIONAL_STATE and self.stopped is None:
                    self._fault(f"{d.name} left NMT OPERATIONAL (state {state}): reset or power loss?")

        return callback

    def _on_emcy(self, d: DriveLink):
        def callback(_can_id: int, data: bytes, _ts: float) -> None:
            if len(data) < EMCY_HEAD.size:
                return
            code, register = EMCY_HEAD.unpack_from(data)
            if code == 0:
                return  # "error reset / no error": the drive's fault has cleared
            what = EmcyError(code, register, bytes(data[3:8]), _ts).get_desc()
            with self.lock:
                self._fault(f"EMCY from {d.name}: code 0x{code:04X} ({what}), error register 0x{register:02X}")

        return callback

    def _on_encoder(self, e: EncoderLink):
        def callback(_can_id: int, data: bytes, _ts: float) -> None:
            if len(data) >= 4:
                with self.lock:
                    e.raw, e.sync = int.from_bytes(data[:4], "little"), self.syncs

        return callback

    def _link_angles(self) -> list[float] | None:
        """Angles from every encoder's reading of a recent SYNC, or None: the supervisor then uses
        the flat-floor kinematics rather than a stale configuration."""
        if not self.encoders or any(e.raw is None or self.syncs - e.sync > self.s.pdo_misses for e in self.encoders):
            return None
        out = []
        for e in self.encoders:
            turns = ((e.raw - e.config.zero) % e.per_rev) / e.per_rev
            angle = e.config.polarity * 2.0 * math.pi * turns
            out.append(math.remainder(angle, 2.0 * math.pi))
        return out

    # ---- deactivate ------------------------------------------------------------------------------
    def deactivate(self) -> None:
        """Quick stop, let the drives brake for up to half a second, disable, back to pre-operational."""
        self._stop_supervising()
        if self.network is None:
            return
        with self.lock:
            if self.stopped is None:
                self.stopped = "deactivate"
        deadline = time.monotonic() + 0.5
        braking = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)
        while time.monotonic() < deadline and any(d.state in braking for d in self.drives if not d.lost):
            self.write([0.0] * len(self.drives))
            time.sleep(self.period)
        with self.lock:
            for d in self.drives:
                self._send_rpdo(d, cia402.DISABLE_VOLTAGE, 0)
            self._sync()
        for d in self.drives:
            self._nmt(NMT_PRE_OPERATIONAL, d.node_id)
        if self.heartbeat is not None:
            self.heartbeat.stop()
        self.network.disconnect()
        self.network = None
