"""Each service as its own OS user (compose `services.X.user`): real users, a real --secure run.

The users are made for the test and removed after it. The runs need root and a Python that those
users can read; where this host's Python is closed to them (installed under /root, 0700), the run
tests are skipped with the launcher's own reason, and the mistakes test still runs."""

from __future__ import annotations

import os
import pwd
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from stack import privileges
from stack.compose import ComposeError, load
from tests.helpers import holostep, pids, start_holostep, wait_for_line

FLAT = "compose/flat.yaml"
SERVICES = ("recorder", "sim", "drive", "estimator", "supervisor")
root_only = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("useradd") is None, reason="needs root and useradd")


@pytest.fixture(scope="module")
def users():
    """One system user per service, removed after the module."""
    names = {svc: f"hstest-{svc}" for svc in SERVICES}
    made = []
    try:
        for name in names.values():
            subprocess.run(["userdel", name], capture_output=True)  # one left by a test run that was killed
            subprocess.run(
                ["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin", name],
                check=True,
                capture_output=True,
            )
            made.append(name)
        yield names
    finally:
        for name in made:
            subprocess.run(["userdel", name], capture_output=True)


@pytest.fixture
def open_dir():
    """A run directory's parent every user can enter (pytest's tmp_path is 0700, closed to them)."""
    path = Path(tempfile.mkdtemp(prefix="holostep-users-"))
    path.chmod(0o755)
    yield path
    shutil.rmtree(path, ignore_errors=True)


def _sets(users: dict[str, str]) -> list[str]:
    return [arg for svc, user in users.items() for arg in ("--set", f"{svc}.user={user}")]


def _runnable(users: dict[str, str], run_dir: Path) -> None:
    compose = load(FLAT, [f"{svc}.user={user}" for svc, user in users.items()])
    try:
        privileges.check(compose, None, run_dir)
    except ComposeError as exc:
        pytest.skip(f"this host cannot run services as other users: {str(exc).splitlines()[0]}")


def _as_user(user: str, paths: list[str]) -> dict[str, str]:
    """What each path gives when `user` opens it for reading: 'read' or the error's name."""
    entry = pwd.getpwnam(user)
    out = {}
    for path in paths:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child never returns into pytest, whatever happens
            try:
                os.close(read)
                try:
                    os.setgroups([])
                    os.setresgid(entry.pw_gid, entry.pw_gid, entry.pw_gid)
                    os.setresuid(entry.pw_uid, entry.pw_uid, entry.pw_uid)
                    with open(path, "rb") as fh:
                        fh.read(1)
                    answer = "read"
                except OSError as exc:
                    answer = type(exc).__name__
                os.write(write, answer.encode())
            finally:
                os._exit(0)
        os.close(write)
        os.waitpid(pid, 0)
        with os.fdopen(read) as fh:
            out[path] = fh.read()
    return out


def _uids(pid: int) -> list[int]:
    line = next(x for x in Path(f"/proc/{pid}/status").read_text().splitlines() if x.startswith("Uid:"))
    return [int(v) for v in line.split()[1:]]


@root_only
@pytest.mark.slow  # a 4 s realtime run
def test_each_service_runs_as_its_user_and_cannot_read_another_process_or_the_operator_secret(users, open_dir, reap):
    run = open_dir / "run"
    _runnable(users, run)
    proc = start_holostep(
        "up", FLAT, "--secure", "--set", "mode=realtime", "--set", "supervisor.duration_s=4", *_sets(users),
        "--run-dir", str(run),
    )  # fmt: skip
    reap.append(proc)
    wait_for_line(proc, "run started")
    running = pids(run)
    for node, pid in running.items():
        uid = pwd.getpwnam(users[node.split(".")[0]]).pw_uid
        assert _uids(pid) == [uid] * 4, (node, _uids(pid))  # real, effective, saved, filesystem
    others = [running["supervisor"], running["drive.1"], running["recorder"]]
    tried = _as_user(
        users["drive"],
        [*(f"/proc/{pid}/{leaf}" for pid in others for leaf in ("mem", "environ")), str(run / "secure" / "operator")],
    )
    assert all(v == "PermissionError" for v in tried.values()), tried  # drive.0's user, as a hijacked drive
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out[-3000:]
    assert (run / "summary.json").stat().st_uid == pwd.getpwnam(users["recorder"]).pw_uid
    assert len(list((run / "stats").glob("*.json"))) == len(running)


@root_only
def test_a_lockstep_run_as_other_users_is_the_same_run(users, open_dir):
    _runnable(users, open_dir / "x")
    base = ["up", FLAT, "--set", "supervisor.duration_s=0.5"]
    plain = holostep(*base, "--run-dir", str(open_dir / "plain"))
    apart = holostep(*base, *_sets(users), "--run-dir", str(open_dir / "apart"))
    assert plain.returncode == 0 and apart.returncode == 0, apart.stdout[-2000:] + apart.stderr[-2000:]
    hashes = [
        next(line for line in (open_dir / d / "summary.txt").read_text().splitlines() if "trajectory_hash" in line)
        for d in ("plain", "apart")
    ]
    assert hashes[0] == hashes[1], hashes


@root_only
def test_users_it_cannot_run_as_are_every_one_listed_exit_2(tmp_path):
    """tmp_path is 0700: closed to any other user, as a run directory under /root would be."""
    res = holostep(
        "up", FLAT, "--set", "sim.user=no-such-user-here", "--set", "drive.user=nobody", "--run-dir",
        str(tmp_path / "run"),
    )  # fmt: skip
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.strip().splitlines()
    assert any("services.sim.user 'no-such-user-here': no such user on this host" in line for line in lines), lines
    # a Python under /root stops it first; elsewhere the run directory does
    assert any("services.drive.user 'nobody': cannot" in line for line in lines), lines
    assert not (tmp_path / "run").exists()  # refused before anything started


def test_a_user_is_refused_when_holostep_is_not_root(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    with pytest.raises(ComposeError, match="needs holostep up run as root"):
        privileges.check(load(FLAT, ["drive.user=root"]), None, tmp_path / "run")
