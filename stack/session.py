"""Zenoh sessions from a run's router settings: client of the run's router, scouting off."""

from __future__ import annotations

import json
import socket
from typing import Any

import zenoh

DEFAULT_LEASE_MS = 500


def config(
    mode: str,
    connect: list[str] = (),
    listen: list[str] = (),
    multicast: bool = False,
    extra: dict[str, Any] | None = None,
    lease_ms: int = DEFAULT_LEASE_MS,
) -> zenoh.Config:
    """`extra`: more settings by path (`transport/auth/usrpwd/user`, `access_control`), as --secure
    needs. `lease_ms` bounds how long a hung peer (SIGSTOP, a frozen host) keeps its liveliness
    token: Zenoh's default of 10 s would leave a dead drive undetected for 10 s."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    conf.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    # every sample carries its publisher's clock: the recorder logs when a message was sent, not
    # when a busy recorder got round to it, and fault latencies are measured on that
    conf.insert_json5("timestamping/enabled", "true")
    for path, value in (extra or {}).items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_router(
    port: int | None = None,
    extra: dict[str, Any] | None = None,
    listen: list[str] = (),
    connect: list[str] = (),
    lease_ms: int = DEFAULT_LEASE_MS,
) -> tuple[zenoh.Session, str]:
    """An embedded router: the launcher's own Python session in router mode. Its nodes reach it
    on a loopback endpoint (returned); `listen`/`connect` add links to other hosts' routers."""
    endpoint = f"tcp/127.0.0.1:{port or free_loopback_port()}"
    conf = config("router", connect=connect, listen=[endpoint, *listen], extra=extra, lease_ms=lease_ms)
    return zenoh.open(conf), endpoint


def open_client(endpoints: list[str], lease_ms: int = DEFAULT_LEASE_MS) -> zenoh.Session:
    return zenoh.open(config("client", connect=endpoints, lease_ms=lease_ms))


def open_node(
    mode: str,
    endpoints: list[str],
    multicast: bool,
    extra: dict[str, Any] | None = None,
    lease_ms: int = DEFAULT_LEASE_MS,
) -> zenoh.Session:
    """A node's session: a client of the run's router, or a peer that also listens on a free
    loopback port so that the other peers, told of it by the router, link to it directly."""
    if mode == "client":
        return zenoh.open(config("client", connect=endpoints, multicast=multicast, extra=extra, lease_ms=lease_ms))
    listen = ["tcp/127.0.0.1:0"]
    return zenoh.open(
        config("peer", connect=endpoints, listen=listen, multicast=multicast, extra=extra, lease_ms=lease_ms)
    )
