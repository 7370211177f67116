"""The supervisor's decisions with no transport: the mission (drive, climb, stop), its safe stops and
their resume, and the wheel references that carry it out.

Kept pure for the estimator core's reason (services/estimator/core.py): the node and the tests run the
very same arithmetic, and a decision can be checked without a runtime. What a tick decides to tell
(a fault, the finish, a refused input) comes back as `Notice`s, which the node emits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from schemas.messages import BodyCommand, BodyState, EStop, Resume, SupervisorStatus, WheelReferences
from services.sim.scene import Scene
from services.supervisor.track import Line, TrackSettings, correction, line_from
from services.vehicle import Vehicle, wheel_positions, wheel_speeds

STALL_PROGRESS_M = 0.01  # what counts as progress toward the step, for stall_s
STALL_ANGLE = 0.03  # rad of a link, 1 cm at a 0.34 m arm's tip
PROGRESS_EVERY_S = 1.0  # sim time between progress events: a person watching a run sees it move

Phase = Literal["driving", "stopping", "done", "fault"]


class MissionSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    speed: float = Field(0.25, ge=0, le=2.0, description="m/s toward the step (sign from scene.direction)")
    twist: list[float] | None = Field(None, description="[vx, vy, wz] (m/s, m/s, rad/s); overrides speed")
    duration_s: float | None = Field(None, gt=0, description="drive mission: finish ok after this long")
    time_limit_s: float = Field(60.0, gt=0, description="a step mission not climbed by then has failed")
    stall_s: float | None = Field(
        None,
        gt=0,
        description="a step mission that has neither advanced 1 cm further nor turned a link 0.03 rad past "
        "its range so far in this long has failed; None = off",
    )
    ramp_s: float = Field(0.5, ge=0, description="speed ramp at start and stop, s")
    max_tilt: float = Field(0.6, gt=0, description="rad of pitch or roll beyond which the body is not upright")
    on_top_margin: float = Field(0.05, ge=0, description="m the rear wheels must be past the step face")
    rate_filter: float = Field(0.2, gt=0, le=1, description="low-pass factor on link and pitch rates")
    max_command_speed: float = Field(2.0, gt=0, description="m/s; an operator's body command beyond it is refused")
    max_command_yaw_rate: float = Field(4.0, gt=0, description="rad/s; the same for its yaw rate")
    hold_line: TrackSettings | None = Field(
        default_factory=TrackSettings,
        description="heading and cross-track feedback on a straight mission's twist, from the body pose "
        "(services.supervisor.track); null = open loop. Off while an operator commands the twist",
    )
    kinematics: Literal["flat", "configuration", "rates"] = Field(
        "rates", description="flat: ignore the links; configuration: link angles; rates: angles and their rates"
    )

    @field_validator("twist")
    @classmethod
    def _three(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and len(v) != 3:
            raise ValueError("twist takes three numbers: [vx, vy, wz]")
        return v


@dataclass(frozen=True)
class Notice:
    """An event the core decided on, in the fields `Node.emit` takes, so the core needs no runtime to tell it."""

    kind: str
    text: str
    level: str = "info"
    tick: int | None = None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Decision:
    """One tick's outputs and, in the order they happened, what the node is to tell about them."""

    ref: WheelReferences
    status: SupervisorStatus
    notices: list[Notice]


class ShapeRates:
    """Finite differences of the configuration, low-passed: what the body's shape is doing, which the
    `rates` kinematics turns into faster wheels on a swinging link (docs/kinematics.md)."""

    def __init__(self, rate_filter: float, dt: float) -> None:
        self.rate_filter = rate_filter
        self.dt = dt
        self.prev: BodyState | None = None
        self.links: list[float] | None = None
        self.pitch = 0.0

    def update(self, body: BodyState) -> None:
        prev, a = self.prev, self.rate_filter
        if prev is not None and body.link_angles is not None and prev.link_angles is not None:
            raw = [(x - y) / self.dt for x, y in zip(body.link_angles, prev.link_angles, strict=True)]
            old = self.links or [0.0] * len(raw)
            self.links = [o + a * (r - o) for o, r in zip(old, raw, strict=True)]
            self.pitch += a * ((body.pitch - prev.pitch) / self.dt - self.pitch)
        self.prev = body


