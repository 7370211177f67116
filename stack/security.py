"""`holostep up --secure`: who may say what on the run's router.

Each node authenticates to the router with its own Zenoh user (usrpwd: its node id and a
password made for this run), and the router's access control, generated here, lets it
do exactly what its Node declares and nothing more: put its outputs, its telemetry batch
and its events, subscribe to its inputs and to `run/start`, declare its liveliness token;
the recorder subscribes to what it `watch`es and to every node's telemetry; a node that
`watches_liveliness` (the supervisor, the plant) sees every token; the operator user may put
the inputs the nodes mark `operator` (e-stop, body command, resume). Anything else is
denied, and a session without a valid user and password cannot open at all.

The rules come from the nodes' own declarations, not a table of keys, so a service that
changes its keys stays runnable. Each worker writes what its built node declares
(`secure/decl/<node>.json`) before it opens a session, and the launcher opens the router
once every node has. The ownership the issue asks for (only the plant puts states, only
drive i puts `wheel/{i}/command`, only the supervisor puts references) then holds
because no two nodes may declare intersecting outputs: `check_outputs` refuses that.

Each process holds only its own password (the launcher hands it over on a pipe); the router's
dictionary is read from a pipe too. Threat model (docs/runtime.md): a rogue client on the
network, or one hijacked node; not root or another process of the same OS user.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from pathlib import Path
from typing import Any

from stack import keys
from stack.dataflow import Routes

SECURE_DIR = "secure"
OPERATOR_FILE = "operator"
ACL_FILE = "acl.json"
OPERATOR = "operator"  # `holostep estop --run-dir`: may put what nodes listen to and no node puts
PEER_SECRET = "routers.secret"  # in a certs dir: the routers of one deployment derive their passwords from it


class SecurityError(Exception):
    """A set that cannot be secured as declared (overlapping outputs, missing certificates): exit 2."""


# ---- declarations -----------------------------------------------------------------------
def pattern(key: str, index: int) -> str:
    """A declared key with {i} filled: what the node subscribes to or puts."""
    return key.replace("{i}", str(index))


def declaration(node: Any, routes: Routes, role: str | None) -> dict[str, Any]:
    """What a built node declares, as relative key patterns as they travel (stack.dataflow.Routes):
    the input to its ACL."""
    index = node.ctx.index
    subscribe = {routes.heard(w) for w in node.watch}
    if node.inputs:
        subscribe.add(routes.inbox(role))
    if node.watches_telemetry:
        subscribe.add(f"{keys.TELEMETRY}/*")
    put = {routes.wire(pattern(o.key, index)) for o in node.outputs}
    if node.outputs:
        put.add(f"{keys.TELEMETRY}/{node.ctx.node_id}")
    return {
        "node": node.ctx.node_id,
        "subscribe": sorted(subscribe),
        "put": sorted(put),
        "liveliness": bool(node.watches_liveliness),
        "operator": sorted({routes.wire(pattern(i.key, index)) for i in node.inputs if i.operator}),
    }


def write_declaration(run_dir: Path, node: Any, routes: Routes, role: str | None) -> None:
    folder = run_dir / SECURE_DIR / "decl"
    folder.mkdir(parents=True, exist_ok=True)
    decl = declaration(node, routes, role)
    tmp = folder / f".{decl['node']}.json"
    tmp.write_text(json.dumps(decl, indent=2))
    tmp.rename(folder / f"{decl['node']}.json")  # atomic: the launcher never reads half a file


def read_declarations(run_dir: Path, node_ids: list[str]) -> dict[str, dict[str, Any]] | None:
    """Every node's declaration, or None while some are still missing."""
    folder = run_dir / SECURE_DIR / "decl"
    paths = {n: folder / f"{n}.json" for n in node_ids}
    if not all(p.is_file() for p in paths.values()):
        return None
    return {n: json.loads(p.read_text()) for n, p in paths.items()}


def _intersects(a: str, b: str) -> bool:
    if keys.matches(a, b) or keys.matches(b, a):
        return True
    # a key with no wildcard meets a pattern only by matching it; two patterns are judged by chunks
    return "*" in a and "*" in b and _chunks_intersect(a.split("/"), b.split("/"))


def _chunks_intersect(a: list[str], b: list[str]) -> bool:
    """Two patterns of single-chunk wildcards (`*`) intersect when they agree chunk by chunk."""
    if "**" in a or "**" in b:
        return True  # conservative: a multi-chunk wildcard output is refused beside any other
    return len(a) == len(b) and all(x == y or "*" in (x, y) for x, y in zip(a, b, strict=True))


