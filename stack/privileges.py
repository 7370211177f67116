"""A service run as its own OS user: its worker sheds root before it hears any message.

Per-node credentials keep a hijacked node to its own keys, but a process can read the memory and
credential of any other process of the same OS user (ptrace, /proc/PID/mem). A service given a
`user` in the compose file runs as that user, so it cannot (docs/runtime.md, Threat model).
"""

from __future__ import annotations

import os
import pwd
from pathlib import Path

from stack.compose import Compose, ComposeError


def check(compose: Compose, host: str | None, run_dir: Path) -> None:
    """Every service of this host with a `user` needs a launcher run as root, the user to exist here,
    and the user to reach this Python and the run directory; all such mistakes in one error, before
    anything starts."""
    problems = []
    for name, svc in compose.services.items():
        if svc.user is None or (host is not None and svc.host != host):
            continue
        where = f"{compose.source}: services.{name}.user {svc.user!r}"
        try:
            entry = pwd.getpwnam(svc.user)
        except KeyError:
            problems.append(f"{where}: no such user on this host (create it, e.g. useradd --system {svc.user})")
            continue
        if os.geteuid() != 0:
            problems.append(f"{where}: running a service as another user needs holostep up run as root")
            continue
        stdlib = Path(os.__file__).parent
        made = next(p for p in (run_dir, *run_dir.parents) if p.exists())  # the launcher makes the rest, 0755
        for path, what in ((stdlib, "this Python's library"), (made, "the run directory")):
            if not _reachable_as(entry, path):
                problems.append(f"{where}: cannot reach {what}, {path} (a directory on the way is closed to it)")
    if problems:
        raise ComposeError("\n".join(problems))


def _reachable_as(entry: pwd.struct_passwd, path: Path) -> bool:
    """Whether `entry`'s user can list and enter `path`: asked in a forked child that becomes it,
    because the kernel's answer depends on every directory on the way."""
    pid = os.fork()
    if pid == 0:  # the child: no Python cleanup, only the answer as its exit code
        try:
            os.setgroups([])
            os.setresgid(entry.pw_gid, entry.pw_gid, entry.pw_gid)
            os.setresuid(entry.pw_uid, entry.pw_uid, entry.pw_uid)
            os._exit(0 if os.access(path, os.R_OK | os.X_OK) else 1)
        except BaseException:
            os._exit(2)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 0


def become(user: str, writes: list[Path]) -> None:
    """Hand `writes` (files the node writes after this) to `user`, then drop to it for good: no
    supplementary groups, real, effective and saved IDs all the user's. The kernel then also makes
    the process non-dumpable, so no other user's process can ptrace it or read its /proc files."""
    entry = pwd.getpwnam(user)
    for path in writes:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
        os.chown(path, entry.pw_uid, entry.pw_gid)
    os.setgroups([])
    os.setresgid(entry.pw_gid, entry.pw_gid, entry.pw_gid)
    os.setresuid(entry.pw_uid, entry.pw_uid, entry.pw_uid)
    if os.getresuid() != (entry.pw_uid,) * 3 or os.getresgid() != (entry.pw_gid,) * 3:
        raise OSError(f"could not become {user}: uids {os.getresuid()}, gids {os.getresgid()}")
