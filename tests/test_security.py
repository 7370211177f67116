"""`holostep up --secure`: the generated ACL, and a rogue client that tries to drive the wheels.

The rogue is a real Zenoh client on the run's real router, putting well-formed WheelCommand
messages at full torque on every wheel's command key, ahead of the real ticks so that, if they
get through, they complete the plant's lockstep set before the drive agents do.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest
import zenoh

from schemas.codec import encode, encode_batch
from schemas.messages import BodyState, SlipEstimate, WheelCommand, WheelStates
from stack import keys, security
from stack.compose import build_node, load, routes
from stack.node import make_event
from stack.session import config
from tests.helpers import ROUTES, holostep, start_holostep, wait_for_line

FLAT = "compose/flat.yaml"
SHORT = ["--set", "supervisor.duration_s=0.5"]
SHORT_TICKS = 100  # 0.5 s at 200 Hz
TORQUE_LIMIT = 3.5  # compose/vehicles/default.yaml motor torque_limit, N m
ROUNDS_PER_S = 1000  # each round: a command per attacked wheel per session, 5x the control rate (200 Hz)


def declarations(tmp_path: Path) -> dict[str, dict]:
    """What the real services of flat.yaml declare, built as the workers build them."""
    compose = load(FLAT)
    decls = {}
    for service, index, node_id in compose.node_ids():
        node = build_node(compose, service, index, tmp_path)
        decls[node_id] = security.declaration(node, routes(compose), compose.services[service].role)
        node.close()
    return decls


def puts_of(acl: dict, subject: str) -> set[str]:
    rules = {r["id"]: r for r in acl["rules"]}
    policy = next(p for p in acl["policies"] if p["subjects"] == [subject])
    out = set()
    for rid in policy["rules"]:
        rule = rules[rid]
        if rule["messages"] == ["put"] and rule["flows"] == ["ingress"]:
            out |= {keys.unroute(keys.relative("flat", k)) for k in rule["key_exprs"]}
    return out


def test_acl_gives_each_node_only_its_own_outputs(tmp_path):
    acl = security.access_control("flat", declarations(tmp_path))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert puts_of(acl, "sim") == {"wheels/state", "body/state", "event/sim", "telemetry/sim"}
    for i in range(7):
        puts = puts_of(acl, f"drive.{i}")
        assert puts == {f"wheel/{i}/command", f"event/drive.{i}", f"telemetry/drive.{i}"}, puts
        others = [k for k in puts if "*" in k or (k.startswith("wheel/") and not k.startswith(f"wheel/{i}/"))]
        assert others == [], others  # nothing of another wheel's, no wildcard
    assert puts_of(acl, "supervisor") == {
        "wheels/ref",
        "supervisor/status",
        "event/supervisor",
        "telemetry/supervisor",
    }
    assert puts_of(acl, "recorder") == {"event/recorder"}
    assert puts_of(acl, security.OPERATOR) == {"estop", "body/command", "resume"}  # side inputs no node puts
    state_owners = [s["id"] for s in acl["subjects"] if "wheels/state" in puts_of(acl, s["id"])]
    assert state_owners == ["sim"]
    every_subject_has_a_user = all(s.get("usernames") for s in acl["subjects"])
    assert every_subject_has_a_user  # no wildcard subject: an unknown user matches no policy


def test_two_owners_of_one_key_are_refused():
    decls = {
        "sim": {"node": "sim", "subscribe": [], "put": ["wheel/*/state"], "liveliness": False},
        "fake": {"node": "fake", "subscribe": [], "put": ["wheel/2/state"], "liveliness": False},
    }
    with pytest.raises(security.SecurityError, match="both put"):
        security.check_outputs(decls)
    security.check_outputs({"sim": decls["sim"]})


class Rogue(threading.Thread):
    """Waits for the run's router, then tries to open as nobody, with a wrong password, and as
    other nodes (the estimator, and drive 0 for the other wheels), and floods wheel commands."""

    def __init__(self, run: Path, secure: bool, passwords: dict[str, str]) -> None:
        super().__init__(daemon=True)
        self.dir, self.secure, self.passwords = run, secure, passwords
        self.stop = threading.Event()
        self.refused: list[str] = []
        self.opened: list[str] = []
        self.sent = 0

    def _open(self, endpoint: str, name: str, user: str | None, pw: str | None) -> zenoh.Session | None:
        extra = {"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": pw} if user else None
        try:
            session = zenoh.open(config("client", connect=[endpoint], extra=extra))
        except zenoh.ZError:
            self.refused.append(name)
            return None
        self.opened.append(name)
        return session

    def run(self) -> None:
        router = self.run_dir_file("router.json")
        endpoint = json.loads(router.read_text())["endpoints"][0]
        attempts = [("plain", None, None), ("wrong-password", "drive.0", "not-the-password")]
        if self.secure:  # what a node holds: its own login, valid, used for what it may not put
            attempts += [(u, u, self.passwords[u]) for u in ("estimator", "drive.0")]
        sessions = [s for name, u, p in attempts if (s := self._open(endpoint, name, u, p)) is not None]
        # as drive.0 it may put wheel/0/command (that is its own key): it attacks the others
        wheels = {name: [i for i in range(7) if name != f"drive.{i}"] for name in self.opened}
        pubs = [
            [(i, s.declare_publisher(keys.absolute("flat", ROUTES.wire(f"wheel/{i}/command")))) for i in wheels[name]]
            for name, s in zip(self.opened, sessions, strict=True)
        ]
        tick = 0
        while not self.stop.is_set() and pubs:
            for session_pubs in pubs:
                for i, pub in session_pubs:
                    payload, encoding = encode(
                        WheelCommand(tick=tick % 400, wheel=i, torque=TORQUE_LIMIT, v_ref=0.0, v=0.0, tau=TORQUE_LIMIT)
                    )
                    pub.put(payload, encoding=encoding)
                    self.sent += 1
            tick += 1
            time.sleep(1.0 / ROUNDS_PER_S)
        for s in sessions:
            s.close()

    def run_dir_file(self, name: str, timeout: float = 60) -> Path:
        path = self.dir / name
        deadline = time.monotonic() + timeout
        while not path.is_file():
            assert time.monotonic() < deadline, f"no {path}"
            time.sleep(0.01)
        return path


def secure_up(run: Path, passwords: dict[str, str], *args: str):
    """`holostep up FLAT --secure` with the passwords given on a pipe (--credentials-fd), as a
    deployment's secret store would: the test then holds the one login its insider abuses."""
    fd = security.hand_over(json.dumps(passwords))
    try:
        return start_holostep("up", FLAT, *args, "--secure", "--credentials-fd", str(fd), "--run-dir", str(run),
                              pass_fds=(fd,))  # fmt: skip
    finally:
        os.close(fd)


