"""The base of every holostep message: strict, versioned, and finite.

Strictness (`extra="forbid"`, no NaN/inf) is what lets a node refuse a bad payload at
its edge instead of passing garbage to a motor.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field


class Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=False)

    TYPE: ClassVar[str]
    VERSION: ClassVar[int]


class Ticked(Message):
    """A message that belongs to one control tick: the unit lockstep waits on."""

    # bounded to int64: a recording's tick timeline is int64, and one tick of 10**30 (found by the
    # fuzz test) broke every later write of the recorder's scalar batches
    tick: int = Field(ge=0, lt=2**63, description="control tick the message belongs to")
