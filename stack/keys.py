"""Key expressions relative to a run's namespace `holostep/<robot>/...`."""

from __future__ import annotations

import re
from functools import cache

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
    """Zenoh's `*` (one chunk), `**` (any chunks) and `$*` (any characters within a chunk), for the
    in-process bus and the access rules."""
    return _match(pattern.split("/"), key.split("/"))


@cache
def _chunk(pattern: str) -> re.Pattern[str]:
    return re.compile(".*".join(re.escape(part) for part in pattern.split("$*")))


def _match(pat: list[str], key: list[str]) -> bool:
    if not pat:
        return not key
    if pat[0] == "**":
        return any(_match(pat[1:], key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    head = pat[0] == "*" or pat[0] == key[0] or ("$*" in pat[0] and _chunk(pat[0]).fullmatch(key[0]) is not None)
    return head and _match(pat[1:], key[1:])


NODE_TOKENS = "node"
EVENTS = "event"
RUN_START = "run/start"
TELEMETRY = "telemetry"  # telemetry/{node}: batches of a node's outputs for the recorder
RUNTIME = (NODE_TOKENS, EVENTS, "run", TELEMETRY)  # the runtime's own first chunks; every other key is routed

# A routed key's first chunk names its consumers' roles: to.<role>.<role>./<key> (stack.dataflow.Routes).
ROUTE = "to"


def is_routed(relative: str) -> bool:
    """Whether a relative key travels routed: every key but the runtime's own."""
    return relative.split("/", 1)[0] not in RUNTIME


def unroute(relative: str) -> str:
    """The key without its route chunk: what the node, the recording and the statistics call it."""
    head, _, rest = relative.partition("/")
    return rest if head.startswith(f"{ROUTE}.") and rest else relative