def flat_passwords() -> dict[str, str]:
    return security.new_passwords([n for _, _, n in load(FLAT).node_ids()])


def run_with_rogue(run: Path, reap: list, secure: bool, kind: type[Rogue] = Rogue) -> tuple[int, dict, Rogue, str]:
    passwords = flat_passwords()
    rogue = kind(run, secure, passwords)
    rogue.start()
    open_args = ("up", FLAT, *SHORT, "--run-dir", str(run))
    proc = secure_up(run, passwords, *SHORT) if secure else start_holostep(*open_args)
    reap.append(proc)
    try:
        out, _ = proc.communicate(timeout=120)
    finally:
        rogue.stop.set()
        rogue.join(timeout=10)
    summary = json.loads((run / "summary.json").read_text())
    return proc.returncode, summary, rogue, out


@pytest.mark.slow  # three runs: 16-31 s here
def test_rogue_commands_never_reach_the_plant_with_secure(tmp_path, reap):
    clean = holostep("run", FLAT, *SHORT, "--inprocess", "--run-dir", str(tmp_path / "clean"))
    assert clean.returncode == 0, clean.stderr[-2000:]
    reference = json.loads((tmp_path / "clean" / "summary.json").read_text())

    rc, secured, rogue, out = run_with_rogue(tmp_path / "secure", reap, secure=True)
    assert rc == 0, out[-3000:]
    assert rogue.refused == ["plain", "wrong-password"]
    assert rogue.opened == ["estimator", "drive.0"]  # authenticated, but not allowed to put these keys
    assert rogue.sent > 5_000, rogue.sent
    assert secured["trajectory_hash"] == reference["trajectory_hash"]
    plant = json.loads((tmp_path / "secure" / "stats" / "sim.json").read_text())
    for i in range(7):  # exactly what drive i put (a step each, and any lockstep re-sends): nothing forged got in
        drive = json.loads((tmp_path / "secure" / "stats" / f"drive.{i}.json").read_text())
        sent = drive["steps"] + drive["resent"]
        assert plant["received"][f"wheel/{i}/command"] <= sent, (i, sent, plant["received"])

    rc, open_run, rogue, out = run_with_rogue(tmp_path / "open", reap, secure=False)
    assert "plain" in rogue.opened  # no auth: anyone connects
    assert rogue.sent > 5_000, rogue.sent
    got = json.loads((tmp_path / "open" / "stats" / "sim.json").read_text())["received"]
    drives = [json.loads((tmp_path / "open" / "stats" / f"drive.{i}.json").read_text()) for i in range(7)]
    forged = sum(got.get(f"wheel/{i}/command", 0) - d["steps"] - d["resent"] for i, d in enumerate(drives))
    assert forged > 1000, got  # the plant took the rogue's commands beside the drives' own
    assert rc != 0 or open_run["trajectory_hash"] != reference["trajectory_hash"]
    print(
        f"clean {reference['trajectory_hash']}, secure+rogue {secured['trajectory_hash']} (rc 0), "
        f"open+rogue {open_run['trajectory_hash']} (rc {rc}, {forged} forged taken by the plant, {rogue.sent} sent)"
    )


