"""The raw Zenoh twin of the default process set, for bench/lockstep.py: same processes, same keys,
the same messages per tick with payloads of the same size, lockstep by the same rules, and no
holostep code at all (no schemas, no runtime). It receives as holostep does: keys grouped by their
consumers' roles, one subscriber per role, its samples taken in order on the role's own thread.
`python bench/raw_twin.py ROLE INDEX ENDPOINT TICKS SESSION BATCH`.

The bench starts the plant last, once every other role's liveliness token is visible.
Roles: plant (publishes the wheel states and a body state per tick, waits for the 7 commands), drive
(wheel states of tick k, references and estimate of k-1 -> command), estimator (7 commands -> estimate),
supervisor (body state -> the references and a status), recorder (takes every role's telemetry
batch). Like holostep's nodes, every role sends what it published to the recorder in one batch
every BATCH ticks; SESSION is the Zenoh mode of the roles (client or peer).
"""

from __future__ import annotations

import json
import sys
import time

import zenoh

N = 7
NS = "rawtwin"
# Payload sizes of the default run's JSON messages (measured from schemas/, rounded).
SIZES = {"state": 460, "body": 1400, "command": 90, "ref": 180, "estimate": 330, "status": 90}


def payload(kind: str, tick: int) -> bytes:
    head = f'{{"tick":{tick},"k":"{kind}","pad":"'.encode()
    return head + b"x" * max(0, SIZES[kind] - len(head) - 2) + b'"}'


def tick_of(raw: bytes) -> int:
    return int(raw[8 : raw.index(b",")])


def session(endpoint: str, mode: str) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if mode == "peer":
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


ROUTES = {  # consumer-grouped keys, as holostep's (stack.dataflow.Routes): to.<consumer roles>./<key>
    "wheel": "to.estimator.plant.",
    "wheels/state": "to.drive.",
    "wheels/ref": "to.drive.",
    "slip/estimate": "to.drive.",
    "body/state": "to.supervisor.",
    "supervisor/status": "to.plant.",
}


def wire(key: str) -> str:
    """The key as it travels; the recorder's batches go as they are."""
    route = ROUTES.get(key) or ROUTES.get(key.split("/")[0])
    return f"{route}/{key}" if route else key


class Gate:
    """One subscriber over the role's keys, its samples taken in order on the role's own thread (no
    Python on Zenoh's threads, as holostep's stack.inbox); per key, the ticks that arrived, and a role
    waits until its tick's set is there."""

    def __init__(self, s: zenoh.Session, role: str, names: dict[str, str]) -> None:
        self.got: dict[str, set[int]] = {}
        self.names = names  # key -> the name a role waits on; other keys of the role are heard and dropped
        self.sub = s.declare_subscriber(f"{NS}/to$*.{role}.$*/**", zenoh.handlers.FifoChannel(4096))
        self.queue = self.sub.handler

    def _take(self, sample: zenoh.Sample) -> None:
        name = self.names.get(str(sample.key_expr).split("/", 2)[2])
        if name is not None:
            self.got.setdefault(name, set()).add(tick_of(sample.payload.to_bytes()))

    def wait(self, wants: list[tuple[str, int]]) -> None:
        while not all(t < 0 or t in self.got.get(name, ()) for name, t in wants):
            sample = self.queue.recv()  # the next sample, then every one queued behind it
            while sample is not None:
                self._take(sample)
                sample = self.queue.try_recv()
        for name, t in wants:
            self.got.get(name, set()).discard(t)


def publisher(s: zenoh.Session, key: str) -> zenoh.Publisher:
    return s.declare_publisher(
        f"{NS}/{wire(key)}", congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
    )


class Telemetry:
    """What a role published, sent to the recorder every `every` ticks as one message."""

    def __init__(self, s: zenoh.Session, name: str, every: int) -> None:
        self.pub = publisher(s, f"telemetry/{name}")
        self.every = every
        self.parts: list[bytes] = []
        self.ticks = 0

    def put(self, pub: zenoh.Publisher, data: bytes) -> None:
        pub.put(data)
        self.parts.append(data)

    def tick(self, final: bool = False) -> None:
        self.ticks += 1
        if self.parts and (final or self.ticks % self.every == 0):
            self.pub.put(b"[" + b",".join(self.parts) + b"]")
            self.parts = []


INPUTS = {  # what each role waits on: key -> name
    "plant": {f"wheel/{i}/command": f"cmd{i}" for i in range(N)},
    "drive": {"wheels/state": "state", "wheels/ref": "ref", "slip/estimate": "est"},
    "estimator": {f"wheel/{i}/command": f"cmd{i}" for i in range(N)},
    "supervisor": {"body/state": "body"},
}


def main(role: str, index: int, endpoint: str, ticks: int, mode: str, batch: int) -> None:
    s = session(endpoint, mode)
    tel = Telemetry(s, role if role != "drive" else f"drive.{index}", batch)
    gate = Gate(s, role, INPUTS[role]) if role in INPUTS else None
    if role == "plant":
        states = publisher(s, "wheels/state")
        body = publisher(s, "body/state")
        t0 = time.perf_counter()
        for k in range(ticks):
            gate.wait([(f"cmd{i}", k - 1) for i in range(N)])
            tel.put(states, payload("state", k))
            tel.put(body, payload("body", k))
            tel.tick()
        gate.wait([(f"cmd{i}", ticks - 1) for i in range(N)])
        print(json.dumps({"ticks": ticks, "seconds": time.perf_counter() - t0}), flush=True)
    elif role == "drive":
        cmd = publisher(s, f"wheel/{index}/command")
        token = s.liveliness().declare_token(f"{NS}/node/drive.{index}")
        for k in range(ticks):
            gate.wait([("state", k), ("ref", k - 1), ("est", k - 1)])
            tel.put(cmd, payload("command", k))
            tel.tick()
        token.undeclare()
    elif role == "estimator":
        est = publisher(s, "slip/estimate")
        token = s.liveliness().declare_token(f"{NS}/node/estimator")
        for k in range(ticks):
            gate.wait([(f"cmd{i}", k) for i in range(N)])
            tel.put(est, payload("estimate", k))
            tel.tick()
        token.undeclare()
    elif role == "supervisor":
        refs = publisher(s, "wheels/ref")
        status = publisher(s, "supervisor/status")
        token = s.liveliness().declare_token(f"{NS}/node/supervisor")
        for k in range(ticks):
            gate.wait([("body", k)])
            tel.put(refs, payload("ref", k))
            tel.put(status, payload("status", k))
            tel.tick()
        token.undeclare()
    elif role == "recorder":
        # kept: a subscriber dropped is undeclared
        batches = s.declare_subscriber(f"{NS}/telemetry/*", zenoh.handlers.FifoChannel(4096))
        s.liveliness().declare_token(f"{NS}/node/recorder")
        while True:  # until the bench kills us
            batches.handler.recv().payload.to_bytes()
    time.sleep(0.2)
    s.close()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), sys.argv[5], int(sys.argv[6]))
