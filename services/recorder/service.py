"""The recorder: every message under the run's namespace into `<run-dir>/recording.rrd`.

It also keeps the run's summary (services.recorder.summary) and writes it on close,
so the launcher can print it and `holostep inspect` can check it against the file.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from typing import Any

import rerun as rr
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from schemas.base import Message
from schemas.messages import (
    BodyState,
    EStop,
    Event,
    Resume,
    RunInfo,
    SlipEstimate,
    SupervisorStatus,
    WheelCommand,
    WheelStates,
)
from services import dataflow as df
from services.pose import yaw
from services.recorder.rrd import NullWriter, RrdWriter
from services.recorder.slip_metrics import wheel_infos
from services.recorder.summary import RunSummary, dumps, render
from services.vehicle import load_vehicle
from stack import keys
from stack.live import split_address
from stack.node import Node, NodeContext

RECORDING = "recording.rrd"
log = logging.getLogger(__name__)
DRAIN_QUIET_S = 0.2  # on close, wait until nothing arrived for this long ...
DRAIN_MAX_S = 1.5  # ... but no longer than this, well inside the runner's 3 s shutdown grace


ROLE = df.RECORDER  # watches every node's outputs as telemetry; no edge of the flow


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    file: str | None = Field(RECORDING, description="recording file name inside the run dir; null: summary only")
    serve: str | None = Field(
        None, description="IP:PORT: also stream the run live from a gRPC server there (`rerun --connect`)"
    )
    serve_memory: str = Field("256MiB", description="what the live server keeps for late viewers; oldest dropped")
    web_port: int | None = Field(None, ge=1, le=65535, description="also serve Rerun's web viewer here (needs serve)")

    @field_validator("serve")
    @classmethod
    def _address(cls, v: str | None) -> str | None:
        if v is None:
            return v
        try:
            split_address(v)
        except ValueError:
            raise ValueError(f"{v!r}: expected IP:PORT, e.g. 127.0.0.1:9877") from None
        return v

    @model_validator(mode="after")
    def _web_needs_serve(self) -> Settings:
        if self.web_port is not None and self.serve is None:
            raise ValueError("web_port needs serve: the web viewer shows the served stream")
        if self.serve is not None and self.file is None:
            raise ValueError("serve needs file: a live stream is of a recorded run")
        return self


class Recorder(Node):
    watch = (f"{keys.EVENTS}/*", keys.RUN_START, "estop", "body/command", "resume")
    watches_telemetry = True

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        vehicle = load_vehicle(ctx.vehicle)
        self.n = len(vehicle.wheels)
        self.dt = ctx.dt
        self.realtime = ctx.mode == "realtime"
        self.timing: dict[str, dict[str, int]] = {}  # realtime: each node's missed periods and skipped triggers
        self.summary = RunSummary(self.n, wheel_info=wheel_infos(vehicle), peak_grip_slip=vehicle.friction.peak_slip)
        s = ctx.settings
        serve = split_address(s.serve) if s.serve else None
        self.writer = (
            RrdWriter(ctx.run_dir / s.file, ctx.run_dir.name, vehicle, ctx.scene, serve, s.serve_memory)
            if s.file
            else NullWriter()
        )
        summaries = (ctx.run_dir / "summary.json", ctx.run_dir / "summary.txt")
        self.writes = (*((ctx.run_dir / s.file,) if s.file else ()), *summaries)
        if self.writer.live is not None:
            log.info("live: rerun --connect %s", self.writer.live)
            if s.web_port is not None:
                rr.serve_web_viewer(web_port=s.web_port, open_browser=False, connect_to=self.writer.live)
                log.info("live in a browser: http://127.0.0.1:%d/?url=%s", s.web_port, self.writer.live)
        self.link_names: list[str] | None = None
        self.counts: dict[str, int] = {}
        self.next_seq: dict[str, int] = {}
        self.gaps: dict[str, int] = {}
        self.phase: str | None = None
        self.closed = False
        self.last_arrival = time.monotonic()
        self.lock = threading.Lock()

    def on_message(self, key: str, msg: Message, seq: int | None, wall: float | None = None) -> None:
        with self.lock:
            self.last_arrival = time.monotonic()
            if not self.closed:
                self._record(key, msg, seq, wall)

    def _record(self, key: str, msg: Message, seq: int | None, wall: float | None) -> None:
        self.writer.wall = wall
        self.counts[key] = self.counts.get(key, 0) + 1
        self._sequence(key, seq)
        handler = self._handlers.get(type(msg))
        if handler is not None:
            handler(self, key, msg)

    def _sequence(self, key: str, seq: int | None) -> None:
        if seq is None:
            return
        want = self.next_seq.get(key, 0)
        if seq > want:
            self.gaps[key] = self.gaps.get(key, 0) + seq - want
            self.writer.text(None, None, "events", f"gap on {key}: {seq - want} message(s) lost", "warning")
        self.next_seq[key] = seq + 1  # a restarted publisher starts again at 0: not a gap

    # ---- per type ----------------------------------------------------------------------
    def _wheel_states(self, key: str, m: WheelStates) -> None:
        w = self.writer
        for i, (angle, omega, load) in enumerate(zip(m.angle, m.omega, m.load, strict=True)):
            self.summary.wheel_state(m.tick, i, angle, omega, load)
            for leaf, value in (("angle", angle), ("omega", omega), ("load", load)):
                w.scalar(f"wheels/{i}/{leaf}", m.tick, m.t, value)

    def _command(self, key: str, m: WheelCommand) -> None:
        t = m.tick * self.dt
        for leaf, value in (("v_ref", m.v_ref), ("v", m.v), ("tau", m.tau), ("tau_out", m.torque)):
            self.writer.scalar(f"wheels/{m.wheel}/{leaf}", m.tick, t, value)

    def _estimate(self, key: str, m: SlipEstimate) -> None:
        self.summary.estimate(m.tick, m.c)
        t = m.tick * self.dt
        self.writer.scalar("estimator/c", m.tick, t, m.c)
        for i, flagged in enumerate(m.cond2):
            self.writer.scalar(f"estimator/slipping/{i}", m.tick, t, float(flagged))

    def _body(self, key: str, m: BodyState) -> None:
        vx = heading_twist(m.pose, m.twist)[0] if m.pose is not None and m.twist is not None else None
        place = (m.pose[0], m.pose[1], yaw(m.pose[3:7])) if m.pose is not None else None
        self.summary.body(m.tick, m.t, m.slip_ratio, m.contact_forces, vx, place)
        w = self.writer
        if m.link_names is not None and self.link_names is None:
            self.link_names = m.link_names
            w.link_geometry(m.link_names)
        for i, s in enumerate(m.slip_ratio or []):
            w.scalar(f"wheels/{i}/slip", m.tick, m.t, s)
        for i, f in enumerate(m.contact_forces or []):
            w.scalar(f"wheels/{i}/normal_force", m.tick, m.t, f)
        for j, a in enumerate(m.link_angles or []):
            w.scalar(f"body/link_angle/{j}", m.tick, m.t, a)
        if m.pose is not None:
            for leaf, value in zip(("x", "y", "z", "yaw"), (*m.pose[:3], place[2]), strict=True):
                w.scalar(f"body/{leaf}", m.tick, m.t, value)
            if m.twist is not None:
                for leaf, value in zip(("vx", "vy", "wz"), heading_twist(m.pose, m.twist), strict=True):
                    w.scalar(f"body/{leaf}", m.tick, m.t, value)
        w.scalar("body/pitch", m.tick, m.t, m.pitch)
        w.scalar("body/roll", m.tick, m.t, m.roll)
        if m.link_poses is not None and self.link_names is not None:
            w.poses(self.link_names, m.tick, m.t, m.link_poses)

    def _status(self, key: str, m: SupervisorStatus) -> None:
        if m.phase != self.phase:
            self.phase = m.phase
            text = f"supervisor: {m.phase}" + (f" ({m.fault})" if m.fault else "")
            self.writer.text(m.tick, m.t, "events", text, "info" if m.phase != "fault" else "error")

    def _event(self, key: str, m: Event) -> None:
        self.summary.event(m.kind, m.level, m.source, m.text, m.tick, m.data)
        if m.kind == "node.stopped" and "missed" in m.data:
            self.timing[m.source] = {"missed": int(m.data["missed"]), "skipped": int(m.data.get("skipped", 0))}
        t = m.tick * self.dt if m.tick is not None else None
        self.writer.text(m.tick, t, "events", f"{m.source}: {m.kind} {m.text}".rstrip(), m.level, m.wall_time)
        if m.kind == "run.finished" and m.tick is not None:
            self.writer.static_text("run/finished", json.dumps({"tick": m.tick, **m.data}), "application/json")

    def _other(self, key: str, m: Message) -> None:
        self.writer.text(None, None, "events", f"{key}: {m.model_dump_json()}", "info")

    _handlers: dict[type, Any] = {
        WheelStates: _wheel_states,
        WheelCommand: _command,
        SlipEstimate: _estimate,
        BodyState: _body,
        SupervisorStatus: _status,
        Event: _event,
        EStop: _other,
        RunInfo: _other,
        Resume: _other,
    }

    def _drain(self) -> None:
        """A busy recorder runs behind the run: what is still on its way (the fault that ended the
        run, the nodes' last events) must reach the file before it is closed."""
        deadline = time.monotonic() + DRAIN_MAX_S
        while time.monotonic() < deadline and time.monotonic() - self.last_arrival < DRAIN_QUIET_S:
            time.sleep(0.02)

    def close(self) -> None:
        if self.closed:
            return
        self._drain()
        with self.lock:
            self.closed = True
        self.writer.wall = None
        result = self.summary.result()
        result["messages"] = dict(sorted(self.counts.items()))
        result["gaps"] = sum(self.gaps.values())
        result["gaps_per_key"] = dict(sorted(self.gaps.items()))
        if self.realtime:  # lockstep never misses a deadline: it has none
            result["realtime"] = {"per_node": dict(sorted(self.timing.items()))} | {
                k: sum(v[k] for v in self.timing.values()) for k in ("missed", "skipped")
            }
        self.writer.static_text("summary", dumps(result), "application/json")
        self.writer.close()
        run_dir = self.ctx.run_dir
        (run_dir / "summary.json").write_text(dumps(result) + "\n")
        (run_dir / "summary.txt").write_text(render(result) + f"\ngaps: {result['gaps']}\n")


def heading_twist(pose: list[float], twist: list[float]) -> tuple[float, float, float]:
    """World twist as the body sees it (x forward, y left), to compare with the commanded twist."""
    psi = yaw(pose[3:7])
    c, s = math.cos(psi), math.sin(psi)
    vx, vy = twist[0], twist[1]
    return c * vx + s * vy, -s * vx + c * vy, twist[5]


def build(ctx: NodeContext) -> Node:
    return Recorder(ctx)
