"""`holostep up`: a router, one OS process per replica, readiness, the run, an ordered stop.

No child outlives the launcher: children get PR_SET_PDEATHSIG, so even a SIGKILLed
launcher takes them down, and every normal or abnormal end stops them by PID.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import zenoh

from schemas.codec import SchemaError, decode, encode
from schemas.messages import Event
from stack import hosts, keys, logs, realtime, security
from stack.children import start_child, worker_env
from stack.commands import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from stack.compose import Compose, finishers
from stack.dataflow import refused_event
from stack.node import EventBudget, make_event
from stack.session import open_client, open_router

POLL_S = 0.02
DRAIN_S = 0.2
FAULT_HOLD_S = 0.5  # a faulted set runs on, safely stopped, so its zero torque reaches the motors and the file


_echo_lock = threading.Lock()


def echo_line(line: str) -> None:
    """Log pumps of many children print at once: one whole line at a time."""
    with _echo_lock:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


REFUSED_EVENTS = EventBudget(in_full=20)  # a forger's flood must not become a flood of lines


@dataclass
class Child:
    service: str
    index: int
    node_id: str
    proc: subprocess.Popen
    restarts: int = 0


class Launcher:
    def __init__(
        self,
        compose: Compose,
        run_dir: Path,
        echo: Callable[[str], None] = echo_line,
        host: str | None = None,
        certs: Path | None = None,
        passwords: dict[str, str] | None = None,
    ) -> None:
        """`host`: start only that host's services (compose `router.hosts`); None: all of them here.
        `certs`: the `holostep certs` directory, for TLS between hosts under `router.secure`.
        `passwords`: under --secure, each local node's and the operator's (None: fresh ones); they
        stay in this process and reach each worker on its own inherited pipe."""
        self.compose = compose
        self.host = host
        self.certs = certs
        self.secure = compose.router.secure
        self.passwords = passwords
        self.peers: dict[str, str] = {}
        self.session: zenoh.Session | None = None
        self.subs: list = []
        self.run_dir = run_dir
        self.echo = echo
        self.robot = compose.robot_name
        self.children: dict[str, Child] = {}
        self.alive: set[str] = set()
        self.lost: list[str] = []
        self.said_stopped: set[str] = set()  # nodes whose last event (node.stopped) the router passed on
        self.outcome: tuple[int, str] | None = None
        self.lock = threading.Lock()
        self.running = False
        self.log_threads: list[threading.Thread] = []
        self.rejoining: set[str] = set()  # restarted; they get run/start again once their token is up
        self.start_message: tuple[bytes, zenoh.Encoding] | None = None
        self.hung: set[str] = set()  # lost their token while running; killed so their restart policy applies
        self.finishers = finishers(compose)  # whose run.finished ends the run (the mission's owner)
        self.refused_events = 0

    # ---- start --------------------------------------------------------------------------
    def run(self) -> int:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "logs").mkdir(exist_ok=True)
        (self.run_dir / "compose.json").write_text(self.compose.model_dump_json(indent=2))
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            if self.secure:
                self.peers = hosts.peer_passwords(self.compose, self.host, self.certs)
                if self.passwords is None:
                    self.passwords = security.new_passwords([n for _, _, n in self._local_nodes()])
                security.write_operator(self.run_dir, self.passwords[security.OPERATOR])
            else:
                self._open()  # under --secure the router opens once the nodes have declared their keys
            if self._start_in_order():
                self._start()
                self._monitor()
                if self.outcome is not None and self.outcome[0] == EXIT_FAILED:
                    time.sleep(FAULT_HOLD_S)
        finally:
            self._stop_all()
            for sub in self.subs:
                sub.undeclare()
            if self.session is not None:
                self.session.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        code, why = self.outcome or (EXIT_FAILED, "stopped")
        self.echo(f"holostep: {why}")
        logs.print_summary(self.run_dir, self.echo)
        return code

    def _local_nodes(self) -> list[tuple[str, int, str]]:
        return [n for n in self.compose.node_ids() if self._is_local(n[0])]

    def _is_local(self, service: str) -> bool:
        return self.host is None or self.compose.services[service].host == self.host

    def _open(self, extra: dict | None = None) -> None:
        """The router (or a client of an external one), router.json for the workers, and the
        launcher's own subscribers: every node's events and liveliness token."""
        router = self.compose.router
        links = hosts.router_links(self.compose, self.host, self.certs)
        if router.embedded:
            realtime.raise_priority(router.priority)  # before the router's threads start: they inherit it
            self.session, endpoint = open_router(
                router.port,
                {**links.extra, **(extra or {})},
                links.listen,
                links.connect,
                self.compose.timeouts.lease_ms,
            )
            endpoints = [endpoint]
        else:
            self.session, endpoints = (
                open_client(router.endpoints, self.compose.timeouts.lease_ms),
                list(router.endpoints),
            )
        tmp = self.run_dir / ".router.json"
        tmp.write_text(json.dumps({"endpoints": endpoints}, indent=2))
        tmp.rename(self.run_dir / "router.json")  # workers may be polling for it: never half a file
        self.subs = [
            self.session.declare_subscriber(keys.absolute(self.robot, f"{keys.EVENTS}/**"), self._on_event),
            self.session.liveliness().declare_subscriber(
                keys.absolute(self.robot, f"{keys.NODE_TOKENS}/**"), self._on_token, history=True
            ),
        ]
        where = f" (host {self.host}: {', '.join(links.listen + links.connect)})" if self.host else ""
        secure = ", secure" if self.secure else ""
        self.echo(f"holostep: router {', '.join(endpoints)}{where}{secure}, run dir {self.run_dir}")

    def _spawn(self, service: str, index: int, node_id: str, restarts: int = 0) -> None:
        log = (self.run_dir / "logs" / f"{node_id}.log").open("ab")
        # under --secure the node's own password, and only its own, on a pipe the child inherits
        handed = [security.hand_over(self.passwords[node_id])] if self.passwords is not None else []
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "stack.worker", str(self.run_dir), service, str(index), *map(str, handed)],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                preexec_fn=start_child,
                process_group=0,  # a terminal's Ctrl-C reaches the launcher, which stops us in order
                env=worker_env(),
                pass_fds=handed,
            )
        finally:
            for fd in handed:
                os.close(fd)
        self.children[node_id] = Child(service, index, node_id, proc, restarts)
        thread = threading.Thread(target=self._pump, args=(node_id, proc.stdout, log), daemon=True)
        thread.start()
        self.log_threads.append(thread)

    def _pump(self, node_id: str, stream: IO[bytes], log: IO[bytes]) -> None:
        with log:
            for raw in stream:
                log.write(raw)
                log.flush()
                self.echo(f"{node_id:>12} | {raw.decode(errors='replace').rstrip()}")

    def _write_pids(self) -> None:
        pids = {node_id: c.proc.pid for node_id, c in self.children.items()}
        (self.run_dir / "processes.json").write_text(json.dumps(pids, indent=2))

    def _start_in_order(self) -> bool:
        """One service at a time, each ready (every replica's token up) before the next starts:
        what a service publishes while it configures (a bridge bringing up its drives) reaches
        the recorder, listed first, instead of going out before anyone listens."""
        deadline = time.monotonic() + self.compose.timeouts.ready_s
        waves: dict[str, list[tuple[int, str]]] = {}
        for service, index, node_id in self.compose.node_ids():
            waves.setdefault(service, []).append((index, node_id))
        for service, members in waves.items():
            ids = {node_id for _, node_id in members}
            if self._is_local(service):
                for index, node_id in members:
                    self._spawn(service, index, node_id)
                self._write_pids()
            if self.session is None:  # --secure: built and declared now, joined once the router is up
                if self._is_local(service) and not self._wait_declared(ids, deadline):
                    return False
            elif not self._wait_ready(ids, deadline):  # another host's service: its tokens, through the routers
                return False
        if self.session is None:
            local = [n for _, _, n in self._local_nodes()]
            decls = security.read_declarations(self.run_dir, local) or {}
            try:
                security.check_outputs(decls)
            except security.SecurityError as exc:
                self._finish(EXIT_USAGE, str(exc))
                return False
            others = [h for h in self.compose.router.hosts if h != self.host] if self.host else []
            acl = security.access_control(self.robot, decls, others)
            users = security.dictionary(self.passwords or {}, self.peers)
            try:
                self._open(security.router_config(self.run_dir, acl, users))
            finally:
                os.close(users)  # read by the router as it opened
            return self._wait_ready({n for _, _, n in self.compose.node_ids()}, deadline)
        return True

    def _wait_declared(self, want: set[str], deadline: float) -> bool:
        while self.outcome is None:
            if security.read_declarations(self.run_dir, sorted(want)) is not None:
                return True
            if self._check_children():
                return False
            if time.monotonic() > deadline:
                self._finish(EXIT_FAILED, f"not declared within {self.compose.timeouts.ready_s:g} s: {sorted(want)}")
                return False
            time.sleep(POLL_S)
        return False

    def _wait_ready(self, want: set[str], deadline: float) -> bool:
        while self.outcome is None:
            with self.lock:
                if want <= self.alive:
                    return True
                missing = sorted(want - self.alive)
            if self._check_children():
                return False
            if time.monotonic() > deadline:
                self._finish(EXIT_FAILED, f"not ready within {self.compose.timeouts.ready_s:g} s: {', '.join(missing)}")
                return False
            time.sleep(POLL_S)
        return False

    def _start(self) -> None:
        """The launcher of the primary host (the first service's), or the only one, starts the run;
        the others have seen every node's token as well and now watch the run until it ends."""
        nodes = [n for _, _, n in self.compose.node_ids()]
        self.running = True
        if self.host is not None and self.host != self.compose.primary_host():
            self.echo(f"holostep: all {len(nodes)} nodes ready; host {self.compose.primary_host()} starts the run")
            return
        self.start_message = encode(self.compose.run_info(self.run_dir))
        self._put_start()
        self.echo(f"holostep: all {len(nodes)} nodes ready; run started ({self.compose.mode})")

    def _put_start(self) -> None:
        """Blocking, not dropped: a run/start lost under load left a whole set idle (seen once, on a
        machine at load 12; that it was a drop is the likeliest cause, not a proven one)."""
        payload, encoding = self.start_message
        self.session.put(
            keys.absolute(self.robot, keys.RUN_START),
            payload,
            encoding=encoding,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    # ---- watch --------------------------------------------------------------------------
    def _on_token(self, sample: zenoh.Sample) -> None:
        node_id = str(sample.key_expr).rsplit("/", 1)[-1]
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(node_id)
            else:
                self.alive.discard(node_id)
                if self.running and self.outcome is None:
                    self.lost.append(node_id)

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = decode(sample.payload.to_bytes(), sample.encoding, Event)
        except SchemaError:
            return
        why = refused_event(str(sample.key_expr).rsplit("/", 1)[-1], event.source, event.kind, self.finishers)
        if why is not None:
            self.refused_events += 1
            if REFUSED_EVENTS.allows(self.refused_events):
                self.echo(f"holostep: refused {why} (count {self.refused_events})")
            return
        if event.level in ("warning", "error", "critical") or event.kind in ("run.finished", "progress"):
            self.echo(f"{event.source:>12} ! {event.level} {event.kind} {event.text}")
        if event.kind == "node.stopped":
            with self.lock:
                self.said_stopped.add(event.source)
        if event.kind == "run.finished":
            ok = bool(event.data.get("ok", True))
            self._finish(EXIT_OK if ok else EXIT_FAILED, f"run finished ({'ok' if ok else 'failed'}): {event.text}")
        elif event.level == "critical":
            self._finish(EXIT_FAILED, f"critical fault from {event.source}: {event.kind} {event.text}")

    def _on_signal(self, signum: int, _frame: object) -> None:
        self._finish(EXIT_INTERRUPTED, f"interrupted by {signal.Signals(signum).name}")

    def _finish(self, code: int, why: str) -> None:
        with self.lock:
            if self.outcome is None:
                self.outcome = (code, why)

    def _announce(self, kind: str, text: str, level: str, **data: object) -> None:
        """The launcher's view of a fault as an event, so the recording shows who died and when even
        when the dead node is the one that would have reported it (the supervisor)."""
        if self.session is None:
            return
        payload, encoding = encode(make_event("launcher", kind, text, level, **data))
        with contextlib.suppress(zenoh.ZError):  # best effort: the exit code and the log still say it
            self.session.put(keys.absolute(self.robot, f"{keys.EVENTS}/launcher"), payload, encoding=encoding)

    def _rejoin(self) -> None:
        """A restarted node waits for run/start like any other: send it again once it is ready
        (the others ignore a second one)."""
        with self.lock:
            ready = self.rejoining & self.alive
            self.rejoining -= ready
        if ready and self.session is not None and self.start_message is not None:
            self._put_start()
            self.echo(f"holostep: {', '.join(sorted(ready))} rejoined the run")

    def _monitor(self) -> None:
        while self.outcome is None:
            if self._check_children():
                return
            self._rejoin()
            with self.lock:
                lost = [n for n in self.lost if n not in self.hung]
            if lost:
                time.sleep(POLL_S)  # a dead process loses its token first: name the exit if there is one
                if self._check_children():
                    return
                with self.lock:
                    lost = [n for n in self.lost if n not in self.hung]  # a restarted child is no longer lost
                for node_id in [n for n in lost if self._restartable(n)]:
                    self._kill_hung(node_id)
                    lost.remove(node_id)
                if lost:
                    why = f"lost liveliness of {', '.join(lost)} (process still running)"
                    self._finish(EXIT_FAILED, why)
                    self._announce("fault.node_lost", why, "critical", nodes=lost)
                    return
            time.sleep(POLL_S)

    def _restartable(self, node_id: str) -> bool:
        child = self.children.get(node_id)
        if child is None or child.proc.poll() is not None:
            return False
        policy = self.compose.services[child.service].restart
        return policy.policy == "on-failure" and child.restarts < policy.max_restarts

    def _kill_hung(self, node_id: str) -> None:
        """A hung process (its token gone past the lease, its PID still there) is a failure too:
        SIGKILL it by PID, and the restart policy takes it from there."""
        child = self.children[node_id]
        self.echo(f"holostep: {node_id} (pid {child.proc.pid}) lost its token while running; killing it")
        self._announce("node.hung", f"{node_id} lost its liveliness token; killed for a restart", "error")
        with self.lock:
            self.hung.add(node_id)
        child.proc.kill()

    def _check_children(self) -> bool:
        """True when a child's exit ends the run; restarts those whose policy allows it."""
        for node_id, child in list(self.children.items()):
            rc = child.proc.poll()
            if rc is None:
                continue
            policy = self.compose.services[child.service].restart
            if policy.policy == "on-failure" and rc != 0 and child.restarts < policy.max_restarts:
                why = f"{node_id} exited with {_describe_rc(rc)}; restart {child.restarts + 1}/{policy.max_restarts}"
                self.echo(f"holostep: {why}")
                self._announce("node.restarted", why, "error", node=node_id, restarts=child.restarts + 1)
                with self.lock:
                    self.lost = [n for n in self.lost if n != node_id]
                    self.hung.discard(node_id)
                    self.alive.discard(node_id)
                    self.rejoining.add(node_id)
                self._spawn(child.service, child.index, node_id, child.restarts + 1)
                self._write_pids()
                continue
            why = f"{node_id} (pid {child.proc.pid}) exited with {_describe_rc(rc)}"
            self._finish(EXIT_FAILED, why)
            if self.running:
                self._announce("fault.node_exited", why, "critical", node=node_id)
            return True
        return False

    # ---- stop ---------------------------------------------------------------------------
    def _stop_all(self) -> None:
        """Every service but the first, signalled in reverse start order (control, then the plant)
        and stopped together; then the first-listed one, the recorder, so it sees everything.
        Waiting for each service in turn cost over 2 s on a loaded machine."""
        children = list(self.children.values())
        first = next(iter(self.compose.services))  # on another host, nothing here is stopped last
        rest = [c for c in reversed(children) if c.service != first]
        self._stop(rest)
        if self._is_local(first) and self.running:  # nothing to drain from a run that never started
            remote = {n for s, _, n in self.compose.node_ids() if not self._is_local(s)}
            self._drain({c.node_id for c in rest if c.proc.returncode == 0} | remote)  # a killed node says nothing
        self._stop([c for c in children if c.service == first])
        for thread in self.log_threads:
            thread.join(timeout=1.0)

    def _drain(self, stopped: set[str]) -> None:
        """Before the recorder stops: the stopped nodes' last words reached the router (their
        node.stopped events came back to us), and a moment for the recorder, which hears them
        from the same router, to take them. Without it a loaded machine lost a run's last ticks."""
        deadline = time.monotonic() + self.compose.timeouts.stop_s
        while time.monotonic() < deadline:
            with self.lock:
                if stopped <= self.said_stopped:
                    break
            time.sleep(POLL_S)
        time.sleep(DRAIN_S)

    def _stop(self, wave: list[Child]) -> None:
        running = [c for c in wave if c.proc.poll() is None]
        with self.lock:
            alive = set(self.alive)
        for child in running:
            # not yet signalled, still running, and its token gone: hung, and SIGTERM would wait stop_s for nothing
            child.proc.send_signal(signal.SIGTERM if child.node_id in alive else signal.SIGKILL)
        deadline = time.monotonic() + self.compose.timeouts.stop_s
        for child in running:
            try:
                child.proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                child.proc.kill()
                child.proc.wait()


def _describe_rc(rc: int) -> str:
    return f"signal {signal.Signals(-rc).name}" if rc < 0 else f"code {rc}"
