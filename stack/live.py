"""`holostep up --serve / --web / --view`: a run watched live while it is recorded.

The stream is served by the set's watcher services (the dataflow's `watchers`: they see every
node's outputs), which take `serve: IP:PORT` and `web_port` settings; the stack only picks the
address and says where to connect. It binds to loopback unless the operator names an address: a
served stream carries the whole run to whoever connects, and has no login (docs/telemetry.md says
how to reach it from another machine over SSH).
"""

from __future__ import annotations

import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from stack import dataflow
from stack.children import die_with_parent
from stack.compose import Compose, service_role

LOOPBACK = "127.0.0.1"


class LiveError(Exception):
    """A --serve/--web/--view the set cannot do: exit 2."""


def free_port(ip: str = LOOPBACK) -> int:
    with socket.socket() as s:
        s.bind((ip, 0))
        return s.getsockname()[1]


def split_address(text: str) -> tuple[str, int]:
    """`IP:PORT` as (ip, port); ValueError for anything else."""
    ip, _, port = text.rpartition(":")
    ipaddress.ip_address(ip)
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"port {port} out of range")
    return ip, int(port)


def address(arg: str | None) -> str:
    """`IP:PORT`, `PORT` or nothing (loopback, a free port) as `IP:PORT`."""
    if not arg:
        return f"{LOOPBACK}:{free_port()}"
    text = arg if ":" in arg else f"{LOOPBACK}:{arg}"
    try:
        split_address(text)
    except ValueError:
        raise LiveError(f"--serve {arg}: expected IP:PORT or PORT, e.g. 127.0.0.1:9877") from None
    return text


def watchers(compose: Compose) -> list[str]:
    """The services that can serve the stream: those whose role the dataflow declares a watcher."""
    if compose.dataflow is None:
        return []
    roles = set(dataflow.load_flow(compose.dataflow).watchers)
    return [name for name in compose.services if service_role(compose, name) in roles]


def sets(compose: Compose, serve: str | None, web: int | None) -> list[str]:
    """The `--set`s that make the watchers serve at `serve` (and the web viewer on `web`)."""
    names = watchers(compose)
    if not names:
        raise LiveError(f"{compose.source}: no service records the run (no watcher in its dataflow) to serve it live")
    out = []
    for name in names:
        out.append(f"{name}.serve={serve}")
        if web is not None:
            out.append(f"{name}.web_port={web}")
    return out


def url(serve: str) -> str:
    return f"rerun+http://{serve}/proxy"


def spawn_viewer(serve: str) -> subprocess.Popen | None:
    """A Rerun viewer connected to the served stream; it retries until the recorder serves. It
    outlives the run on purpose (a person is looking at it). None if no viewer is installed."""
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        return None
    return subprocess.Popen(
        [exe, "--connect", url(serve)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def serve_file(path: Path, serve: str, web: int | None) -> int:
    """`holostep inspect FILE --serve/--web`: a finished recording served as a live run is, by Rerun's
    own CLI, until Ctrl-C or SIGTERM; the server is stopped by its PID either way. Its exit code."""
    ip, port = split_address(serve)
    cmd = [_rerun_binary(), str(path), "--bind", ip, "--port", str(port)]
    # --serve-web hosts the gRPC server too (--web-viewer would also open a browser here)
    cmd += ["--serve-grpc"] if web is None else ["--serve-web", "--web-viewer-port", str(web)]
    env = {**os.environ, "RUST_LOG": "warn"}  # its own errors (a port in use) still reach the terminal
    server = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=env, preexec_fn=die_with_parent
    )
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        while not (_listening(ip, port) and (web is None or _listening(ip, web))):
            if server.poll() is not None:
                print(f"holostep: rerun could not serve {path} at {serve} (exit {server.returncode})", file=sys.stderr)
                return 1
            time.sleep(0.05)
        say = sys.stderr  # stdout holds the summary, which --json makes one object
        print(f"holostep: serving {path} until Ctrl-C", file=say, flush=True)
        print(f"holostep: live: rerun --connect {url(serve)}", file=say, flush=True)
        if web is not None:
            print(f"holostep: live in a browser: http://{ip}:{web}/?url={url(serve)}", file=say, flush=True)
        return server.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if server.poll() is None:
            server.terminate()
            try:
                server.wait(timeout=5)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def _listening(ip: str, port: int) -> bool:
    try:
        with socket.create_connection((ip, port), timeout=0.5):
            return True
    except OSError:
        return False


def _rerun_binary() -> str:
    """The viewer binary itself, not the `rerun` entry point that runs it as a child, so a stop by
    PID reaches the server."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")