class Insider(Rogue):
    """A compromised node: it logs in with its own credentials and puts only where its ACL allows."""

    user = ""

    def run(self) -> None:
        endpoint = json.loads(self.run_dir_file("router.json").read_text())["endpoints"][0]
        session = self._open(endpoint, self.user, self.user, self.passwords[self.user])
        if session is None:
            return
        pub = session.declare_publisher(keys.absolute("flat", ROUTES.wire(self.key)))
        tick = 0
        while not self.stop.wait(self.every_s):
            payload, encoding = self.payload(tick)
            pub.put(payload, encoding=encoding)
            self.sent += 1
            tick += 1
        session.close()

    def payload(self, tick: int) -> tuple[bytes, zenoh.Encoding]:
        return encode(self.forged(tick))


class WrongWheel(Insider):
    """Drive 6 on its own key, claiming wheel 3 inside: a drive commanding another wheel."""

    user, key, every_s = "drive.6", "wheel/6/command", 1.0 / ROUNDS_PER_S

    def forged(self, tick: int) -> WheelCommand:
        return WheelCommand(tick=tick % 400, wheel=3, torque=-TORQUE_LIMIT, v_ref=0.0, v=0.0, tau=TORQUE_LIMIT)


class FinishForger(Insider):
    """Drive 0 on its own event key, saying the climb succeeded."""

    user, key, every_s = "drive.0", "event/drive.0", 0.02

    def forged(self, tick: int) -> object:
        return make_event("drive.0", "run.finished", "climbed the step", tick=1, ok=True, climbed=True)


class TelemetryForger(Insider):
    """Drive 0 on its own telemetry key, in a batch that says it comes from drive 0, reporting what
    only other nodes put: every wheel's state, the body's state, another wheel's command, and its
    own key carrying another type. Each would rewrite the recording (its hash is the wheel states')."""

    user, key, every_s = "drive.0", "telemetry/drive.0", 0.005

    def payload(self, tick: int) -> tuple[bytes, zenoh.Encoding]:
        t, n = tick % SHORT_TICKS, 7
        entries = [
            WheelStates(tick=t, t=t / 200, angle=[9.0] * n, omega=[9.0] * n, load=[0.0] * n),
            BodyState(tick=t, t=t / 200, link_angles=None, pitch=0.0, roll=0.0, pose=[9.0, 0, 0.5, 0, 0, 0, 1]),
            WheelCommand(tick=t, wheel=3, torque=0.0, v_ref=0.0, v=0.0, tau=0.0),
            WheelCommand(tick=t, wheel=3, torque=0.0, v_ref=0.0, v=0.0, tau=0.0),
            SlipEstimate(tick=t, method="x", e=[0.0] * n, cond1=[False] * n, cond2=[False] * n, c_i=[0.0] * n, c=0.0),
        ]
        where = ["wheels/state", "body/state", "wheel/3/command", "wheel/0/command", "wheel/0/command"]
        rows = [(k, tick, time.time(), type(m), encode(m)[0]) for k, m in zip(where, entries, strict=True)]
        return encode_batch("drive.0", rows)


