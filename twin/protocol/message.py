"""The base of every wire message, the field types the schemas share, and :func:`decode`."""

from __future__ import annotations

from typing import Any, ClassVar

import msgpack
import msgspec

from twin.protocol import params as P
from twin.protocol.keys import MAX_ROBOT_ID
from twin.protocol.wire_fields import (
    MAX_PAYLOAD_BYTES,
    Float,
    Int,
    Str,
    WireError,
    unpack,
)

SCHEMA_VERSION = 1
_ENCODER = msgspec.msgpack.Encoder()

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


class Message(msgspec.Struct, tag_field="v", tag=SCHEMA_VERSION, forbid_unknown_fields=True):
    """Base of all messages: a msgpack map of the fields, the schema version ``"v"`` first.

    Each message is a msgspec ``Struct`` (its fields typed by its ``SCHEMA``:
    :func:`twin.protocol.wire_struct.typed_by_schema`); ``"v"`` is its tag, not a field."""

    SCHEMA: ClassVar[dict[str, Any]] = {}
    WIRE_EXACT: ClassVar[bool] = False  # the field types say all the schema does

    def to_dict(self) -> dict[str, Any]:
        d = {"v": SCHEMA_VERSION}
        for name in self.SCHEMA:  # the schema lists every field, in their order
            d[name] = getattr(self, name)
        return d

    def to_msgpack(self) -> bytes:
        """The map of :meth:`to_dict`, encoded by msgspec (the same bytes, in a third of the
        time); msgpack encodes it if msgspec refuses a value: a numpy scalar, or a free-form
        field nested deeper than msgspec goes (msgpack's decoder admits 1,024 levels)."""
        try:
            return _ENCODER.encode(self)
        except (TypeError, RecursionError):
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
                if name in optional_fields(cls):
                    continue  # the field's default applies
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


def optional_fields(cls: type) -> frozenset[str]:
    """Fields with a default: a sender may omit them (additive schema changes)."""
    got = _OPTIONAL_CACHE.get(cls)
    if got is None:
        got = frozenset(
            f.name
            for f in msgspec.structs.fields(cls)
            if f.default is not msgspec.NODEFAULT or f.default_factory is not msgspec.NODEFAULT
        )
        _OPTIONAL_CACHE[cls] = got
    return got


_DECODERS: dict[type, msgspec.msgpack.Decoder | None] = {}
_REFUSED = (msgspec.DecodeError, msgspec.ValidationError)
#: How every sender of ours begins a message: the map's first entry is ``"v": 1``.
_VERSION_FIRST = b"\xa1v" + msgpack.packb(SCHEMA_VERSION)


def _version_first(payload: bytes) -> bool:
    head = payload[0] if payload else 0
    if 0x80 <= head <= 0x8F:  # a fixmap
        return payload[1:4] == _VERSION_FIRST
    return head == 0xDE and payload[3:6] == _VERSION_FIRST  # a map16


def _msgspec_decoder(cls) -> msgspec.msgpack.Decoder | None:
    try:
        return _DECODERS[cls]
    except KeyError:
        dec = _DECODERS[cls] = msgspec.msgpack.Decoder(cls) if cls.WIRE_EXACT else None
        return dec


def decode(cls, payload: bytes, *, robot: int | None = None):
    """Decode and validate ``payload`` as ``cls``; if ``robot`` is given, the message must be
    about that robot (a message on robot 2's key claiming to be robot 3 is rejected).

    msgspec decodes first, checking the field types that ``cls.SCHEMA`` gave it. It cannot
    tell a payload without ``"v"`` from one with it, so only a payload that begins with the
    version goes its way; what it refuses goes to the validators of ``cls.SCHEMA``, which
    decide and name the offending field."""
    msg = None
    dec = _msgspec_decoder(cls)
    if dec is not None and len(payload) <= MAX_PAYLOAD_BYTES and _version_first(payload):
        try:
            msg = dec.decode(payload)
        except _REFUSED:
            pass
    if msg is None:
        msg = cls.from_msgpack(payload)
    if robot is not None and getattr(msg, "robot", robot) != robot:
        raise WireError(f"{cls.__name__}.robot: {msg.robot} does not match key's robot {robot}")
    return msg
