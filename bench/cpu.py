"""CPU time per control tick, per process, of the whole default set in lockstep beside its raw
Zenoh twin, measured in one run, alternating, medians of --reps.

Ticks per second say how fast a run went on a shared machine; CPU per tick says where the time
went, which is what a faster runtime has to take away. Every process of a run is sampled from
/proc (user + system time) every --every s; the figure is the CPU spent between two samples in
the run's steady middle (--skip s after its first tick, --skip s before its last), divided by the
ticks in that stretch at the run's own mean rate. The router: holostep's lives in the launcher,
the twin's in this process (less the sampling thread's own CPU). The twin has no control rate:
at each rate it is measured again, the same runs.
Prints one JSON line per control rate.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

import lockstep

from stack.compose import load

TCK = os.sysconf("SC_CLK_TCK")
Sample = tuple[float, dict[int, tuple[str, int]]]  # perf_counter, pid -> (role, CPU clock ticks)


def role_of(cmdline: list[str]) -> str | None:
    """`stack.worker RUN SERVICE INDEX` and `raw_twin.py ROLE INDEX ...` as SERVICE.INDEX; the
    launcher as the router it hosts; anything else is not part of a run."""
    if "stack.worker" in cmdline:
        at = cmdline.index("stack.worker")
        return f"{cmdline[at + 2]}.{cmdline[at + 3]}"
    twin = [a for a in cmdline if a.endswith("raw_twin.py")]
    if twin:
        at = cmdline.index(twin[0])
        return f"{cmdline[at + 1]}.{cmdline[at + 2]}"
    if "stack.cli" in cmdline:
        return "router"
    return None


def snapshot(with_self: bool) -> dict[int, tuple[str, int]]:
    """CPU so far of every process of the run: this process's descendants that have a role."""
    me = os.getpid()
    stats: dict[int, list[str]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stats[int(d)] = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
    children: dict[int, list[int]] = {}
    for pid, fields in stats.items():
        children.setdefault(int(fields[1]), []).append(pid)
    # this process's CPU without the sampling thread's own (this call runs on it)
    own = sum(os.times()[:2]) - time.thread_time()
    out = {me: ("router", round(own * TCK))} if with_self else {}
    todo = list(children.get(me, []))
    while todo:
        pid = todo.pop()
        todo.extend(children.get(pid, []))
        try:
            role = role_of(Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0"))
        except OSError:
            continue
        if role is not None:
            out[pid] = (role, int(stats[pid][11]) + int(stats[pid][12]))
    return out


class Sampler:
    """A thread taking snapshots until stopped."""

    def __init__(self, every: float, with_self: bool) -> None:
        self.every = every
        self.with_self = with_self  # the twin's router runs in this process
        self.samples: list[Sample] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.samples.append((time.perf_counter(), snapshot(self.with_self)))
            self._stop.wait(self.every)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def per_tick(samples: list[Sample], ticks: int, started: float, finished: float, skip: float) -> dict[str, float]:
    """CPU ms per tick for each role, between the first sample after started + skip and the last
    before finished - skip."""
    inside = [s for s in samples if started + skip <= s[0] <= finished - skip]
    if len(inside) < 2:
        raise SystemExit(f"bench/cpu.py: a run of {finished - started:.1f} s is too short for --skip {skip:g}")
    (t0, a), (t1, b) = inside[0], inside[-1]
    ticks_inside = ticks / (finished - started) * (t1 - t0)
    out: dict[str, float] = {}
    for pid, (role, cpu) in b.items():
        if pid in a:
            out[role] = out.get(role, 0.0) + (cpu - a[pid][1]) * 1000 / TCK / ticks_inside
    return out


def medians(runs: list[dict[str, float]]) -> dict[str, float]:
    roles = sorted({r for run in runs for r in run})
    out = {r: round(statistics.median(run.get(r, 0.0) for run in runs), 3) for r in roles}
    out["total"] = round(statistics.median(sum(run.values()) for run in runs), 3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="1000", help="control rates to measure, Hz")
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated seconds per holostep run")
    ap.add_argument("--twin-ticks", type=int, default=4000, help="ticks per raw twin run")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--every", type=float, default=0.2, help="sampling period, s")
    ap.add_argument("--skip", type=float, default=1.0, help="left out at each end of a run, s")
    args = ap.parse_args()
    compose = load(lockstep.COMPOSE)
    session, batch = compose.router.session, compose.rates.telemetry_ticks
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        for hz in (int(r) for r in args.rates.split(",")):
            hs, raws, h_rates, r_rates = [], [], [], []
            for _ in range(args.reps):
                with Sampler(args.every, with_self=False) as s:
                    ticks, started, finished, _ = lockstep.holostep_run(hz, args.seconds, session, tmp)
                hs.append(per_tick(s.samples, ticks, started, finished, args.skip))
                h_rates.append(ticks / (finished - started))
                with Sampler(args.every, with_self=True) as s:
                    ticks, started, finished = lockstep.raw_run(args.twin_ticks, session, batch)
                raws.append(per_tick(s.samples, ticks, started, finished, args.skip))
                r_rates.append(ticks / (finished - started))
            h, r = medians(hs), medians(raws)
            print(
                json.dumps(
                    {
                        "control_hz": hz,
                        "session": session,
                        "holostep_ticks_per_s": round(statistics.median(h_rates), 1),
                        "raw_zenoh_ticks_per_s": round(statistics.median(r_rates), 1),
                        "holostep_cpu_ms_per_tick": h,
                        "raw_cpu_ms_per_tick": r,
                        "holostep_over_raw_cpu": round(h["total"] / r["total"], 2),
                        "reps": args.reps,
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
