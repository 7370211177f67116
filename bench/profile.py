"""Where each node's CPU goes per tick: py-spy attached to every process of a running set.

`holostep up compose/flat.yaml` (11 processes and the launcher's router) runs a drive mission; once
it has run --warmup s, `py-spy record --nonblocking --gil` samples every node for --seconds at --rate
Hz, and /proc gives each process's CPU over the same window. A sample counts only while a thread
holds the GIL, so it is Python running (a wait or a call that releases the GIL is not); a node's
CPU that no sample accounts for was spent on Zenoh's own (Rust) threads or in native code with the
GIL released. Each Python sample is put in the first category its stack matches
(CATEGORIES). Ticks in the window come from the run's mean rate, "run started" to "run finished".
Prints one JSON object. Needs root (or ptrace rights) for py-spy.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose/flat.yaml"
TCK = os.sysconf("SC_CLK_TCK")
# (category, what a frame must be: (file suffix, function names)); the first that any frame matches
CATEGORIES = (
    ("step", ("services/", ("step", "_step"))),
    ("observe (on_message)", ("services/", ("on_message",))),
    ("publish (encode, put)", ("stack/runner.py", ("publish", "_flush_telemetry", "_resend"))),
    ("receive (decode, gate)", ("stack/runner.py", ("callback", "_on_telemetry", "_on_watch", "_on_token"))),
    ("events", ("stack/runner.py", ("_send_events", "emit"))),
    ("loop (wait, take)", ("stack/runner.py", ("_loop", "_await_tick", "run", "_wait_start"))),
)


def category(frames: list[tuple[str, str]]) -> str:
    for name, (suffix, functions) in CATEGORIES:
        if any(f.rsplit(".", 1)[-1] in functions and suffix in path for f, path in frames):
            return name
    return "other"


def parse(raw: str) -> tuple[Counter, Counter, int]:
    """py-spy's raw (collapsed) stacks: samples per category, per innermost frame of our code, and in all."""
    cats: Counter = Counter()
    own: Counter = Counter()
    total = 0
    for line in raw.splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack:
            continue
        n = int(count)
        frames = []
        for frame in stack.split(";"):
            func, _, where = frame.partition(" (")
            frames.append((func, where.rstrip(")").rsplit(":", 1)[0]))
        cats[category(frames)] += n
        ours = [f"{p.split(str(ROOT) + '/', 1)[-1]}:{f}" for f, p in frames if str(ROOT) in p and "/.venv/" not in p]
        own[ours[-1] if ours else "(outside the project)"] += n
        total += n
    return cats, own, total


def cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def profile(pids: dict[str, int], seconds: float, rate: int, out: Path) -> tuple[dict[str, int], dict[str, Path]]:
    """py-spy on every pid at once; the /proc CPU (clock ticks) each spent over the same window."""
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    files = {node: out / f"{node}.txt" for node in pids}
    before = {node: cpu_ticks(pid) for node, pid in pids.items()}
    procs = [
        subprocess.Popen(
            [spy, "record", "--pid", str(pid), "--duration", f"{seconds:g}", "--rate", str(rate), "--format", "raw"]
            + ["--full-filenames", "--nonblocking", "--gil", "--output", str(files[node])],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for node, pid in pids.items()
    ]
    time.sleep(seconds)
    used = {node: cpu_ticks(pid) - before[node] for node, pid in pids.items()}
    for p in procs:
        p.wait(timeout=30)
    return used, files


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--control-hz", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=15.0, help="the sampled window")
    ap.add_argument("--warmup", type=float, default=3.0, help="s after the run started before sampling")
    ap.add_argument("--rate", type=int, default=50, help="py-spy samples per second per process")
    ap.add_argument("--keep", help="keep py-spy's raw stacks in this directory")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="an override, as for up")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="holostep-profile-"))
    out = Path(args.keep) if args.keep else tmp / "spy"
    out.mkdir(parents=True, exist_ok=True)
    run_dir = tmp / "run"
    # long enough for warm-up, window and shutdown at the slowest lockstep rate seen here (~100 ticks/s)
    mission_s = 4 * (args.warmup + args.seconds) * (1.0 if args.mode == "realtime" else args.control_hz / 100)
    sets = [f"mode={args.mode}", f"rates.control_hz={args.control_hz}", f"supervisor.duration_s={mission_s:g}"]
    sets += args.set
    cmd = [sys.executable, "-m", "stack.cli", "up", str(COMPOSE), "--run-dir", str(run_dir)]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    started = finished = None
    result: dict = {}

    def sample() -> None:
        time.sleep(args.warmup)
        pids = {**json.loads((run_dir / "processes.json").read_text()), "launcher (router)": proc.pid}
        used, files = profile(pids, args.seconds, args.rate, out)
        result.update(used=used, files=files)
        proc.send_signal(2)  # the window is all we need: Ctrl-C, a clean stop

    sampler = threading.Thread(target=sample)
    for line in proc.stdout:
        if "run started" in line and started is None:
            started = time.perf_counter()
            sampler.start()
        elif ("run finished" in line or "interrupted" in line) and finished is None:
            finished = time.perf_counter()
    proc.wait()
    sampler.join()
    steps = json.loads((run_dir / "stats" / "sim.json").read_text())["steps"]
    tick_rate = steps / (finished - started)
    window_ticks = tick_rate * args.seconds
    nodes = {}
    for node, used in sorted(result["used"].items()):
        raw = result["files"][node].read_text() if result["files"][node].is_file() else ""
        cats, own, total = parse(raw)
        nodes[node] = {
            "cpu_ms_per_tick": round(1000 * used / TCK / window_ticks, 3),
            "python_ms_per_tick": round(1000 * total / args.rate / window_ticks, 3),
            "python_share": {c: round(n / total, 3) for c, n in cats.most_common()} if total else {},
            "top": [[where, round(n / total, 3)] for where, n in own.most_common(4)] if total else [],
        }
    total_cpu = sum(n["cpu_ms_per_tick"] for n in nodes.values())
    print(
        json.dumps(
            {
                "mode": args.mode,
                "sets": args.set,
                "control_hz": args.control_hz,
                "ticks_per_s": round(tick_rate, 1),
                "window_s": args.seconds,
                "py_spy_rate_hz": args.rate,
                "cpu_ms_per_tick_all": round(total_cpu, 3),
                "nodes": nodes,
            },
            indent=1,
        )
    )
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
