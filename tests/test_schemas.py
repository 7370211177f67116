"""Schemas: the exported JSON Schema files are current, every type round-trips, bad payloads are refused."""

from __future__ import annotations

import types
import typing
from typing import Any, Literal

import annotated_types
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.codec import SchemaError, decode, decode_batch, encode, encode_batch, encoding_of, type_of_encoding
from schemas.export import JSON_DIR, rendered
from schemas.messages import ALL_TYPES, WheelCommand, WheelStates

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
JSON_SCALAR = st.one_of(st.none(), st.booleans(), st.integers(-(2**53), 2**53), FINITE, st.text(max_size=8))


def _numbers(info, base):
    lo = hi = None
    for m in info.metadata:
        if isinstance(m, annotated_types.Ge):
            lo = m.ge
        elif isinstance(m, annotated_types.Le):
            hi = m.le
        elif isinstance(m, annotated_types.Gt):
            lo = m.gt
    if base is int:
        return st.integers(lo if lo is not None else -(2**31), hi if hi is not None else 2**31)
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, width=64).filter(
        lambda x: not any(isinstance(m, annotated_types.Gt) and x <= m.gt for m in info.metadata)
    )


def _strategy(ann: Any, info=None):
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*[_strategy(a, info) for a in args])
    if ann is type(None):
        return st.none()
    if origin is Literal:
        return st.sampled_from(args)
    if origin is list:
        return st.lists(_strategy(args[0]), max_size=8)
    if origin is tuple:
        return st.tuples(*[_strategy(a) for a in args])
    if origin is dict:
        return st.dictionaries(st.text(max_size=6), JSON_SCALAR, max_size=4)
    if ann is bool:
        return st.booleans()
    if ann in (int, float):
        return _numbers(info, ann) if info is not None else (st.integers(-(2**31), 2**31) if ann is int else FINITE)
    if ann is str:
        return st.text(max_size=20)
    raise TypeError(f"no strategy for {ann!r}")


def messages(cls):
    fields = {name: _strategy(f.annotation, f) for name, f in cls.model_fields.items()}
    if cls is WheelStates:  # one entry per wheel in each list: draw the wheel count first
        per_wheel = st.integers(0, 8).flatmap(lambda n: st.tuples(*[st.lists(FINITE, min_size=n, max_size=n)] * 3))
        return per_wheel.flatmap(
            lambda lists: st.builds(
                cls, **{**fields, "angle": st.just(lists[0]), "omega": st.just(lists[1]), "load": st.just(lists[2])}
            )
        )
    return st.builds(cls, **fields)


def test_exported_json_schemas_are_in_sync():
    want = rendered()
    have = {p.name: p.read_text() for p in JSON_DIR.glob("*.json")}
    assert have == want, "schemas/json is stale: run `holostep schemas export schemas/json`"


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.TYPE)
def test_round_trip(cls):
    @settings(max_examples=60, deadline=None)
    @given(messages(cls))
    def check(msg):
        payload, encoding = encode(msg)
        assert decode(payload, encoding, cls) == msg
        assert type_of_encoding(encoding) is cls

    check()


def test_encoding_names_type_and_version():
    assert str(encoding_of(WheelStates)) == "application/json;holostep.WheelStates/1"


@pytest.mark.parametrize(
    "payload, encoding",
    [
        (b"{not json", "application/json;holostep.WheelStates/1"),
        (b'{"tick": 1}', "application/json;holostep.WheelStates/1"),
        (b'{"tick":1,"t":0,"angle":[NaN],"omega":[0],"load":[0]}', "application/json;holostep.WheelStates/1"),
        (b'{"tick":-1,"t":0,"angle":[0],"omega":[0],"load":[0]}', "application/json;holostep.WheelStates/1"),
        (b'{"tick":1,"t":0,"angle":[0],"omega":[0],"load":[0],"x":1}', "application/json;holostep.WheelStates/1"),
        (b'{"tick":1,"t":0,"angle":[0],"omega":[0],"load":[0]}', "application/json;holostep.WheelStates/2"),
        (b'{"tick":1,"t":0,"angle":[0],"omega":[0],"load":[0]}', "application/json;holostep.WheelCommand/1"),
        (b'{"tick":1,"t":0,"angle":[0],"omega":[0],"load":[0]}', "text/plain"),
        (b'{"tick":1,"t":0,"angle":[0,0],"omega":[0],"load":[0]}', "application/json;holostep.WheelStates/1"),
    ],
    ids=[
        "bad-json",
        "missing-fields",
        "nan",
        "negative-tick",
        "unknown-field",
        "wrong-version",
        "wrong-type",
        "no-schema",
        "uneven-wheels",
    ],
)
def test_bad_payloads_raise_one_error_type(payload, encoding):
    with pytest.raises(SchemaError):
        decode(payload, encoding, WheelStates)


def test_unknown_encoding_is_refused():
    with pytest.raises(SchemaError):
        type_of_encoding("application/json;holostep.Nope/1")
    assert type_of_encoding(encoding_of(WheelCommand)) is WheelCommand


def test_a_telemetry_batch_carries_each_message_typed_and_refuses_bad_entries_alone():
    good = WheelStates(tick=3, t=0.015, angle=[0.5], omega=[1.0], load=[0.2])
    cmd = WheelCommand(tick=3, wheel=2, torque=0.1, v_ref=0.25, v=0.2, tau=0.2)
    payload, enc = encode_batch(
        "sim",
        [
            ("wheels/state", 7, 1.5e9, WheelStates, encode(good)[0]),
            ("wheel/2/command", 8, 1.5e9 + 0.25, WheelCommand, encode(cmd)[0]),
        ],
    )
    entries, refused = decode_batch(payload, enc, "sim")
    assert entries == [("wheels/state", 7, 1.5e9, good), ("wheel/2/command", 8, 1.5e9 + 0.25, cmd)] and refused == []
    bad = payload.replace(b'"omega":[1.0]', b'"omega":"fast"').replace(b"WheelCommand/2", b"WheelCommand/1")
    entries, refused = decode_batch(bad, enc, "sim")
    assert entries == [] and len(refused) == 2
    assert "omega" in refused[0] and "unknown entry type" in refused[1]
    with pytest.raises(SchemaError):
        decode_batch(payload[:-5], enc, "sim")
    with pytest.raises(SchemaError, match="source"):
        decode_batch(payload, enc, "drive.3")  # another node's batch on drive.3's key
