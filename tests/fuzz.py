"""Generated bad input for every key a node of the default set subscribes to.

Each payload is labelled with what it is (its class) and sent with the encoding a
careless or hostile peer would use. Whether a node must refuse it is decided by the
codec the nodes use (schemas.codec), so a generator class that happens to make a valid
message (a null in a nullable field, a bool where an int is lax) is counted as accepted,
not miscounted as a rejection.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass

from schemas.base import Message
from schemas.codec import SchemaError, decode, encoding_of, type_of_encoding
from schemas.messages import (
    BodyCommand,
    BodyState,
    EStop,
    Event,
    Resume,
    RunInfo,
    SlipEstimate,
    SupervisorStatus,
    TelemetryBatch,
    WheelCommand,
    WheelReferences,
    WheelStates,
)
from services.dataflow import FLOW
from stack.keys import matches
from stack.node import Input, forged

N = 7
WRONG_TYPES = (WheelStates, WheelReferences, SupervisorStatus, BodyCommand, WheelCommand)
KINDS = ("bytes", "encoding", "truncated", "field_type", "version", "wrong_type", "nan_inf", "big_int", "extreme")
HUGE = (1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308, 3.5e6, 1e30)
# Types a fuzz payload must never be a valid message of: each would end or steer the run on purpose.
NEVER_VALID = (EStop, Resume, RunInfo, Event, BodyState, TelemetryBatch)
# Messages that are valid but absurd go only where the stack must clamp them (torque at the plant,
# references and factors in the drive, a body twist in the supervisor); a valid e-stop, resume, run
# start, event or body state would be a different test (who may send what: the --secure issue).
EXTREME_OK = (WheelCommand, WheelReferences, SlipEstimate, BodyCommand)


def sample_of(cls: type[Message], rng: random.Random, wheel: int = 0) -> Message:
    """A valid message of each type, small values."""
    tick = rng.randrange(0, 10_000)
    n = N
    made: dict[type, Message] = {
        WheelStates: WheelStates(tick=tick, t=0.01 * tick, angle=[0.1] * n, omega=[1.0] * n, load=[0.2] * n),
        WheelReferences: WheelReferences(tick=tick, v_ref=[0.2] * n),
        WheelCommand: WheelCommand(tick=tick, wheel=wheel, torque=0.5, v_ref=0.2, v=0.1, tau=0.5),
        SlipEstimate: SlipEstimate(
            tick=tick, method="fuzz", e=[0.0] * n, cond1=[False] * n, cond2=[False] * n, c_i=[1.0] * n, c=1.0
        ),
        SupervisorStatus: SupervisorStatus(tick=tick, t=0.01 * tick, phase="driving", distance=0.1),
        BodyState: BodyState(tick=tick, t=0.01 * tick, link_angles=[0.0] * 4, pitch=0.0, roll=0.0),
        BodyCommand: BodyCommand(vx=0.0, vy=0.0, wz=0.0),
        EStop: EStop(source="fuzz", reason="x"),
        Resume: Resume(source="fuzz"),
        RunInfo: RunInfo(run="fuzz", robot="fuzz", mode="realtime", seed=0, control_hz=200.0, nodes=[]),
        Event: Event(source="fuzz", kind="x", wall_time=0.0),
        TelemetryBatch: TelemetryBatch(
            source="fuzz", entries=[("wheels/state", tick, 0.0, "WheelStates/1", {"tick": tick})]
        ),
    }
    return made[cls]


def keys_of_default_set() -> dict[str, type[Message]]:
    """Relative key -> its message type, for every key some node of compose/step125.yaml subscribes to
    (the recorder to the watched and telemetry ones, the launcher to events)."""
    out: dict[str, type[Message]] = {}
    for i in range(N):
        out[f"wheel/{i}/command"] = WheelCommand
    out.update(
        {
            "wheels/state": WheelStates,
            "wheels/ref": WheelReferences,
            "slip/estimate": SlipEstimate,
            "supervisor/status": SupervisorStatus,
            "body/state": BodyState,
            "body/command": BodyCommand,
            "estop": EStop,
            "resume": Resume,
            "run/start": RunInfo,
            "event/fuzz": Event,
            "telemetry/fuzz": TelemetryBatch,
        }
    )
    return out


@dataclass
class Payload:
    key: str  # relative
    kind: str
    data: bytes
    encoding: str


def _float_fields(msg: Message) -> list[str]:
    return [name for name, value in msg.model_dump().items() if isinstance(value, float)]


def generate(count: int, seed: int = 1, huge: int = 12) -> list[Payload]:
    """`count` payloads spread over every key; `huge` of them 1-10 MB. A payload that came out as a
    valid e-stop, resume, run start, event or body state is made again."""
    rng = random.Random(seed)
    keys = keys_of_default_set()
    out: list[Payload] = []
    for j in range(count):
        while True:
            p = _one(j, j < huge, rng, keys)
            if not (keys[p.key] in NEVER_VALID and accepted_as(p, keys[p.key])):
                break
        out.append(p)
    return out


def _one(j: int, huge: bool, rng: random.Random, keys: dict[str, type[Message]]) -> Payload:
    """Payload j: the key goes round every key in turn, the class is drawn."""
    names = list(keys)
    key = names[j % len(names)]
    cls = keys[key]
    wheel = int(key.split("/")[1]) if key.startswith("wheel/") else 0
    msg = sample_of(cls, rng, wheel)
    good = msg.model_dump_json().encode()
    enc = str(encoding_of(cls))
    if huge:
        size = rng.randrange(1, 11) * 1_000_000
        if j % 2:
            return Payload(key, "huge_bytes", rng.randbytes(size), enc)
        d = msg.model_dump()
        d["padding"] = "x" * size  # valid JSON, an unknown field: refused after a full parse
        return Payload(key, "huge_json", json.dumps(d).encode(), enc)
    kind = KINDS[rng.randrange(len(KINDS))]
    if kind == "extreme" and cls not in EXTREME_OK:
        kind = "nan_inf"
    if kind == "bytes":
        data = rng.randbytes(rng.randrange(0, 300))
    elif kind == "encoding":
        data, enc = (
            good,
            rng.choice(
                ["text/plain", "application/octet-stream", "application/json;holostep.Nope/1", "", "zenoh/bytes"]
            ),
        )
    elif kind == "truncated":
        data = good[: rng.randrange(0, len(good))]
    elif kind == "field_type":
        d = msg.model_dump()
        d[rng.choice(list(d))] = rng.choice(["str", [1, 2], {"a": 1}, None, True, -1])
        data = json.dumps(d).encode()
    elif kind == "version":
        data, enc = good, enc.replace(f"/{cls.VERSION}", f"/{rng.choice([0, 2, 9, 99])}")
    elif kind == "wrong_type":
        other = rng.choice([t for t in WRONG_TYPES if t is not cls])
        wrong = sample_of(other, rng, wheel)
        data, enc = wrong.model_dump_json().encode(), str(encoding_of(other))
    elif kind == "nan_inf":  # in a float field, or in one entry of a per-wheel list
        d = msg.model_dump()
        lists = [f for f, v in d.items() if isinstance(v, list) and v and all(isinstance(x, float) for x in v)]
        field = rng.choice(_float_fields(msg) + lists or list(d))
        if field in lists:
            d[field][rng.randrange(len(d[field]))] = "__X__"
        else:
            d[field] = "__X__"
        bad = rng.choice(["NaN", "Infinity", "-Infinity", "1e999", "-1e999"])
        data = json.dumps(d).replace('"__X__"', bad).encode()
    elif kind == "big_int":
        d = msg.model_dump()
        if "tick" in d:
            d["tick"] = rng.choice([10**30, -1, 2**63, -(2**70)])
        else:
            d[next(iter(d))] = 10**30
        data = json.dumps(d).encode()
    else:  # extreme: valid, finite and absurd
        d = msg.model_dump()
        fields = _float_fields(msg)
        if cls is SlipEstimate:
            d["scale"] = [rng.choice(HUGE) for _ in range(N)]
        if cls is WheelReferences:
            d["v_ref"] = [rng.choice(HUGE) for _ in range(N)]
        for f in rng.sample(fields, k=max(1, len(fields) // 2)) if fields else []:
            d[f] = rng.choice(HUGE)
        data = json.dumps(d).encode()
    return Payload(key, kind, data, enc)


def accepted_as(payload: Payload, cls: type[Message]) -> bool:
    """What a node expecting `cls` on this key must do with it: the nodes' own codec decides, and then
    the declared origin rule (a command for another wheel than its key names is refused as forged)."""
    try:
        msg = decode(payload.data, payload.encoding, cls)
    except SchemaError:
        return False
    topic = next((t for t in FLOW.topics if t.origin and matches(t.pattern, payload.key)), None)
    if topic is None:
        return True
    probe = Input("probe", cls, topic.pattern, template=topic.key, origin=topic.origin)
    return forged(probe, payload.key, msg) is None


def accepted_by_recorder(payload: Payload) -> bool:
    """The recorder takes any type its encoding names."""
    try:
        cls = type_of_encoding(payload.encoding)
        decode(payload.data, payload.encoding, cls)
    except SchemaError:
        return False
    return True
