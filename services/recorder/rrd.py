"""Messages to Rerun archetypes, one `.rrd` per run, with a default layout saved in it.

Time series and link poses are buffered and sent with `send_columns` in batches: one log
call per scalar or pose per tick would cost more CPU than the whole control loop.

Besides `tick` and `sim_time` every row carries `wall_time`: when its publisher sent the
message (its Zenoh timestamp; for an event, the emitter's `wall_time`), or when the
recorder got it where there is no stamp. Fault latencies are measured on it, against the
wall time of a kill, since sim time says nothing about a hung process.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from services.sim.scene import Scene
from services.vehicle import Vehicle

FLUSH_ROWS = 400
FLUSH_EVERY_S = 0.5  # and at least this often: a killed recorder loses at most this much of the run
TRACK_EVERY_S = 0.3  # the paper's Fig. 4: a body point every 0.3 s


def blueprint(n_wheels: int) -> rrb.Blueprint:
    def series(name: str, leaf: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin="/", contents=[f"/wheels/{i}/{leaf}" for i in range(n_wheels)])

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="vehicle", origin="/world"),
                rrb.TextLogView(name="events", origin="/events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                series("slip ratio (eq. 6)", "slip"),
                rrb.TimeSeriesView(
                    name="v_ref vs v",
                    origin="/",
                    contents=[f"/wheels/{i}/{k}" for i in range(n_wheels) for k in ("v_ref", "v")],
                ),
                rrb.TimeSeriesView(
                    name="load tau and tau_out",
                    origin="/",
                    contents=[f"/wheels/{i}/{k}" for i in range(n_wheels) for k in ("tau", "tau_out")],
                ),
                rrb.TimeSeriesView(name="estimator: c and flags", origin="/estimator"),
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


class Series:
    """Rows of one entity waiting for the next send_columns: a scalar, or a link pose
    (x, y, z, qx, qy, qz, qw), per row."""

    def __init__(self) -> None:
        self.ticks: list[int] = []
        self.times: list[float] = []
        self.walls: list[float] = []
        self.values: list = []

    def add(self, tick: int, t: float, wall: float, value: float | list[float]) -> None:
        self.ticks.append(tick)
        self.times.append(t)
        self.walls.append(wall)
        self.values.append(value)

    def take(self) -> tuple[list[rr.TimeColumn], np.ndarray]:
        """The rows' time columns and values, emptied for the next batch."""
        indexes = [
            rr.TimeColumn("tick", sequence=np.asarray(self.ticks, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=np.asarray(self.times, dtype=np.float64)),
            rr.TimeColumn("wall_time", timestamp=np.asarray(self.walls, dtype=np.float64)),
        ]
        values = np.asarray(self.values, dtype=np.float64)
        for column in (self.ticks, self.times, self.walls, self.values):
            column.clear()
        return indexes, values


class RrdWriter:
    """`serve`: (ip, port) of a gRPC server hosted beside the file, for live viewers. It keeps at most
    `serve_memory` of the stream for late viewers and drops the oldest past that, so a slow or
    vanished viewer never blocks the recorder and the file gets every row either way."""

    def __init__(
        self,
        path: Path,
        run: str,
        vehicle: Vehicle,
        scene: dict,
        serve: tuple[str, int] | None = None,
        serve_memory: str = "256MiB",
    ) -> None:
        self.vehicle = vehicle
        self.rec = rr.RecordingStream("holostep", recording_id=run)
        sinks: list = [rr.FileSink(path)]
        if serve is not None:
            sinks.append(rr.GrpcServerSink(serve[0], serve[1], server_memory_limit=serve_memory))
        self.rec.set_sinks(*sinks, default_blueprint=blueprint(len(vehicle.wheels)))
        self.live = sinks[1].uri if serve is not None else None  # what a viewer connects to
        self.series: dict[str, Series] = {}
        self.poses_of: dict[str, Series] = {}
        self.rows = 0
        self.flushed_at = time.monotonic()
        self.wall: float | None = None  # the current message's send time; None: now
        self.track: list[list[float]] = []
        self.next_track_t = 0.0
        self._static_world(scene)

    # ---- static geometry -------------------------------------------------------------
    def _static_world(self, scene: dict) -> None:
        rec = self.rec
        box = Scene.model_validate(scene).step_box()
        if box is not None:
            centre, half = box
            rec.log(
                "world/step",
                rr.Boxes3D(centers=[centre], half_sizes=[half], colors=[[150, 150, 150]], fill_mode="solid"),
                static=True,
            )
        rec.log(
            "world/floor",
            rr.Boxes3D(centers=[[0, 0, -0.005]], half_sizes=[[4, 2, 0.005]], colors=[[90, 90, 90]]),
            static=True,
        )

    def link_geometry(self, names: list[str]) -> None:
        """Shapes in each multibody link's own frame, drawn once; poses then move them."""
        v, rec = self.vehicle, self.rec
        wheels = {w.name: w for w in v.wheels}
        links = {lk.name: lk for lk in v.links}
        for j, name in enumerate(names):
            path = f"world/vehicle/{j}_{name}"
            if name == "body":
                half = [s / 2 for s in v.body.size]
                rec.log(path, rr.Boxes3D(half_sizes=[half], colors=[[60, 120, 200]], fill_mode="solid"), static=True)
            elif name in wheels:
                w = wheels[name]
                rec.log(path, rr.Cylinders3D(lengths=[w.width], radii=[w.radius], colors=[[30, 30, 30]]), static=True)
            elif name in links:
                lk = links[name]
                tip = [lk.length * a for a in lk.arm]
                rec.log(path, rr.LineStrips3D([[[0, 0, 0], tip]], radii=[0.008], colors=[[220, 150, 40]]), static=True)

    # ---- per tick ----------------------------------------------------------------------
    def _time(self, tick: int, t: float) -> None:
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=t)

    def scalar(self, entity: str, tick: int, t: float, value: float) -> None:
        s = self.series.get(entity)
        if s is None:
            s = self.series[entity] = Series()
        s.add(tick, t, self.wall if self.wall is not None else time.time(), value)
        self.rows += 1
        if self.rows >= FLUSH_ROWS * 40 or time.monotonic() - self.flushed_at >= FLUSH_EVERY_S:
            self.flush()

    def poses(self, names: list[str], tick: int, t: float, poses: list[list[float]]) -> None:
        wall = self.wall if self.wall is not None else time.time()
        for j, (name, p) in enumerate(zip(names, poses, strict=False)):
            entity = f"world/vehicle/{j}_{name}"
            buf = self.poses_of.get(entity)
            if buf is None:
                buf = self.poses_of[entity] = Series()
            buf.add(tick, t, wall, p)
            self.rows += 1
        if t + 1e-9 >= self.next_track_t:
            self._time(tick, t)
            self.rec.set_time("wall_time", timestamp=wall)
            self.track.append(list(poses[0][:3]))
            self.next_track_t += TRACK_EVERY_S
            self.rec.log("world/track", rr.Points3D(self.track, radii=[0.01], colors=[[220, 40, 40]]))

    def text(
        self, tick: int | None, t: float | None, entity: str, text: str, level: str, wall: float | None = None
    ) -> None:
        if tick is not None:
            self._time(tick, t or 0.0)
        wall = wall if wall is not None else self.wall
        self.rec.set_time("wall_time", timestamp=wall if wall is not None else time.time())
        self.rec.log(entity, rr.TextLog(text, level=level.upper() if level != "critical" else "CRITICAL"))

    def static_text(self, entity: str, text: str, media_type: str = "text/markdown") -> None:
        self.rec.log(entity, rr.TextDocument(text, media_type=media_type), static=True)

    def flush(self) -> None:
        for entity, s in self.series.items():
            if s.ticks:
                indexes, values = s.take()
                self.rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=values))
        for entity, s in self.poses_of.items():
            if s.ticks:
                indexes, rows = s.take()
                columns = rr.Transform3D.columns(translation=rows[:, :3], quaternion=rows[:, 3:7])
                self.rec.send_columns(entity, indexes=indexes, columns=columns)
        self.rows = 0
        self.flushed_at = time.monotonic()

    def close(self) -> None:
        self.flush()
        self.rec.flush()
        self.rec.disconnect()


class NullWriter:
    """RrdWriter's interface writing nothing: for runs that need only their summary (the experiment's
    trials, thousands of them, whose recordings would fill the disk and cost a fifth of the time)."""

    wall: float | None = None
    live: str | None = None

    def __getattr__(self, name: str):
        if name in ("link_geometry", "scalar", "poses", "text", "static_text", "flush", "close"):
            return lambda *args, **kwargs: None
        raise AttributeError(name)