def check_outputs(decls: dict[str, dict[str, Any]]) -> None:
    """No key may have two owners: that is what makes "only the plant puts states" true."""
    owned = [(n, k) for n, d in decls.items() for k in d["put"]]
    for i, (na, ka) in enumerate(owned):
        for nb, kb in owned[i + 1 :]:
            if na != nb and _intersects(ka, kb):
                raise SecurityError(f"--secure: {na} and {nb} both put {ka!r} / {kb!r}; a key needs one owner")


# ---- access control ---------------------------------------------------------------------
def _rule(rid: str, messages: list[str], flow: str, exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": exprs}


def node_rules(robot: str, decl: dict[str, Any], interest: list[str]) -> list[dict[str, Any]]:
    """The rules of one node's subject. Ingress: what it sends; egress: what the router sends it.

    `interest`: the subscriptions (relative patterns) the node is told of. A Zenoh publisher
    sends only once it knows of a matching subscriber, and the router filters that news by
    the subscriber's own pattern (`wheel/*/command`, the recorder's `telemetry/*`), not by the key put."""
    node = decl["node"]

    def absolute(rel: list[str]) -> list[str]:
        return [keys.absolute(robot, k) for k in rel]

    put = absolute([*decl["put"], f"{keys.EVENTS}/{node}"])
    sub = absolute([*decl["subscribe"], keys.RUN_START])
    rules = [
        _rule(f"{node}/put", ["put"], "ingress", put),
        _rule(f"{node}/interest", ["declare_subscriber"], "egress", absolute(interest)),
        _rule(f"{node}/sub", ["declare_subscriber"], "ingress", sub),
        _rule(f"{node}/recv", ["put"], "egress", sub),
        _rule(f"{node}/token", ["liveliness_token"], "ingress", absolute([f"{keys.NODE_TOKENS}/{node}"])),
    ]
    if decl["liveliness"]:
        tokens = absolute([f"{keys.NODE_TOKENS}/**"])
        rules.append(_rule(f"{node}/watch", ["declare_liveliness_subscriber"], "ingress", tokens))
        rules.append(_rule(f"{node}/tokens", ["liveliness_token"], "egress", tokens))
    return rules


ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
]


def access_control(robot: str, decls: dict[str, dict[str, Any]], peer_hosts: list[str] = ()) -> dict[str, Any]:
    """The router's `access_control` section: default deny, one subject and policy per node.

    Other hosts' routers (authenticated by their certificate, the connecting one also by its
    derived password) may carry anything under the run's namespace: each router polices its
    own nodes."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    subscribed = {k for d in decls.values() for k in d["subscribe"]} | {f"{keys.EVENTS}/**"}  # + the launcher
    if peer_hosts:
        subscribed.add("**")  # other hosts' nodes subscribe too; their routers police them
    for node, decl in decls.items():
        mine = [*decl["put"], f"{keys.EVENTS}/{node}"]
        interest = sorted(k for k in subscribed if any(_intersects(k, p) for p in mine)) or [f"{keys.EVENTS}/**"]
        node_r = node_rules(robot, decl, interest)
        rules += node_r
        subjects.append({"id": node, "usernames": [node]})
        policies.append({"id": node, "rules": [r["id"] for r in node_r], "subjects": [node]})
    op = operator_keys(decls)
    if op:
        ns = [keys.absolute(robot, k) for k in op]
        heard = sorted(k for k in subscribed if any(_intersects(k, p) for p in op))
        op_r = [
            _rule(f"{OPERATOR}/put", ["put"], "ingress", ns),
            _rule(f"{OPERATOR}/interest", ["declare_subscriber"], "egress", [keys.absolute(robot, k) for k in heard]),
        ]
        rules += op_r
        subjects.append({"id": OPERATOR, "usernames": [OPERATOR]})
        policies.append({"id": OPERATOR, "rules": [r["id"] for r in op_r], "subjects": [OPERATOR]})
    for host in peer_hosts:
        user = router_user(host)
        ns = [keys.absolute(robot, "**")]
        host_r = [_rule(f"{user}/in", ALL_MESSAGES, "ingress", ns), _rule(f"{user}/out", ALL_MESSAGES, "egress", ns)]
        rules += host_r
        # by certificate only: mTLS proves each side to the other, a password only the connecting one
        subjects.append({"id": user, "cert_common_names": [host]})
        policies.append({"id": user, "rules": [r["id"] for r in host_r], "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def operator_keys(decls: dict[str, dict[str, Any]]) -> list[str]:
    """The inputs the nodes mark `operator` (the e-stop, a body command, resume): the operator's
    keys. Declared, not inferred from what no node puts: on one host of several, the other
    hosts' outputs (the plant's commands) are put by no local node, and must stay no one's."""
    puts = [k for d in decls.values() for k in d["put"]]
    ops = {k for d in decls.values() for k in d.get("operator", [])}
    return sorted(k for k in ops if not any(_intersects(k, p) for p in puts))