def attacked(tmp_path: Path, reap: list, insider: type[Insider]) -> tuple[dict, Path, Rogue, int, str]:
    """The clean in-process run's summary, then a --secure run with the insider putting throughout."""
    clean = holostep("run", FLAT, *SHORT, "--inprocess", "--run-dir", str(tmp_path / "clean"))
    assert clean.returncode == 0, clean.stderr[-2000:]
    reference = json.loads((tmp_path / "clean" / "summary.json").read_text())
    run = tmp_path / "attacked"
    rc, _, attacker, out = run_with_rogue(run, reap, True, insider)
    return reference, run, attacker, rc, out


@pytest.mark.slow  # two runs, about 20 s here
def test_a_drive_claiming_another_wheel_on_its_own_key_is_refused_and_changes_nothing(tmp_path, reap):
    reference, run, insider, rc, out = attacked(tmp_path, reap, WrongWheel)
    assert rc == 0, out[-3000:]
    assert insider.opened == ["drive.6"] and insider.sent > 1_000, (insider.opened, insider.sent)
    assert json.loads((run / "summary.json").read_text())["trajectory_hash"] == reference["trajectory_hash"]
    for consumer in ("sim", "estimator"):  # both take wheel/6/command: both refuse the forgery, counted
        stats = json.loads((run / "stats" / f"{consumer}.json").read_text())
        assert stats["rejected"].get("holostep/flat/wheel/6/command", 0) > 100, (consumer, stats["rejected"])
    assert "input.forged" in out and "wheel=3 on wheel/6/command" in out, out[-3000:]


@pytest.mark.slow  # two runs, about 20 s here
def test_a_run_finished_from_a_node_that_does_not_own_the_mission_is_refused(tmp_path, reap):
    reference, run, forger, rc, out = attacked(tmp_path, reap, FinishForger)
    assert rc == 0 and forger.sent > 10, (forger.sent, out[-3000:])
    assert "refused run.finished from drive.0: only supervisor ends the run" in out, out[-3000:]
    assert "run finished (ok): drive done" in out, out[-3000:]  # the supervisor's own, at the mission's end
    got = json.loads((run / "summary.json").read_text())
    assert (got["ticks"], got["trajectory_hash"]) == (reference["ticks"], reference["trajectory_hash"])
    refused = json.loads((run / "stats" / "recorder.json").read_text())["rejected"]
    assert refused.get("holostep/flat/event/drive.0", 0) > 10, refused  # the recorder's runner: counted, not recorded
    assert "input.forged" in out and "only supervisor ends the run" in out, out[-3000:]


@pytest.mark.slow  # two runs, about 20 s here
def test_a_node_reporting_other_nodes_outputs_in_its_telemetry_changes_no_recording(tmp_path, reap):
    reference, run, forger, rc, out = attacked(tmp_path, reap, TelemetryForger)
    assert rc == 0 and forger.opened == ["drive.0"] and forger.sent > 20, (forger.sent, out[-3000:])
    got = json.loads((run / "summary.json").read_text())
    assert (got["ticks"], got["trajectory_hash"]) == (reference["ticks"], reference["trajectory_hash"])
    refused = json.loads((run / "stats" / "recorder.json").read_text())["rejected"]
    # five forged entries a batch, every batch: counted on the key they came on
    assert refused.get("holostep/flat/telemetry/drive.0", 0) >= 5 * forger.sent // 2, (refused, forger.sent)
    for why in (
        "wheels/state is not one of its outputs",
        "body/state is not one of its outputs",
        "wheel/3/command is not one of its outputs",
        "wheel=3 on wheel/0/command",
        "wheel/0/command carries SlipEstimate, declared WheelCommand",
    ):
        assert f"forged entry from drive.0: {why}" in out, why


