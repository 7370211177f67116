"""The operator's commands, `holostep estop` and `holostep resume`: the messages a person puts on a
running robot (the dataflow's operator role), registered with the CLI as `holostep.commands`."""

from __future__ import annotations

import argparse

from schemas.messages import EStop, Resume
from services.dataflow import ESTOP, FLOW, RESUME
from stack.commands import operator_arguments, send
from stack.dataflow import Routes

ROUTES = Routes(FLOW)  # the operator's keys travel to their consumers' roles like every other


def cmd_estop(args: argparse.Namespace) -> int:
    rc = send(args, ROUTES.wire(ESTOP.key), EStop(source="cli", reason=args.reason), "estop")
    if rc == 0:
        print(f"holostep: e-stop sent to holostep/{args.robot}")
    return rc


def cmd_resume(args: argparse.Namespace) -> int:
    """After a recoverable safe stop (a restarted drive): the operator's go-ahead. The supervisor
    refuses it, with an event, while a lost node is still missing or after an e-stop."""
    rc = send(args, ROUTES.wire(RESUME.key), Resume(source="cli", reason=args.reason), "resume")
    if rc == 0:
        print(f"holostep: resume sent to holostep/{args.robot} (the supervisor's events say whether it took)")
    return rc


def register_estop(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estop", help="send an e-stop to a running robot")
    operator_arguments(p, "operator e-stop")
    p.set_defaults(func=cmd_estop)


def register_resume(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("resume", help="resume a run safely stopped for a node the launcher restarted")
    operator_arguments(p, "operator resume")
    p.set_defaults(func=cmd_resume)
