"""JSON payloads whose Zenoh encoding names the type and version.

A peer in another language needs only the exported JSON Schema and the encoding
string `application/json;holostep.<Type>/<version>` to speak to any node.
"""

from __future__ import annotations

from typing import TypeVar

import pydantic
import zenoh

from schemas.base import Message
from schemas.messages import ALL_TYPES

M = TypeVar("M", bound=Message)

PREFIX = "holostep."
REGISTRY: dict[str, type[Message]] = {t.TYPE: t for t in ALL_TYPES}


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
