"""JSON payloads whose Zenoh encoding names the type and version.

A peer in another language needs only the exported JSON Schema and the encoding
string `application/json;holostep.<Type>/<version>` to speak to any node.
"""

from __future__ import annotations

import json
from typing import TypeVar

import pydantic
import zenoh

from schemas.base import Message
from schemas.messages import ALL_TYPES, TelemetryBatch

M = TypeVar("M", bound=Message)

PREFIX = "holostep."
REGISTRY: dict[str, type[Message]] = {t.TYPE: t for t in ALL_TYPES}
_TAGS = {f"{t.TYPE}/{t.VERSION}": t for t in ALL_TYPES}


class SchemaError(ValueError):
    """Any payload a node must refuse: wrong type or version, bad JSON, failed validation."""


def schema_name(cls: type[Message]) -> str:
    return f"{PREFIX}{cls.TYPE}/{cls.VERSION}"


_ENCODINGS = {cls: zenoh.Encoding.APPLICATION_JSON.with_schema(schema_name(cls)) for cls in ALL_TYPES}
_ENCODING_STRINGS = {cls: str(enc) for cls, enc in _ENCODINGS.items()}


def encoding_of(cls: type[Message]) -> zenoh.Encoding:
    return _ENCODINGS[cls]


def encode(msg: Message) -> tuple[bytes, zenoh.Encoding]:
    return msg.__pydantic_serializer__.to_json(msg), _ENCODINGS[type(msg)]


def decode(payload: bytes, encoding: zenoh.Encoding | str, expected: type[M]) -> M:
    got = str(encoding)
    if got != _ENCODING_STRINGS[expected]:
        raise SchemaError(f"expected encoding {_ENCODING_STRINGS[expected]!r}, got {got!r}")
    return decode_json(payload, expected)


def decode_json(payload: bytes, expected: type[M]) -> M:
    try:
        return expected.model_validate_json(payload)
    except pydantic.ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "payload"
        raise SchemaError(f"{expected.TYPE}: {where}: {first['msg']}") from None


def type_of_encoding(encoding: zenoh.Encoding | str) -> type[Message]:
    """The message class an encoding names; for subscribers that take any type (the recorder)."""
    text = str(encoding)
    _, _, schema = text.partition(";")
    name, _, version = schema.removeprefix(PREFIX).partition("/")
    cls = REGISTRY.get(name)
    if cls is None or not schema.startswith(PREFIX) or version != str(cls.VERSION):
        raise SchemaError(f"unknown message encoding {text!r}")
    return cls


def tag(cls: type[Message]) -> str:
    """A type's name and version as a batch entry names it: `WheelStates/1`."""
    return f"{cls.TYPE}/{cls.VERSION}"


def encode_batch(
    source: str, entries: list[tuple[str, int, float, type[Message], bytes]]
) -> tuple[bytes, zenoh.Encoding]:
    """A TelemetryBatch spliced from payloads already encoded for their own keys, so nothing is
    serialized twice; the bytes are exactly what `TelemetryBatch` validates."""
    parts = [
        b'[%s,%d,%r,"%s",%s]' % (json.dumps(key).encode(), seq, wall, tag(cls).encode(), body)
        for key, seq, wall, cls, body in entries
    ]
    payload = b'{"source":' + json.dumps(source).encode() + b',"entries":[' + b",".join(parts) + b"]}"
    return payload, _ENCODINGS[TelemetryBatch]


def decode_batch(
    payload: bytes, encoding: zenoh.Encoding | str, source: str
) -> tuple[list[tuple[str, int, float, Message]], list[str]]:
    """The batch's messages, each validated as its own type, with its put's wall time, and why
    any entry was refused: one bad entry costs that entry, not its neighbours. A batch must come
    on its own source's key (`telemetry/<source>`, which --secure lets only that node put)."""
    batch = decode(payload, encoding, TelemetryBatch)
    if batch.source != source:
        raise SchemaError(f"TelemetryBatch: source {batch.source!r} on the key of {source!r}")
    good, bad = [], []
    for key, seq, wall, name, data in batch.entries:
        cls = _TAGS.get(name)
        if cls is None or cls is TelemetryBatch:
            bad.append(f"{key}: unknown entry type {name!r}")
            continue
        try:
            good.append((key, seq, wall, cls.model_validate(data)))
        except pydantic.ValidationError as exc:
            first = exc.errors()[0]
            bad.append(f"{key}: {cls.TYPE}: {'.'.join(str(p) for p in first['loc']) or 'payload'}: {first['msg']}")
    return good, bad
