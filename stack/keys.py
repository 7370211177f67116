"""Key expressions relative to a run's namespace `holostep/<robot>/...`."""

from __future__ import annotations

import re

ROOT = "holostep"
_NUM = re.compile(r"(\d+)")


def namespace(robot: str) -> str:
    return f"{ROOT}/{robot}"


def absolute(robot: str, relative: str) -> str:
    return f"{namespace(robot)}/{relative}"


def relative(robot: str, key: str) -> str:
    prefix = namespace(robot) + "/"
    return key[len(prefix) :] if key.startswith(prefix) else key


def natural(key: str) -> tuple:
    """Sort key so that wheel/10 follows wheel/9: fan-in inputs arrive as lists in index order."""
    return tuple(int(p) if p.isdigit() else p for p in _NUM.split(key))


def matches(pattern: str, key: str) -> bool:
    """Zenoh's `*` (one chunk) and `**` (any chunks) for the in-process bus."""
    return _match(pattern.split("/"), key.split("/"))


def _match(pat: list[str], key: list[str]) -> bool:
    if not pat:
        return not key
    if pat[0] == "**":
        return any(_match(pat[1:], key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (pat[0] == "*" or pat[0] == key[0]) and _match(pat[1:], key[1:])


NODE_TOKENS = "node"
EVENTS = "event"
RUN_START = "run/start"
TELEMETRY = "telemetry"  # telemetry/{node}: batches of a node's outputs for the recorder
