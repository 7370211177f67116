"""Watching a run live: `holostep up --serve` streams it from a gRPC server in the recorder while the
file is written. A real Rerun client (the `rerun` CLI, saving what it hears) connects mid-run and
is killed mid-run; what it got, and the run's own file, are read back."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import time
import urllib.request
from collections import Counter
from pathlib import Path

import pytest
import rerun.chunk as rc
import rerun_cli

from stack.compose import load
from stack.live import free_port, sets
from tests.helpers import holostep, start_holostep, wait_for_line

# the binary itself, not the `rerun` entry point, which runs it as a child: a kill must reach the client
RERUN = str(Path(rerun_cli.__file__).parent / "rerun")
FLAT = "compose/flat.yaml"


def rows(path: Path, last_tick: int | None = None) -> Counter:
    """Rows per entity of a recording (a live client's file may lack its footer), up to a tick."""
    out: Counter = Counter()
    for chunk in rc.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if last_tick is not None and "tick" in batch.schema.names:
            out[str(chunk.entity_path)] += sum(t is None or t <= last_tick for t in batch.column("tick").to_pylist())
        else:
            out[str(chunk.entity_path)] += batch.num_rows
    return out


def _client(url: str, heard: Path) -> subprocess.Popen:
    """A real Rerun client: the viewer binary saving what it hears, with no window."""
    return subprocess.Popen(
        [RERUN, url, "--save", str(heard), "--port", str(free_port())],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.mark.slow  # a 6 s realtime run
def test_a_served_run_reaches_a_client_before_it_ends_and_a_killed_client_costs_the_file_nothing(tmp_path, reap):
    port = free_port()
    run = tmp_path / "run"
    proc = start_holostep(
        "up", FLAT, "--set", "mode=realtime", "--set", "supervisor.duration_s=6", "--serve", f"127.0.0.1:{port}",
        "--run-dir", str(run),
    )  # fmt: skip
    reap.append(proc)
    said = wait_for_line(proc, "run started")
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    assert any(f"rerun --connect {url}" in line for line in said), said  # printed at start
    heard = tmp_path / "client.rrd"
    client = _client(url, heard)
    reap.append(client)
    time.sleep(2.5)  # mid-run: the run goes on for 6 s of wall time
    still_running = proc.poll() is None
    client.send_signal(signal.SIGKILL)  # a viewer that vanishes mid-run
    client.wait(timeout=10)
    out, _ = proc.communicate(timeout=120)
    assert still_running and proc.returncode == 0, out[-3000:]
    got, full = rows(heard), rows(run / "recording.rrd")
    slip = [e for e in got if e.startswith("/wheels/") and e.endswith("/slip")]
    vehicle = [e for e in got if e.startswith("/world/") and e in full]
    assert len(slip) == 7 and all(0 < got[e] < full[e] for e in slip), {e: (got[e], full[e]) for e in slip}
    assert vehicle and any(got[e] > 1 for e in vehicle), vehicle  # the 3D vehicle, moving
    checked = subprocess.run([RERUN, "rrd", "verify", str(run / "recording.rrd")], capture_output=True, text=True)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["gaps"] == 0 and summary["finished"], summary


def test_a_served_run_records_what_an_unserved_one_does(tmp_path):
    """Lockstep, so the two runs are the same run: the file's entities, counts and hash must be too."""
    args = ["up", FLAT, "--set", "supervisor.duration_s=0.5"]
    plain = holostep(*args, "--run-dir", str(tmp_path / "plain"))
    served = holostep(*args, "--serve", "--run-dir", str(tmp_path / "served"))
    assert plain.returncode == 0 and served.returncode == 0, served.stdout[-2000:] + served.stderr[-2000:]
    assert "holostep: live: rerun --connect rerun+http://127.0.0.1:" in served.stdout
    files = [tmp_path / d / "recording.rrd" for d in ("plain", "served")]
    inspected = [json.loads(holostep("inspect", str(f), "--json").stdout) for f in files]
    for key in ("trajectory_hash", "ticks", "gaps"):
        assert inspected[0][key] == inspected[1][key], key
    # the same entities and rows over the run's ticks; after its end the plant goes on for a few
    # ticks while the set stops in order, as many in one run as in another (202 or 205 wheel states).
    # Events are the host's as much as the run's (a lockstep re-send on a loaded host is one more:
    # 16 against 17, seen in CI), so they are left out.
    last = inspected[0]["ticks"] - 2  # the last tick's estimate may come after the recorder closes (201 or 200)
    a, b = (Counter({e: n for e, n in rows(f, last).items() if e != "/events"}) for f in files)
    assert a == b, {e: (a[e], b[e]) for e in set(a) | set(b) if a[e] != b[e]}
    keys = [{k for k in inspected[i]["messages"] if not k.startswith("event/")} for i in (0, 1)]
    assert keys[0] == keys[1], keys


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--serve", "nowhere:x"], "--serve nowhere:x: expected IP:PORT or PORT"),
        (["--serve", "127.0.0.1:99999"], "--serve 127.0.0.1:99999: expected IP:PORT or PORT"),
        (["--serve", "--set", "recorder.file=null"], "serve needs file"),
    ],
)
def test_a_live_stream_it_cannot_serve_is_one_line_exit_2(args, says, tmp_path):
    res = holostep("up", FLAT, *args, "--run-dir", str(tmp_path))
    assert res.returncode == 2, res.stdout[-1000:] + res.stderr[-1000:]
    assert says in res.stderr, res.stderr


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_inspect_serves_a_finished_recording_in_full_until_it_is_stopped(tmp_path, reap):
    """`holostep inspect FILE --web`: the recording's every row reaches a client of the gRPC server,
    the web viewer's page is served, and a SIGTERM to holostep stops the server with it."""
    run = tmp_path / "run"
    res = holostep("up", FLAT, "--set", "supervisor.duration_s=0.5", "--run-dir", str(run))
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    grpc, web = free_port(), free_port()
    proc = start_holostep("inspect", str(run / "recording.rrd"), "--serve", str(grpc), "--web", str(web))
    reap.append(proc)
    said = wait_for_line(proc, "live in a browser")
    url = f"rerun+http://127.0.0.1:{grpc}/proxy"
    assert any(f"rerun --connect {url}" in line for line in said), said
    with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=30) as page:
        assert page.status == 200
    heard = tmp_path / "client.rrd"
    client = _client(url, heard)
    reap.append(client)
    full = rows(run / "recording.rrd")
    got: Counter = Counter()
    deadline = time.monotonic() + 120  # a count to wait on, with a bound so a broken server fails
    while got != full and time.monotonic() < deadline and client.poll() is None:
        time.sleep(0.2)
        with contextlib.suppress(Exception):  # the client may be mid-write
            got = rows(heard)
    client.kill()
    client.wait(timeout=10)
    assert got == full, {e: (got[e], full[e]) for e in set(got) | set(full) if got[e] != full[e]}
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0
    assert not _listening(grpc) and not _listening(web)  # the server went with it


@pytest.mark.parametrize("path", sorted(str(p) for p in Path("compose").glob("*.yaml")))
def test_every_shipped_set_can_be_served_live_and_the_settings_validate(path):
    """The hardware sets too: their recorder is the same service, so --serve/--web reach it."""
    compose = load(path)
    asked = sets(compose, "127.0.0.1:9877", 9090)
    assert asked == ["recorder.serve=127.0.0.1:9877", "recorder.web_port=9090"], asked
    served = load(path, asked)
    assert served.services["recorder"].settings["serve"] == "127.0.0.1:9877"
