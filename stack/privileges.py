"""A service run as its own OS user: its worker sheds root before it hears any message.

Per-node credentials keep a hijacked node to its own keys, but a process can read the memory and
credential of any other process of the same OS user (ptrace, /proc/PID/mem). A service given a
`user` in the compose file runs as that user, so it cannot (docs/runtime.md, Threat model).
"""

from __future__ import annotations

import os
import pwd
import subprocess
import sys
from pathlib import Path

from stack.children import die_with_parent, worker_env
from stack.compose import Compose, ComposeError


def check(compose: Compose, host: str | None, run_dir: Path) -> None:
    """Every service of this host with a `user` needs a launcher run as root, the user to exist here,
    and the user to run this Python, import the service and enter the run directory; all such
    mistakes in one error, before anything starts."""
    problems = []
    apart = {n: s for n, s in compose.services.items() if s.user is not None and (host is None or s.host == host)}
    if apart and run_dir.exists() and run_dir.stat().st_uid != 0:
        problems.append(f"--run-dir {run_dir}: not root's; whoever owns it could plant links for root to follow")
    for name, svc in apart.items():
        assert svc.user is not None
        where = f"{compose.source}: services.{name}.user {svc.user!r}"
        try:
            entry = pwd.getpwnam(svc.user)
        except KeyError:
            problems.append(f"{where}: no such user on this host (create it, e.g. useradd --system {svc.user})")
            continue
        if os.geteuid() != 0:
            problems.append(f"{where}: running a service as another user needs holostep up run as root")
            continue
        problem = _try_as(entry, svc.module, run_dir)
        if problem:
            problems.append(f"{where}: {problem}")
    if problems:
        raise ComposeError("\n".join(problems))


# run as the service's user: enter the run directory (or what of it exists), then import what the worker will
_TRY = """import importlib, os, sys
if not os.access(sys.argv[1], os.R_OK | os.X_OK):
    sys.exit(3)
importlib.import_module("stack.worker")
importlib.import_module(sys.argv[2])
"""


def _try_as(entry: pwd.struct_passwd, module: str, run_dir: Path) -> str | None:
    """What stops `entry`'s user from running this service here, found by trying it: this Python,
    its libraries and the project imported as that user, the run directory entered. None if nothing."""
    made = next(p for p in (run_dir, *run_dir.parents) if p.exists())  # the launcher makes the rest, 0755
    try:
        res = subprocess.run(
            [sys.executable, "-c", _TRY, str(made), module],
            user=entry.pw_uid,
            group=entry.pw_gid,
            extra_groups=[],
            env=worker_env(),
            capture_output=True,
            text=True,
            timeout=120,
        )
    except OSError as exc:
        return f"cannot run this Python, {sys.executable} ({exc.strerror}: a directory on the way is closed to it)"
    except subprocess.TimeoutExpired:
        return f"importing {module} as this user did not finish in 120 s"
    if res.returncode == 3:
        return f"cannot enter the run directory, {made} (a directory on the way is closed to it)"
    if res.returncode != 0:
        last = (res.stderr.strip().splitlines() or ["no output"])[-1]
        return f"cannot import {module} as this user ({last})"
    return None


def become(user: str, run_dir: Path, writes: list[Path]) -> None:
    """Hand `writes` (files the node writes after this) to `user`, then drop to it for good: no
    supplementary groups, real, effective and saved IDs all the user's. The kernel then also makes
    the process non-dumpable, so no other user's process can ptrace it or read its /proc files."""
    parent = os.getppid()
    entry = pwd.getpwnam(user)
    for directory in (run_dir, run_dir / "stats"):
        directory.mkdir(exist_ok=True)
        os.chmod(directory, 0o755)  # whatever root's umask made it: the user reads router.json here
    for path in writes:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW, 0o644)  # never a planted link
        try:
            os.fchown(fd, entry.pw_uid, entry.pw_gid)
        finally:
            os.close(fd)
    os.setgroups([])
    os.setresgid(entry.pw_gid, entry.pw_gid, entry.pw_gid)
    os.setresuid(entry.pw_uid, entry.pw_uid, entry.pw_uid)
    if os.getresuid() != (entry.pw_uid,) * 3 or os.getresgid() != (entry.pw_gid,) * 3:
        raise OSError(f"could not become {user}: uids {os.getresuid()}, gids {os.getresgid()}")
    die_with_parent()  # the change of user cleared it
    if os.getppid() != parent:
        os._exit(1)  # the launcher died before the signal was set again
