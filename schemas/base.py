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

    tick: int = Field(ge=0, description="control tick the message belongs to")
