"""More than one host: which routers link to which, and how, from compose `router.hosts`.

`router.hosts` maps each host name to the endpoint its router listens on for the other
hosts (`tcp/10.0.0.1:7447`; under `router.secure` the same address is opened as `tls/`,
with mTLS, unless it is a loopback one). `holostep up FILE --host
NAME` opens NAME's router on a loopback port for its own nodes and on its `hosts` endpoint
for the other routers, and connects to the routers of the hosts listed before it: each pair
of hosts is linked once, by the later-listed one, which retries until the other is up.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stack.compose import Compose, ComposeError
from stack.security import PEER_SECRET, router_password, router_user

RETRY_MS = 250


@dataclass
class Links:
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


def address(endpoint: str) -> str:
    """`tls/10.0.0.1:7447` -> `10.0.0.1`."""
    _, _, rest = endpoint.partition("/")
    return rest.rsplit(":", 1)[0].strip("[]")


def is_loopback(endpoint: str) -> bool:
    host = address(endpoint)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check(compose: Compose, host: str | None, certs: Path | None) -> None:
    """User mistakes in --host / --certs / router.hosts, as one line before anything starts."""
    hosts = compose.router.hosts
    if host is None:
        return
    if not hosts:
        raise ComposeError(f"{compose.source}: --host {host}: the file has no router.hosts")
    if host not in hosts:
        raise ComposeError(f"{compose.source}: --host {host}: not in router.hosts ({', '.join(hosts)})")
    for name, endpoint in hosts.items():
        proto = endpoint.partition("/")[0]
        where = f"{compose.source}: router.hosts.{name}: {endpoint!r}"
        if proto not in ("tcp", "tls"):
            raise ComposeError(f"{where}: use tcp/ADDR:PORT or tls/ADDR:PORT")
        if not compose.router.secure and proto == "tls":
            raise ComposeError(f"{where}: tls/ needs --secure")
    if compose.router.secure:
        if certs is None:
            raise ComposeError(f"{compose.source}: --secure with --host needs --certs DIR (see holostep certs)")
        for need in ("ca.pem", f"{host}.pem", f"{host}.key", PEER_SECRET):
            if not (certs / need).is_file():
                raise ComposeError(f"--certs {certs}: no {need}; make it with holostep certs {certs} {host}=ADDRESS")


def link_endpoint(endpoint: str, secure: bool) -> str:
    """Under --secure a link off the host is TLS: `tcp/10.0.0.1:7447` is opened as `tls/10.0.0.1:7447`,
    so one file serves both ways of running."""
    if secure and endpoint.startswith("tcp/") and not is_loopback(endpoint):
        return "tls/" + endpoint[len("tcp/") :]
    return endpoint


def router_links(compose: Compose, host: str | None, certs: Path | None) -> Links:
    hosts = compose.router.hosts
    if host is None or not hosts:
        return Links()
    names = list(hosts)
    secure = compose.router.secure
    links = Links(
        listen=[link_endpoint(hosts[host], secure)],
        connect=[link_endpoint(hosts[h], secure) for h in names[: names.index(host)]],
    )
    # the other router may come up later: retry often (Zenoh's default backoff left a 40 s gap)
    links.extra = {
        "connect/retry": {"period_init_ms": RETRY_MS, "period_max_ms": RETRY_MS, "period_increase_factor": 1.0}
    }
    if compose.router.secure and certs is not None:
        tls = "transport/link/tls"
        links.extra |= {
            f"{tls}/root_ca_certificate": str(certs / "ca.pem"),
            f"{tls}/listen_certificate": str(certs / f"{host}.pem"),
            f"{tls}/listen_private_key": str(certs / f"{host}.key"),
            f"{tls}/connect_certificate": str(certs / f"{host}.pem"),
            f"{tls}/connect_private_key": str(certs / f"{host}.key"),
            f"{tls}/enable_mtls": True,
            f"{tls}/verify_name_on_connect": True,
            "transport/auth/usrpwd/user": router_user(host),
            "transport/auth/usrpwd/password": router_password(certs, host),
        }
    return links


def peer_passwords(compose: Compose, host: str | None, certs: Path | None) -> dict[str, str]:
    """The other hosts' routers as users of this one (derived from the shared secret)."""
    if host is None or certs is None or not compose.router.hosts:
        return {}
    return {router_user(h): router_password(certs, h) for h in compose.router.hosts if h != host}