# ---- credentials ------------------------------------------------------------------------
def _private_dir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, 0o700)
    return path


def _write_private(path: Path, text: str) -> Path:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)
    return path


def new_passwords(node_ids: list[str]) -> dict[str, str]:
    """A fresh password for each node and for the operator, for this run only."""
    return {n: secrets.token_urlsafe(24) for n in [*node_ids, OPERATOR]}


def read_passwords(fd: int, node_ids: list[str]) -> dict[str, str]:
    """Passwords a caller hands over on an inherited descriptor (a JSON object user -> password),
    e.g. from a deployment's secret store: every node's and the operator's, nothing missing."""
    try:
        with os.fdopen(fd, "r") as f:
            given = json.load(f)
    except OSError as exc:
        raise SecurityError(f"--credentials-fd {fd}: cannot read it ({exc.strerror})") from None
    except ValueError as exc:
        raise SecurityError(f"--credentials-fd {fd}: not a JSON object ({exc})") from None
    if not isinstance(given, dict) or not all(isinstance(v, str) and v for v in given.values()):
        raise SecurityError(f"--credentials-fd {fd}: expected a JSON object of user -> password")
    missing = [n for n in [*node_ids, OPERATOR] if n not in given]
    if missing:
        raise SecurityError(f"--credentials-fd {fd}: no password for {', '.join(missing)}")
    return {n: given[n] for n in [*node_ids, OPERATOR]}


def dictionary(passwords: dict[str, str], peers: dict[str, str] | None = None) -> int:
    """The router's usrpwd dictionary on a pipe's read end, never in a file: Zenoh reads it once,
    as the router opens, through `/proc/self/fd/N` (`router_config`); the launcher then closes it."""
    lines = [f"{u}:{p}" for u, p in {**passwords, **(peers or {})}.items()]
    return hand_over("\n".join(lines) + "\n")


def write_operator(run_dir: Path, pw: str) -> Path:
    """The operator's login, the one credential at rest: `holostep estop/resume --run-dir` read it.
    It lets a person stop or resume the run and give a body command, nothing a node puts."""
    return _write_private(_private_dir(run_dir / SECURE_DIR) / OPERATOR_FILE, pw + "\n")


def operator_login(run_dir: Path) -> dict[str, Any] | None:
    """The operator's session settings for a --secure run; None for a run without."""
    path = run_dir / SECURE_DIR / OPERATOR_FILE
    return client_config(OPERATOR, path.read_text().strip()) if path.is_file() else None


def hand_over(password: str) -> int:
    """A pipe's read end holding `password`, for one child to inherit: never argv or the
    environment, which other users can read under /proc."""
    r, w = os.pipe()
    os.write(w, password.encode())
    os.close(w)
    return r


def take_over(fd: int) -> str:
    """The password a worker was handed (`hand_over`), read once; the descriptor is closed."""
    with os.fdopen(fd, "rb") as f:
        return f.read().decode()


def client_config(user: str, password: str) -> dict[str, Any]:
    """The usrpwd part of a session config."""
    return {"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": password}


def router_config(run_dir: Path, acl: dict[str, Any], users_fd: int) -> dict[str, Any]:
    """`users_fd`: the `dictionary` pipe, read through this process's own /proc entry."""
    (_private_dir(run_dir / SECURE_DIR) / ACL_FILE).write_text(json.dumps(acl, indent=2))
    return {"access_control": acl, "transport/auth/usrpwd/dictionary_file": f"/proc/self/fd/{users_fd}"}


# ---- routers of several hosts -----------------------------------------------------------
def router_user(host: str) -> str:
    return f"router.{host}"


def router_password(certs: Path, host: str) -> str:
    """A router's password, derived from the deployment's shared secret: every host computes
    every other's without a per-run exchange."""
    secret = (certs / PEER_SECRET).read_bytes()
    return hmac.new(secret, host.encode(), hashlib.sha256).hexdigest()
