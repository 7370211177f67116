"""How many messages per second the recorder writes to its .rrd with no gap.

A real recorder process (stack.worker) behind a real embedded router; this script
publishes a default run's traffic per tick (the wheel states, the references, 7 commands,
an estimate, a body state with link poses, a status) as fast as it goes, in the
telemetry batches the nodes send (one per node per `rates.telemetry_ticks` ticks),
with blocking congestion control, so a recorder that falls behind slows the publisher
instead of losing messages: the publish rate is the rate the recorder keeps up with.
Then it stops the recorder and reads its summary back: every message counted and 0
gaps. Prints one JSON object: medians over --reps repetitions.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from schemas.codec import encode, encode_batch
from schemas.messages import (
    BodyState,
    RunInfo,
    SlipEstimate,
    SupervisorStatus,
    WheelCommand,
    WheelReferences,
    WheelStates,
)
from stack import keys
from stack.compose import load
from stack.node import SeqStamper
from stack.runner import SEQ
from stack.session import open_router

ROOT = Path(__file__).resolve().parents[1]
N = 7


def tick_messages(k: int, t: float) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = [
        ("wheels/state", WheelStates(tick=k, t=t, angle=[0.1 * k] * N, omega=[1.0] * N, load=[0.5] * N)),
        ("wheels/ref", WheelReferences(tick=k, v_ref=[0.25] * N)),
    ]
    for i in range(N):
        out.append((f"wheel/{i}/command", WheelCommand(tick=k, wheel=i, torque=0.5, v_ref=0.25, v=0.24, tau=0.5)))
    out.append(
        (
            "slip/estimate",
            SlipEstimate(
                tick=k, method="proposed", e=[0.0] * N, cond1=[False] * N, cond2=[False] * N, c_i=[1.0] * N, c=1.0
            ),
        )
    )
    pose = [0.01 * k, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0]
    out.append(
        (
            "body/state",
            BodyState(
                tick=k,
                t=t,
                link_angles=[0.0, 0.0],
                pitch=0.0,
                roll=0.0,
                pose=pose,
                twist=[0.25, 0, 0, 0, 0, 0],
                link_poses=[pose] * 12,
                contact_forces=[30.0] * N,
                slip_ratio=[0.01] * N,
            ),
        )
    )
    out.append(("supervisor/status", SupervisorStatus(tick=k, t=t, phase="driving", distance=0.01 * k)))
    return out


def source_of(rel: str) -> str:
    """The node that publishes a key in the default set."""
    if rel.endswith("/command"):
        return f"drive.{rel.split('/')[1]}"
    if rel.endswith("/ref") or rel.startswith("supervisor/"):
        return "supervisor"
    return "estimator" if rel.startswith("slip/") else "sim"


def cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def wait_idle(pid: int, quiet_polls: int = 4, poll_s: float = 0.05) -> float:
    """When the recorder stopped burning CPU: the moment its backlog was drained."""
    last, last_change, quiet = cpu_ticks(pid), time.perf_counter(), 0
    while quiet < quiet_polls:
        time.sleep(poll_s)
        now = cpu_ticks(pid)
        if now != last:
            last, last_change, quiet = now, time.perf_counter(), 0
        else:
            quiet += 1
    return last_change


def one_rep(ticks: int, workdir: Path) -> dict:
    compose = load(ROOT / "compose/step125.yaml")
    compose = compose.model_copy(update={"services": {"recorder": compose.services["recorder"]}})
    run_dir = workdir
    run_dir.mkdir(parents=True, exist_ok=True)
    session, endpoint = open_router()
    (run_dir / "compose.json").write_text(compose.model_dump_json())
    (run_dir / "router.json").write_text(json.dumps({"endpoints": [endpoint]}))
    robot = compose.robot_name
    ready = []
    token = session.liveliness().declare_subscriber(
        keys.absolute(robot, f"{keys.NODE_TOKENS}/**"), lambda s: ready.append(s), history=True
    )
    proc = subprocess.Popen([sys.executable, "-m", "stack.worker", str(run_dir), "recorder", "0"], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while not ready and time.monotonic() < deadline:
            time.sleep(0.05)
        stamp = SeqStamper()
        pubs: dict[str, zenoh.Publisher] = {}
        payloads = []
        every = compose.rates.telemetry_ticks
        pending: dict[str, list] = {}
        for k in range(ticks):
            for rel, msg in tick_messages(k, k / 200):
                entry = (rel, stamp(rel), time.time(), type(msg), encode(msg)[0])
                pending.setdefault(source_of(rel), []).append(entry)
            if (k + 1) % every == 0 or k == ticks - 1:
                for source, entries in pending.items():
                    payload, enc = encode_batch(source, entries)
                    payloads.append((keys.absolute(robot, f"{keys.TELEMETRY}/{source}"), payload, enc))
                pending = {}
        info = RunInfo(run="bench", robot=robot, mode="lockstep", seed=0, control_hz=200, nodes=["recorder"])
        start_payload, start_enc = encode(info)
        session.put(keys.absolute(robot, keys.RUN_START), start_payload, encoding=start_enc)
        t0 = time.perf_counter()
        for key, payload, enc in payloads:
            pub = pubs.get(key)
            if pub is None:
                pub = pubs[key] = session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
                )
            pub.put(payload, encoding=enc, attachment=SEQ.pack(stamp(key)))
        sent_s = time.perf_counter() - t0
        drained_s = wait_idle(proc.pid) - t0
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        token.undeclare()
        session.close()
    summary = json.loads((run_dir / "summary.json").read_text())
    recorded = sum(v for k, v in summary["messages"].items() if not k.startswith(("event/", "run/")))
    sent = ticks * len(tick_messages(0, 0.0))
    return {
        "sent": sent,
        "batches": len(payloads),
        "recorded": recorded,
        "gaps": summary["gaps"],
        "publish_msgs_per_s": sent / sent_s,
        "recorded_msgs_per_s": recorded / drained_s,
        "rrd_bytes": (run_dir / "recording.rrd").stat().st_size,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000, help="ticks of traffic per repetition (12 messages each)")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    reps = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.reps):
            reps.append(one_rep(args.ticks, Path(tmp) / f"rep{r}"))
            print(f"rep {r}: {reps[-1]}", file=sys.stderr)
    print(
        json.dumps(
            {
                "messages_per_tick": len(tick_messages(0, 0.0)),
                "ticks": args.ticks,
                "reps": args.reps,
                "sent": reps[0]["sent"],
                "batches": reps[0]["batches"],
                "all_recorded": all(r["recorded"] == r["sent"] for r in reps),
                "gaps": max(r["gaps"] for r in reps),
                "median_publish_msgs_per_s": statistics.median(r["publish_msgs_per_s"] for r in reps),
                "median_recorded_msgs_per_s": statistics.median(r["recorded_msgs_per_s"] for r in reps),
                "median_rrd_bytes": statistics.median(r["rrd_bytes"] for r in reps),
            }
        )
    )


if __name__ == "__main__":
    main()