class StallWatch:
    """No progress for stall_s: neither 1 cm further toward the step than ever before, nor a link
    STALL_ANGLE past the furthest it has turned either way (a pair walking up the face turns its
    arm further; one bouncing against the face does not)."""

    def __init__(self, stall_s: float | None) -> None:
        self.stall_s = stall_s
        self.progress: tuple[float, list[tuple[float, float]], float] | None = None  # best travel, link range, t

    def stalled(self, body: BodyState, travelled: float) -> bool:
        angles = list(body.link_angles or [])
        if self.progress is None or len(angles) != len(self.progress[1]):
            self.progress = (travelled, [(a, a) for a in angles], body.t)
        best, extremes, since = self.progress
        turned = any(a > hi + STALL_ANGLE or a < lo - STALL_ANGLE for a, (lo, hi) in zip(angles, extremes, strict=True))
        if travelled - best >= STALL_PROGRESS_M or turned:
            widened = [(min(lo, a), max(hi, a)) for a, (lo, hi) in zip(angles, extremes, strict=True)]
            self.progress = (max(best, travelled), widened, body.t)
            return False
        return self.stall_s is not None and body.t - since > self.stall_s


class Mission:
    """One supervisor's memory between ticks, in one object because its parts read each other: a
    resume runs the start ramp again, a fault zeroes the references, an operator's twist turns the
    line holding off.

    `restarted` and `realtime` decide whether a lost node's safe stop can be resumed: only a node the
    launcher restarts comes back, and only in realtime is there a run left to resume (in lockstep a
    dead drive stalls the plant).
    """

    def __init__(
        self,
        settings: MissionSettings,
        vehicle: Vehicle,
        scene: Scene,
        dt: float,
        restarted: frozenset[str] = frozenset(),
        realtime: bool = False,
    ) -> None:
        self.settings = settings
        self.vehicle = vehicle
        self.restarted = restarted
        self.realtime = realtime
        self.step_mission = scene.kind == "step" and settings.duration_s is None
        self.sign = scene.sign
        self.step_distance = scene.step_distance
        self.step_height = scene.step_height
        xs = [p[0] for p in wheel_positions(vehicle)]
        radius = max(w.radius for w in vehicle.wheels)
        self.trailing = (min(xs) if self.sign > 0 else -max(xs)) - radius  # trailing wheel edge, body x
        twist = settings.twist if settings.twist is not None else [self.sign * settings.speed, 0.0, 0.0]
        self.twist = [float(v) for v in twist]
        self.phase: Phase = "driving"
        self.fault: str | None = None
        self.stop_at: float | None = None
        self.climbed = False
        self.stalled = False
        self.stall = StallWatch(settings.stall_s)
        self.z0: float | None = None
        self.line: Line | None = None  # the straight line the mission holds, from the first pose
        self.rates = ShapeRates(settings.rate_filter, dt)
        self.lost: list[str] = []
        self.resumable = False  # a safe stop for lost nodes that the launcher restarts; an e-stop is final
        self.resumed_at = 0.0  # sim time of the last resume: the start ramp runs again from there
        self.last_resume: Resume | None = None
        self.refused = 0  # well-formed inputs refused: body states not of this vehicle, commands past the limits
        self.command: BodyCommand | None = None  # the operator's last accepted body command
        self.last_command: BodyCommand | None = None
        self.next_progress_t = PROGRESS_EVERY_S

    def liveliness(self, node_id: str, alive: bool) -> list[Notice]:
        """A lost node is a safe stop at once, not at the next step: in lockstep a dead drive
        stalls the plant, so there may be no next step to report it from."""
        if alive:
            self.lost = [n for n in self.lost if n != node_id]
            return []
        self.lost.append(node_id)
        if self.phase in ("fault", "done"):
            return []
        restarts = node_id.split(".")[0] in self.restarted
        self.resumable = restarts and self.realtime
        why = f"lost node {node_id}"
        self.phase, self.fault = "fault", why
        # critical ends the run; a node the launcher restarts leaves it safely stopped until a resume
        level = "error" if self.resumable else "critical"
        return [Notice("fault.safe_stop", why, level, data={"node": node_id, "resumable": self.resumable})]

    def step(
        self,
        tick: int,
        body: BodyState | None,
        estop: EStop | None = None,
        command: BodyCommand | None = None,
        resume: Resume | None = None,
    ) -> Decision:
        """The e-stop, command and resume are side channels handed as their latest value: the same command
        or resume again (the same object) is acted on once, and an e-stop latches."""
        notes: list[Notice] = []
        if body is None:
            return self._decide(tick, 0.0, [0.0] * len(self.vehicle.wheels), 0.0, notes)
        why = self._misfit(body)
        if why is not None:
            # well-formed but not of this vehicle (a peer with another vehicle file, a rogue): refuse it
            self._refuse(notes, f"body/state: {why}", tick)
            return self._decide(tick, 0.0, [0.0] * len(self.vehicle.wheels), 0.0, notes)  # lockstep must not stall
        self._safety(notes, tick, estop)
        self._resume(notes, tick, body, resume)
        self.rates.update(body)
        travelled = self._travelled(body)
        scale = self._mission(notes, tick, body, travelled)
        if body.t + 1e-9 >= self.next_progress_t:
            self.next_progress_t += PROGRESS_EVERY_S
            text = f"t {body.t:5.1f} s  {self.phase:<8}  travelled {travelled:+.3f} m"
            notes.append(Notice("progress", text, tick=tick))
        vx, vy, wz = self._held(body, *self._twist(notes, command))
        kin = self.settings.kinematics
        rates = self.rates
        refs = wheel_speeds(
            self.vehicle,
            body.link_angles if kin != "flat" else None,
            body.pitch,
            scale * vx,
            scale * vy,
            scale * wz,
            link_rates=[scale * r for r in rates.links] if rates.links is not None and kin == "rates" else None,
            pitch_rate=scale * rates.pitch if kin == "rates" else 0.0,
        )
        return self._decide(tick, body.t, refs, travelled, notes)

    def _misfit(self, body: BodyState) -> str | None:
        links = len(self.vehicle.links)
        if body.link_angles is not None and len(body.link_angles) != links:
            return f"{len(body.link_angles)} link angles, the vehicle has {links} links"
        if body.pose is not None and len(body.pose) != 7:
            return f"pose has {len(body.pose)} numbers, not 7 (x, y, z, qx, qy, qz, qw)"
        return None

    def _twist(self, notes: list[Notice], command: BodyCommand | None) -> tuple[float, float, float]:
        """The operator's command if it is within the limits, else the last accepted one (refused, logged)."""
        if command is not None and command is not self.last_command:
            self.last_command = command
            s = self.settings
            if math.hypot(command.vx, command.vy) <= s.max_command_speed and abs(command.wz) <= s.max_command_yaw_rate:
                self.command = command
            else:
                self._refuse(notes, f"body/command ({command.vx:g}, {command.vy:g}, {command.wz:g}) beyond the limits")
        if self.command is not None:
            return self.command.vx, self.command.vy, self.command.wz
        vx, vy, wz = self.twist
        return vx, vy, wz

    def _held(self, body: BodyState, vx: float, vy: float, wz: float) -> tuple[float, float, float]:
        """A straight mission's twist with the line-holding correction; a turning one's or an operator's
        as commanded (the line would fight the turn)."""
        straight = self.twist[1] == 0.0 and self.twist[2] == 0.0
        if self.settings.hold_line is None or body.pose is None or self.command is not None or not straight:
            return vx, vy, wz
        if self.line is None:
            self.line = line_from(body.pose)
        dvx, dvy, dwz = correction(self.line, body.pose, self.settings.hold_line)
        return vx + dvx, vy + dvy, wz + dwz

    def _refuse(self, notes: list[Notice], why: str, tick: int | None = None) -> None:
        self.refused += 1
        notes.append(Notice("input.refused", why, "warning", tick, {"count": self.refused}))

    def _safety(self, notes: list[Notice], tick: int, estop: EStop | None) -> None:
        if self.phase == "fault":
            return
        if estop is not None:
            why = f"e-stop from {estop.source}: {estop.reason}"
            self.phase, self.fault, self.resumable = "fault", why, False
            notes.append(Notice("fault.safe_stop", why, "critical", tick))

    def _resume(self, notes: list[Notice], tick: int, body: BodyState, resume: Resume | None) -> None:
        """The operator's resume leaves a recoverable safe stop once every lost node is back."""
        if resume is None or resume is self.last_resume:
            return
        self.last_resume = resume
        if self.phase != "fault" or not self.resumable or self.lost:
            why = (
                "not stopped"
                if self.phase != "fault"
                else (f"waiting for {', '.join(self.lost)}" if self.lost else f"not resumable ({self.fault})")
            )
            notes.append(Notice("resume.refused", f"from {resume.source}: {why}", "warning", tick))
            return
        notes.append(Notice("run.resumed", f"from {resume.source}: {resume.reason} (was: {self.fault})", tick=tick))
        self.phase, self.fault, self.resumed_at = "driving", None, body.t

    def _travelled(self, body: BodyState) -> float:
        if body.pose is None:
            return body.t * math.hypot(self.twist[0], self.twist[1])
        return self.sign * body.pose[0]

    def _mission(self, notes: list[Notice], tick: int, body: BodyState, travelled: float) -> float:
        """Speed scale in [0, 1] for this tick; moves the phase on."""
        s = self.settings
        if self.phase == "fault":
            return 0.0
        if self.z0 is None and body.pose is not None:
            self.z0 = body.pose[2]
        if self.phase == "driving":
            if self.step_mission and self._on_top(body, travelled):
                self.climbed = True
                self._begin_stop(body.t)
            elif s.duration_s is not None and body.t >= s.duration_s or body.t >= s.time_limit_s:
                self._begin_stop(body.t)
            elif self.step_mission and self.stall.stalled(body, travelled):
                self.stalled = True
                self._begin_stop(body.t)
        if self.phase == "stopping" and body.t >= self.stop_at + s.ramp_s:
            self.phase = "done"
            ok = self.climbed or not self.step_mission
            failed = f"stalled: no progress in {s.stall_s:g} s" if self.stalled else "did not climb in time"
            text = "climbed the step" if self.climbed else ("drive done" if ok else failed)
            data = {"ok": ok, "climbed": self.climbed, "t": body.t, "distance": travelled}
            notes.append(Notice("run.finished", text, tick=tick, data=data))
        ramp = s.ramp_s
        up = min(1.0, (body.t - self.resumed_at) / ramp) if ramp > 0 else 1.0
        if self.phase == "driving":
            return up
        if self.phase == "stopping":
            return max(0.0, 1.0 - (body.t - self.stop_at) / ramp) * up if ramp > 0 else 0.0
        return 0.0

    def _begin_stop(self, t: float) -> None:
        self.phase, self.stop_at = "stopping", t

    def _on_top(self, body: BodyState, travelled: float) -> bool:
        s = self.settings
        upright = abs(body.pitch) < s.max_tilt and abs(body.roll) < s.max_tilt
        if body.pose is None or self.z0 is None or not upright:
            return False
        past = travelled + self.trailing - self.step_distance >= s.on_top_margin
        return past and body.pose[2] - self.z0 > 0.8 * self.step_height

    def _decide(self, tick: int, t: float, refs: list[float], travelled: float, notes: list[Notice]) -> Decision:
        if self.phase in ("fault", "done"):
            refs = [0.0] * len(refs)
        elif not all(math.isfinite(v) for v in refs):
            self._refuse(notes, f"non-finite wheel references from the body state of tick {tick}: zero instead", tick)
            refs = [0.0] * len(refs)
        return Decision(
            ref=WheelReferences(tick=tick, v_ref=refs, torque_off=self.phase == "fault"),
            status=SupervisorStatus(tick=tick, t=t, phase=self.phase, distance=travelled, fault=self.fault),
            notices=notes,
        )
