"""What a subcommand may use, wherever it lives: the exit code of a user mistake, the --serve and --web
arguments, and the operator's put. Subcommands beyond the runtime's register through the
`holostep.commands` entry points (pyproject.toml), so the runtime names none of them."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from schemas.base import Message
from stack import live

# what `holostep` exits with: done, failed (a fault, a node that would not start), a user mistake, Ctrl-C
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def serve_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """--serve and --web, alike for a run (`up`) and a recording (`inspect`)."""
    p.add_argument(
        "--serve",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help=f"{what} (IP:PORT or PORT; default loopback, a free port); prints the `rerun --connect` line",
    )
    p.add_argument(
        "--web", nargs="?", const=0, type=int, metavar="PORT", help="--serve, and Rerun's web viewer on this port"
    )


def live_address(args: argparse.Namespace) -> str | None:
    """Where the run is served live (IP:PORT), if --serve, --web or --view asks (`holostep run` has none)."""
    asked, web, view = getattr(args, "serve", None), getattr(args, "web", None), getattr(args, "view", False)
    if asked is None and web is None and not view:
        return None
    if web == 0:
        args.web = live.free_port()
    return live.address(asked or None)


def operator_arguments(p: argparse.ArgumentParser, reason: str) -> None:
    """Where an operator's message goes: the robot's namespace, and its router or run directory."""
    p.add_argument("--robot", required=True, help="robot name (the namespace holostep/<robot>)")
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="router endpoint, e.g. tcp/127.0.0.1:7447 (see the run dir's router.json)",
    )
    p.add_argument("--run-dir", help="the run's dir: its router, and under --secure the operator's login")
    p.add_argument("--reason", default=reason)


def send(args: argparse.Namespace, key: str, msg: Message, what: str) -> int:
    """One operator message: to `--connect` endpoints or the router of `--run-dir`, logged in as
    the operator when that run is `--secure`."""
    import zenoh

    from schemas.codec import encode
    from stack import keys, security
    from stack.session import config

    endpoints, login = list(args.connect or []), None
    if args.run_dir:  # the run's router, and under --secure its operator login
        run = Path(args.run_dir)
        try:
            endpoints += json.loads((run / "router.json").read_text())["endpoints"]
        except (OSError, ValueError, KeyError) as exc:
            print(f"holostep: {what} --run-dir {run}: no router.json ({exc})", file=sys.stderr)
            return EXIT_USAGE
        login = security.operator_login(run)
    if not endpoints:
        print(f"holostep: {what}: give --connect ENDPOINT or --run-dir DIR", file=sys.stderr)
        return EXIT_USAGE
    try:
        session = zenoh.open(config("client", connect=endpoints, extra=login))
    except zenoh.ZError as exc:
        print(f"holostep: {what}: no session on {', '.join(endpoints)}: {str(exc).split('!')[0]}", file=sys.stderr)
        return 1
    try:
        payload, encoding = encode(msg)
        # BLOCK: an operator's e-stop or resume waits for room in the queue, never dropped
        session.put(
            keys.absolute(args.robot, key),
            payload,
            encoding=encoding,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        time.sleep(0.2)  # let the put leave before the session closes
    finally:
        session.close()
    return 0