def _holding(root: Path, secrets_: dict[str, str]) -> dict[str, list[str]]:
    """Which files under `root` hold which of the passwords."""
    found: dict[str, list[str]] = {}
    for path in root.rglob("*"):
        if path.is_file():
            data = path.read_bytes()
            found.update({str(path.relative_to(root)): [u for u, p in secrets_.items() if p.encode() in data]})
    return {k: v for k, v in found.items() if v}


def test_no_file_or_process_listing_holds_a_nodes_password(tmp_path, reap):
    """Each worker gets its own password on a pipe; the router's dictionary never touches the disk;
    only the operator's login is at rest. Checked while the run goes and after it."""
    passwords = flat_passwords()
    nodes = {u: p for u, p in passwords.items() if u != security.OPERATOR}
    run = tmp_path / "run"
    proc = secure_up(run, passwords, "--set", "supervisor.duration_s=2")
    reap.append(proc)
    wait_for_line(proc, "run started")
    assert _holding(run, nodes) == {}, "a file of the running set holds a node's password"
    pids = json.loads((run / "processes.json").read_text())
    for node_id, pid in pids.items():  # argv and environment are readable by other users
        for what in ("cmdline", "environ"):
            data = Path(f"/proc/{pid}/{what}").read_bytes()
            assert not any(p.encode() in data for p in passwords.values()), (node_id, what)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out[-3000:]
    assert _holding(run, passwords) == {"secure/operator": [security.OPERATOR]}
    assert (run / "secure" / "operator").stat().st_mode & 0o077 == 0


def test_credentials_handed_over_must_name_every_node_and_say_what_is_missing(tmp_path):
    given = {u: p for u, p in flat_passwords().items() if u not in ("drive.3", "recorder")}
    fd = security.hand_over(json.dumps(given))
    try:
        res = holostep("up", FLAT, "--secure", "--credentials-fd", str(fd), "--run-dir", str(tmp_path), pass_fds=(fd,))
    finally:
        os.close(fd)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "no password for recorder, drive.3" in res.stderr, res.stderr  # in start order
    res = holostep("up", FLAT, "--credentials-fd", "0", "--run-dir", str(tmp_path))
    assert res.returncode == 2 and "--credentials-fd needs --secure" in res.stderr, res.stderr


def test_estop_reaches_a_secure_run_as_the_operator_only(tmp_path, reap):
    run = tmp_path / "run"
    proc = start_holostep("up", FLAT, "--secure", "--set", "supervisor.duration_s=60", "--run-dir", str(run))
    reap.append(proc)
    wait_for_line(proc, "run started")
    endpoint = json.loads((run / "router.json").read_text())["endpoints"][0]
    plain = holostep("estop", "--robot", "flat", "--connect", endpoint, "--reason", "no login")
    assert plain.returncode != 0 and plain.stderr.count("\n") <= 2, plain.stderr  # refused, in a line or two
    assert proc.poll() is None  # the run goes on
    res = holostep("estop", "--robot", "flat", "--run-dir", str(run), "--reason", "operator button")
    assert res.returncode == 0, res.stderr
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out[-2000:]
    assert "fault.safe_stop" in out and "operator button" in out


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["up", FLAT, "--secure", "--set", "router.embedded=false"], "secure needs embedded: true"),
        (["up", FLAT, "--secure", "--set", "router.session=peer"], "secure needs session: client"),
        (["up", FLAT, "--host", "plant"], "--host plant: the file has no router.hosts"),
        (["up", "tests/compose/two_hosts.yaml", "--host", "moon"], "--host moon: not in router.hosts"),
        (["up", "tests/compose/two_hosts.yaml", "--host", "plant", "--secure"], "needs --certs DIR"),
        (["up", "tests/compose/two_hosts.yaml", "--set", "services.sim.host=moon"], "'moon' is not in router.hosts"),
        (["certs", "/tmp/holostep-never-written", "plant"], "expected HOST=ADDRESS"),
    ],
)
def test_security_and_host_mistakes_are_one_line_exit_2(args, says):
    res = holostep(*args, timeout=60)
    assert res.returncode == 2, res.stdout[-1000:] + res.stderr[-1000:]
    assert says in res.stderr and res.stderr.count("\n") == 1, res.stderr
