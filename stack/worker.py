"""One service replica as its own OS process: `python -m stack.worker RUN_DIR SERVICE INDEX`.

The launcher has already validated everything, so a failure here is a bug or a
crash, and it is reported as a critical event before the process exits non-zero.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from pathlib import Path

from stack import keys, logs, privileges, realtime, security
from stack.compose import Compose, build_node, finishers, owned_keys, routes
from stack.node import NodeStartError
from stack.runner import NodeRunner, runner_for
from stack.session import open_node

log = logging.getLogger("holostep.worker")


def write_stats(run_dir: Path, runner: NodeRunner) -> None:
    """`<run-dir>/stats/<node>.json`: what a bench or a post-mortem reads without the recording."""
    stats = runner.stats
    received = {keys.relative(runner.robot, k): n for k, n in sorted(stats.received.items())}
    data = {
        "steps": stats.steps,
        "received": received,
        "rejected": stats.rejected,
        "faults": stats.faults,
        "resent": stats.resent,
        "missed": stats.missed,
        "skipped": stats.skipped,
    }
    if runner.loop is not None:
        data["loop_latency"] = runner.loop.summary()
    path = stats_path(run_dir, runner.node_id)
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


def stats_path(run_dir: Path, node_id: str) -> Path:
    return run_dir / "stats" / f"{node_id}.json"


def _router_endpoints(run_dir: Path, timeout_s: float) -> list[str]:
    """router.json is there from the start, except under --secure, where the router opens
    once every node has declared its keys."""
    path = run_dir / "router.json"
    deadline = time.monotonic() + timeout_s
    while not path.is_file():
        if time.monotonic() > deadline:
            raise SystemExit(f"no {path} within {timeout_s:g} s")
        time.sleep(0.02)
    return json.loads(path.read_text())["endpoints"]


def main(argv: list[str]) -> int:
    run_dir, service, index = Path(argv[0]), argv[1], int(argv[2])
    password = security.take_over(int(argv[3])) if len(argv) > 3 else None  # --secure: this node's, from a pipe
    compose = Compose.model_validate_json((run_dir / "compose.json").read_text())
    replicas = compose.services[service].replicas
    logs.setup(service if replicas == 1 else f"{service}.{index}")
    realtime.raise_priority(compose.services[service].priority)  # first: every thread started later inherits it
    try:
        node = build_node(compose, service, index, run_dir)
        node.configure()
    except NodeStartError as exc:
        log.error("cannot start: %s", exc)
        return 1
    wiring = routes(compose)
    role = compose.services[service].role
    extra = None
    if compose.router.secure:  # the router's ACL is made from what the built nodes declare
        security.write_declaration(run_dir, node, wiring, role)
        if password is None:
            log.error("cannot start: a --secure run hands each worker its password; none was given")
            return 1
        extra = security.client_config(node.ctx.node_id, password)
    user = compose.services[service].user
    if user is not None:  # before the session opens: no message is ever heard as root
        privileges.become(user, run_dir, [stats_path(run_dir, node.ctx.node_id), *node.writes])
    endpoints = _router_endpoints(run_dir, compose.timeouts.ready_s)
    session = open_node(compose.router.session, endpoints, compose.router.multicast, extra, compose.timeouts.lease_ms)
    runner = runner_for(compose.mode)(
        node,
        session,
        robot=compose.robot_name,
        mode=compose.mode,
        control_hz=compose.rates.control_hz,
        timeout_s=compose.timeouts.lockstep_s,
        first_timeout_s=compose.timeouts.first_tick_s,
        telemetry_ticks=compose.rates.telemetry_ticks,
        owned=owned_keys(compose) if node.watches_telemetry else None,
        finishers=finishers(compose) if any(p.startswith(f"{keys.EVENTS}/") for p in node.watch) else None,
        routes=wiring,
        role=role,
    )
    runner.install_signals()
    runner.declare()
    log.info(
        "ready: %s %s, inputs %s, outputs %s",
        compose.mode,
        runner.node_id,
        [i.key for i in node.inputs] or "-",
        [o.key for o in node.outputs] or "-",
    )
    rc = 0
    try:
        runner.run()
    except NodeStartError as exc:  # activate refused (a drive faulted while the bridge waited for the run)
        log.error("cannot start: %s", exc)
        runner.emit("node.crashed", f"cannot start: {exc}", level="critical")
        rc = 1
    except Exception as exc:  # a crash must reach the launcher as an event, then end the process
        log.exception("step failed")
        runner.emit("node.crashed", f"{type(exc).__name__}: {exc}", level="critical")
        rc = 1
    finally:
        runner.close()
        session.close()
        write_stats(run_dir, runner)
        rejected = sum(runner.stats.rejected.values())
        log.info(
            "stopped after %d steps, %d rejected inputs, %d faults", runner.stats.steps, rejected, runner.stats.faults
        )
    return rc


if __name__ == "__main__":
    code = main(sys.argv[1:])
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # everything is closed and flushed: skip interpreter teardown, which a stop waits for
