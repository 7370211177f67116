"""The runtime with real processes and a real embedded Zenoh router, on the toy node set."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import zenoh

from schemas.codec import decode, encode
from schemas.messages import Event, SlipEstimate, WheelCommand
from stack.dataflow import Routes
from stack.session import open_client
from tests.helpers import ROOT, alive, holostep, pids, start_holostep, trajectory_hash, wait_for_line

TOY = "tests/compose/toy.yaml"
pytestmark = pytest.mark.slow


def test_lockstep_is_deterministic_and_equals_inprocess(tmp_path):
    hashes = []
    for name, session in (("up1", "client"), ("up2", "client"), ("peer", "peer")):
        res = holostep("up", TOY, "--set", f"router.session={session}", "--run-dir", str(tmp_path / name))
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        hashes.append(trajectory_hash(tmp_path / name))
    res = holostep("run", TOY, "--inprocess", "--run-dir", str(tmp_path / "in"))
    assert res.returncode == 0, res.stderr
    hashes.append(trajectory_hash(tmp_path / "in"))
    assert len(set(hashes)) == 1, hashes
    final = [(tmp_path / n / "summary.txt").read_text() for n in ("up1", "up2", "peer", "in")]
    assert len(set(final)) == 1
    for name in ("up1", "up2"):
        run = tmp_path / name
        assert set(pids(run)) == {"plant", "mixer", *(f"agent.{i}" for i in range(7))}
        assert json.loads((run / "router.json").read_text())["endpoints"][0].startswith("tcp/127.0.0.1:")
        assert (run / "logs" / "agent.3.log").stat().st_size > 0


def start_endless_toy(run, reap):
    """The toy set with no end of its own, started and running."""
    proc = start_holostep("up", TOY, "--set", "plant.ticks=10000000", "--run-dir", str(run))
    reap.append(proc)
    wait_for_line(proc, "run started")
    return proc


def test_sigkill_of_a_replica_stops_everything_within_2s(tmp_path, reap):
    run = tmp_path / "kill"
    proc = start_endless_toy(run, reap)
    time.sleep(0.5)
    children = pids(run)
    os.kill(children["agent.3"], signal.SIGKILL)
    killed = time.monotonic()
    rest, _ = proc.communicate(timeout=10)
    elapsed = time.monotonic() - killed
    assert proc.returncode not in (0, None)
    assert "agent.3" in rest and "SIGKILL" in rest
    assert elapsed < 2.0, f"launcher took {elapsed:.2f} s"
    assert [n for n, pid in children.items() if alive(pid)] == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_to_the_launcher_leaves_no_orphans(tmp_path, reap, sig):
    run = tmp_path / "sig"
    proc = start_endless_toy(run, reap)
    children = pids(run)
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 130, out[-2000:]
    assert "interrupted" in out
    assert [n for n, pid in children.items() if alive(pid)] == []


def test_sigkill_of_the_launcher_takes_the_children_down(tmp_path, reap):
    run = tmp_path / "launcher-kill"
    proc = start_endless_toy(run, reap)
    children = pids(run)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 8  # SIGTERM by PR_SET_PDEATHSIG, then at most the runner's 3 s grace
    while time.monotonic() < deadline and any(alive(p) for p in children.values()):
        time.sleep(0.05)
    assert [n for n, pid in children.items() if alive(pid)] == []


def test_malformed_payloads_are_rejected_counted_and_the_node_keeps_stepping(tmp_path, reap):
    run = tmp_path / "bad"
    proc = start_holostep("up", TOY, "--set", "plant.ticks=1500", "--run-dir", str(run))
    reap.append(proc)
    wait_for_line(proc, "run started")
    endpoints = json.loads((run / "router.json").read_text())["endpoints"]
    session = open_client(endpoints)
    rejected: dict[tuple[str, str], int] = {}
    finished = []

    def on_event(sample: zenoh.Sample) -> None:
        event = decode(sample.payload.to_bytes(), sample.encoding, Event)
        if event.kind == "input.rejected" and event.source == "agent.3":
            key = event.data["key"].rsplit("/", 2)[-2:]
            rejected[("/".join(key), event.source)] = event.data["count"]
        if event.kind == "run.finished":
            finished.append(event)

    sub = session.declare_subscriber("holostep/toy/event/**", on_event)
    good_cmd, cmd_enc = encode(WheelCommand(tick=0, wheel=3, torque=1.0, v_ref=0.0, v=0.0, tau=1.0))
    bad = [
        (b"{not json", "application/json;holostep.WheelStates/1"),
        (b'{"tick": 1}', "application/json;holostep.WheelStates/1"),
        (b'{"tick":1,"t":0,"angle":[0],"omega":[0],"load":[0]}', "application/json;holostep.WheelStates/9"),
        (good_cmd, str(cmd_enc)),  # a well-formed message of the wrong type
        (b"\x00\xff" * 50, "application/octet-stream"),
    ]
    per_key = 20
    # no declared dataflow: every key travels to every node
    state, gain = (f"holostep/toy/{Routes().wire(k)}" for k in ("wheels/state", "toy/gain"))
    for key, bad_for_key in ((state, bad), (gain, bad)):
        for n in range(per_key):
            payload, enc = bad_for_key[n % len(bad_for_key)]
            session.put(key, payload, encoding=zenoh.Encoding(enc))
    # a SlipEstimate with c out of range must be refused too
    ok_gain, gain_enc = encode(SlipEstimate(tick=0, method="x", e=[], cond1=[], cond2=[], c_i=[], c=0.5))
    session.put(gain, ok_gain.replace(b'"c":0.5', b'"c":7.0'), encoding=gain_enc)
    out, _ = proc.communicate(timeout=120)
    sub.undeclare()
    session.close()
    assert proc.returncode == 0, out[-3000:]
    assert rejected.get(("wheels/state", "agent.3")) == per_key
    assert rejected.get(("toy/gain", "agent.3")) == per_key + 1
    assert finished and finished[0].data["ok"]


def test_the_in_process_runtime_imports_nothing_of_zenoh():
    """The reference run composes nodes without a transport; importing Zenoh there would hide a
    dependency of the twin on the thing it is the twin of."""
    code = "import sys, stack.inprocess; sys.exit('zenoh' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_a_realtime_run_counts_late_periods_and_skipped_triggers_per_node(tmp_path):
    """Degrading is visible: each node's stats and the summary say how often it ran late; the counts
    depend on the host, so the test checks that they are there and agree, not what they are."""
    sets = ["--set", "mode=realtime", "--set", "supervisor.duration_s=1.0"]
    res = holostep("up", "compose/flat.yaml", *sets, "--run-dir", str(tmp_path))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    rt = json.loads((tmp_path / "summary.json").read_text())["realtime"]
    stepping = {"sim", "estimator", "supervisor", *(f"drive.{i}" for i in range(7))}
    assert stepping <= set(rt["per_node"]), rt
    for node in stepping:
        stats = json.loads((tmp_path / "stats" / f"{node}.json").read_text())
        assert rt["per_node"][node] == {"missed": stats["missed"], "skipped": stats["skipped"]}, node
    assert rt["missed"] == sum(v["missed"] for v in rt["per_node"].values())
    assert "realtime:" in (tmp_path / "summary.txt").read_text()
