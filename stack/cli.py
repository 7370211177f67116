"""`holostep`: the runtime's commands (up, run, graph, certs) and those registered from outside it.

User mistakes (bad files, bad --set, missing paths) end as one line on stderr and
exit code 2; only bugs show a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

from stack import live, logs, privileges, security
from stack.commands import EXIT_INTERRUPTED, EXIT_USAGE, live_address, serve_arguments
from stack.compose import ComposeError, load
from stack.security import SecurityError

COMMANDS = "holostep.commands"  # entry points: register(subparsers) of the commands that live outside the runtime


def _run_dir(arg: str | None, name: str) -> Path:
    if arg:
        return Path(arg).resolve()
    return (Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}").resolve()


def cmd_up(args: argparse.Namespace) -> int:
    from stack import hosts
    from stack.launcher import Launcher

    sets = [*(args.set or []), *(["router.secure=true"] if getattr(args, "secure", False) else [])]
    compose = load(args.file, sets)
    serve = live_address(args)
    if serve is not None:  # the watchers' settings, checked as any other --set
        compose = load(args.file, [*sets, *live.sets(compose, serve, args.web)])
        _watch(args, serve)
    host = getattr(args, "host", None)
    certs = Path(args.certs).resolve() if getattr(args, "certs", None) else None
    hosts.check(compose, host, certs)
    passwords = None
    if getattr(args, "credentials_fd", None) is not None:
        if not compose.router.secure:
            raise SecurityError("--credentials-fd needs --secure")
        local = [n for s, _, n in compose.node_ids() if host is None or compose.services[s].host == host]
        passwords = security.read_passwords(args.credentials_fd, local)
    run_dir = _run_dir(args.run_dir, compose.name)
    privileges.check(compose, host, run_dir)
    return Launcher(compose, run_dir, host=host, certs=certs, passwords=passwords).run()


def _watch(args: argparse.Namespace, serve: str) -> None:
    """Say where to watch, and open the viewer for --view."""
    print(f"holostep: live: rerun --connect {live.url(serve)}", flush=True)
    if args.web is not None:
        print(f"holostep: live in a browser: http://127.0.0.1:{args.web}/?url={live.url(serve)}", flush=True)
    if args.view and live.spawn_viewer(serve) is None:
        print("holostep: --view: no rerun viewer installed; connect one with the line above", file=sys.stderr)


def cmd_graph(args: argparse.Namespace) -> int:
    from stack import graph_view
    from stack.compose import process_graph

    g = process_graph(load(args.file, args.set or []))
    if args.png:
        graph_view.draw(g, Path(args.png), title=Path(args.file).name)
    if args.json:
        print(json.dumps(g.as_json(), indent=2))
    else:
        print(graph_view.text(g))
    return 0


def cmd_certs(args: argparse.Namespace) -> int:
    from stack import certs

    try:
        written = certs.make(Path(args.dir), certs.parse_hosts(args.hosts))
    except certs.CertsError as exc:
        print(f"holostep: certs: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    if not args.inprocess:
        return cmd_up(args)
    from stack import inprocess

    compose = load(args.file, args.set or [])
    run_dir = _run_dir(args.run_dir, compose.name)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "compose.json").write_text(compose.model_dump_json(indent=2))
    started = time.monotonic()

    def progress(tick: int) -> None:
        if tick % 1000 == 0:
            print(f"\rholostep: tick {tick}  ({time.monotonic() - started:.1f} s)", end="", file=sys.stderr, flush=True)

    try:
        result = inprocess.run(compose, run_dir, progress)
    except inprocess.InprocessError as exc:
        print(f"\nholostep: {exc}", file=sys.stderr)
        return 1
    print(file=sys.stderr)
    finished = result.finished
    print(
        f"holostep: in-process run {'ok' if result.ok else 'failed'} after {result.ticks} ticks"
        + (f": {finished.text}" if finished else "")
    )
    for event in result.events:
        if event.level in ("error", "critical"):
            print(f"{event.source:>12} ! {event.level} {event.kind} {event.text}")
    logs.print_summary(run_dir)
    return 0 if result.ok else 1


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="holostep", description="Distributed stack for a 7-wheel step-climbing vehicle.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def launch_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("file", help="compose file, e.g. compose/step125.yaml")
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override a field, value parsed as YAML (e.g. estimator.method=standard); repeatable",
        )
        sp.add_argument("--run-dir", help="where logs, pids and results go (default runs/<name>-<time>)")

    up = sub.add_parser("up", help="launch a process set from a compose file")
    launch_args(up)
    up.add_argument(
        "--secure",
        action="store_true",
        help="a user and password per node, a default-deny access control made from what each node declares",
    )
    up.add_argument(
        "--credentials-fd",
        type=int,
        metavar="FD",
        help="--secure: read every local node's and the operator's password from this inherited descriptor "
        "(a JSON object user -> password, e.g. from a secret store) instead of making fresh ones",
    )
    up.add_argument("--host", help="start only this host's services (compose router.hosts) and meet the others")
    serve_arguments(up, "also stream the run live from a gRPC server")
    up.add_argument("--view", action="store_true", help="--serve on loopback and open a Rerun viewer on it")
    up.add_argument("--certs", help="holostep certs directory: TLS with mTLS between hosts under --secure")
    up.set_defaults(func=cmd_up)

    graph_p = sub.add_parser("graph", help="the process set's nodes and edges, from its declared dataflow")
    graph_p.add_argument("file", help="compose file")
    graph_p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field, as for up")
    graph_p.add_argument("--json", action="store_true", help="one JSON object: nodes and edges")
    graph_p.add_argument("--png", metavar="OUT", help="draw it, producers left of their consumers")
    graph_p.set_defaults(func=cmd_graph)

    run = sub.add_parser("run", help="run a compose file; --inprocess composes every node in one process")
    launch_args(run)
    run.add_argument("--inprocess", action="store_true", help="no Zenoh, one process: the reference run")
    run.set_defaults(func=cmd_run)

    certs_p = sub.add_parser("certs", help="a CA and a certificate per host, for --secure links between hosts")
    certs_p.add_argument("dir", help="where ca.pem, HOST.pem, HOST.key and routers.secret go (kept private)")
    certs_p.add_argument("hosts", nargs="+", metavar="HOST=ADDRESS", help="e.g. plant=10.0.0.1 control=10.0.0.2")
    certs_p.set_defaults(func=cmd_certs)

    for entry in sorted(entry_points(group=COMMANDS), key=lambda e: e.name):
        entry.load()(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # compose files name modules of the project they live in, as python -m would
    try:
        return args.func(args)
    except (ComposeError, SecurityError, live.LiveError) as exc:
        print(f"holostep: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("holostep: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
