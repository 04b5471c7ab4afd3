"""The base of every wire message, the field types the schemas share, and :func:`decode`."""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields
from typing import Any, ClassVar

import msgpack

from twin.protocol import params as P
from twin.protocol.keys import MAX_ROBOT_ID
from twin.protocol.wire_fields import (
    Float,
    Int,
    Str,
    WireError,
    unpack,
)

SCHEMA_VERSION = 1

SUBSYSTEM = Str(16, P.SUBSYSTEMS)
ROBOT = Int(1, MAX_ROBOT_ID)
TICK = Int(0, 2**53)
TIME = Float(0.0, 1e9)
ANGLE = Float(-4.0, 4.0)  # radians, wrapped to [-pi, pi] by senders; slack for rounding
COORD = Float(-1e4, 1e4)
WHEEL = Float(-P.V_MAX * 1.0001, P.V_MAX * 1.0001)
UNIT = Float(0.0, 1.0)
RATE = Float(0.0, 10.0)  # P0 per second
STATE_NAME = Str(32)


@dataclass(slots=True)
class Message:
    """Base of all messages: msgpack map of the dataclass fields plus ``"v"``."""

    SCHEMA: ClassVar[dict[str, Any]] = {}

    def to_dict(self) -> dict[str, Any]:
        d = {"v": SCHEMA_VERSION}
        for name in self.SCHEMA:  # the schema lists every field (dataclasses.fields is slow)
            d[name] = getattr(self, name)
        return d

    def to_msgpack(self) -> bytes:
        return msgpack.packb(self.to_dict(), use_bin_type=True)

    @classmethod
    def from_dict(cls, d: Any):
        if type(d) is not dict:
            raise WireError(f"{cls.__name__}: payload must be a msgpack map")
        v = d.get("v")
        if type(v) is not int or v != SCHEMA_VERSION:
            raise WireError(
                f"{cls.__name__}.v: unknown schema version {v!r}, want {SCHEMA_VERSION}"
            )
        kwargs = {}
        for name, check in cls.SCHEMA.items():
            if name not in d:
                if name in _optional_fields(cls):
                    continue  # the dataclass default applies
                raise WireError(f"{cls.__name__}.{name}: missing")
            try:
                kwargs[name] = check(d[name])
            except WireError as e:
                raise WireError(f"{cls.__name__}.{name}: {e}") from None
        return cls(**kwargs)

    @classmethod
    def from_msgpack(cls, payload: bytes):
        return cls.from_dict(unpack(payload))


_OPTIONAL_CACHE: dict[type, frozenset[str]] = {}


def _optional_fields(cls: type) -> frozenset[str]:
    """Fields with a dataclass default: a sender may omit them (additive schema changes)."""
    got = _OPTIONAL_CACHE.get(cls)
    if got is None:
        got = frozenset(
            f.name
            for f in fields(cls)
            if f.default is not MISSING or f.default_factory is not MISSING
        )
        _OPTIONAL_CACHE[cls] = got
    return got


def decode(cls, payload: bytes, *, robot: int | None = None):
    """Decode and validate ``payload`` as ``cls``; if ``robot`` is given, the message must be
    about that robot (a message on robot 2's key claiming to be robot 3 is rejected)."""
    msg = cls.from_msgpack(payload)
    if robot is not None and getattr(msg, "robot", robot) != robot:
        raise WireError(f"{cls.__name__}.robot: {msg.robot} does not match key's robot {robot}")
    return msg
