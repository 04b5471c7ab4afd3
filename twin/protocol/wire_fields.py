"""Field validators and the bounded msgpack decoder behind ``twin.protocol.wire``'s schemas.

Each validator takes a decoded value and returns it normalised, or raises :class:`WireError`
saying what was expected; ``twin.protocol.wire`` prefixes the message and field name. Each also
carries the JSON Schema of what it accepts (:func:`describe`), from which
``twin.protocol.json_schema`` writes the messages' schemas: one definition, two uses.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any, Protocol, cast

import msgpack

log = logging.getLogger("twin.wire")

MAX_PAYLOAD_BYTES = 1 << 20  # also enforced by zenoh's low_pass_filter in deploy/ configs


class WireError(ValueError):
    """A payload that is not a valid message; the text names the offending field."""


def _no_ext(code: int, data: bytes) -> Any:
    raise ValueError(f"msgpack ext type {code} is not part of the protocol")


# --- field validators ------------------------------------------------------------------------
# Each validator takes the decoded value and returns the normalised value or raises WireError.


def _fail(what: str) -> None:
    raise WireError(what)


def _described(check: Any, schema: dict[str, Any]) -> Any:
    check.json_schema = schema  # (a function with an attribute)
    return check


def describe(check: Any) -> dict[str, Any]:
    """The JSON Schema of the values ``check`` accepts (a validator of this module)."""
    schema = getattr(check, "json_schema", None)
    if schema is None:
        raise TypeError(f"{check!r} is not a wire field validator")
    return schema


def Int(lo: int, hi: int):
    def check(v: Any) -> int:
        if type(v) is not int or not lo <= v <= hi:
            _fail(f"must be an integer in [{lo}, {hi}]")
        return v

    return _described(check, {"type": "integer", "minimum": lo, "maximum": hi})


class FloatCheck(Protocol):
    """:func:`Float`'s validator, which carries its range (``float_range``)."""

    float_range: tuple[float, float]

    def __call__(self, v: Any) -> float: ...


def Float(lo: float, hi: float) -> FloatCheck:
    def check(v: Any) -> float:
        if type(v) is int:
            v = float(v)
        if type(v) is not float or not (lo <= v <= hi):  # NaN fails the comparison
            _fail(f"must be a finite number in [{lo}, {hi}]")
        return v

    checker = cast(FloatCheck, check)  # (a function with an attribute)
    checker.float_range = (lo, hi)  # lets ListOf check float lists inline (hot path)
    return _described(checker, {"type": "number", "minimum": lo, "maximum": hi})


def Bool(v: Any) -> bool:
    if type(v) is not bool:
        _fail("must be a boolean")
    return v


_described(Bool, {"type": "boolean"})


def Str(max_len: int = 64, choices: tuple[str, ...] | None = None):
    def check(v: Any) -> str:
        if type(v) is not str or len(v) > max_len:
            _fail(f"must be a string of at most {max_len} characters")
        if choices is not None and v not in choices:
            _fail(f"must be one of {', '.join(choices)}")
        return v

    schema: dict[str, Any] = {"type": "string", "maxLength": max_len}
    if choices is not None:
        schema["enum"] = list(choices)
    return _described(check, schema)


def ListOf(item, max_len: int, exact: int | None = None):
    float_range = getattr(item, "float_range", None)

    def check(v: Any) -> list:
        if type(v) is not list:
            _fail("must be a list")
        if exact is not None and len(v) != exact:
            _fail(f"must have exactly {exact} items")
        if len(v) > max_len:
            _fail(f"must have at most {max_len} items")
        if float_range is not None:  # same rule as Float, without a call per item
            lo, hi = float_range
            for x in v:
                if type(x) is not float or not (lo <= x <= hi):
                    return [item(x) for x in v]  # ints to convert, or the error to raise
            return v
        return [item(x) for x in v]

    schema = {"type": "array", "items": describe(item), "maxItems": max_len}
    if exact is not None:
        schema["minItems"] = exact
    return _described(check, schema)


def Tuple(*items):
    def check(v: Any) -> tuple:
        if type(v) not in (list, tuple) or len(v) != len(items):  # (a message's own: tuple)
            _fail(f"must be a list of {len(items)} items")
        return tuple(f(x) for f, x in zip(items, v, strict=True))  # (msgspec's decoding too)

    # JSON Schema 2020-12's tuple; ``items`` (every item a number here) for readers without it
    kinds = {describe(f)["type"] for f in items}
    common = "number" if kinds <= {"integer", "number"} else sorted(kinds)
    return _described(
        check,
        {
            "type": "array",
            "prefixItems": [describe(f) for f in items],
            "items": {"type": common},
            "minItems": len(items),
            "maxItems": len(items),
        },
    )


def _check_map(v: Any, max_len: int) -> None:
    if type(v) is not dict or len(v) > max_len:
        _fail(f"must be a map of at most {max_len} entries")
    for k in v:
        if type(k) is not str or len(k) > 64:
            _fail("keys must be short strings")


def MapOf(value, max_len: int = 64):
    """A map of short string keys (any) to values that ``value`` checks."""

    def check(v: Any) -> dict:
        _check_map(v, max_len)
        return {k: value(x) for k, x in v.items()}

    return _described(
        check,
        {
            "type": "object",
            "additionalProperties": describe(value),
            "propertyNames": {"maxLength": 64},
            "maxProperties": max_len,
        },
    )


def Record(fields: dict[str, Any], *, required: tuple[str, ...] = (), max_len: int = 64):
    """A map with named fields, each checked by its validator where present; ``required`` must
    be. Other keys pass unchecked, as unknown message fields do (a newer sender's additions)."""
    missing_ok = frozenset(fields) - frozenset(required)

    def check(v: Any) -> dict:
        _check_map(v, max_len)
        out = dict(v)
        for name, field_check in fields.items():
            if name in v:
                try:
                    out[name] = field_check(v[name])
                except WireError as e:
                    raise WireError(f"{name}: {e}") from None
            elif name not in missing_ok:
                _fail(f"{name}: missing")
        return out

    schema: dict[str, Any] = {
        "type": "object",
        "properties": {name: describe(f) for name, f in fields.items()},
    }
    if required:
        schema["required"] = list(required)
    return _described(check, schema)


def Optional(inner):
    def check(v: Any):
        return None if v is None else inner(v)

    return _described(check, {"anyOf": [describe(inner), {"type": "null"}]})


def Any_(v: Any) -> Any:
    return v


# no types to give: a schema with it is incomplete (twin.protocol.json_schema refuses it)
_described(Any_, {})


def unpack(payload: bytes | bytearray | memoryview) -> Any:
    """msgpack -> Python with hard limits, so huge declared lengths cannot allocate memory."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise WireError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        return msgpack.unpackb(
            payload,
            raw=False,
            strict_map_key=True,
            max_str_len=1 << 16,
            max_bin_len=1 << 16,
            # msgpack preallocates each declared array: keep the cap near the largest real list
            # (MAX_ROBOT_ID rb entries) so nested headers cannot amplify memory.
            max_array_len=1024,
            max_map_len=1 << 12,
            max_ext_len=0,
            ext_hook=_no_ext,
        )
    except Exception as e:  # msgpack raises several types, incl. ValueError and RecursionError
        raise WireError(f"not valid msgpack: {type(e).__name__}") from None


class RejectCounter:
    """Counts rejected messages per key and logs the first rejection of each sender.

    A sender is what the receiver can name (the key it published on, or "world"/"operator").
    At most ``MAX_TRACKED`` distinct keys and senders are remembered, so a flood of junk on
    ever-new keys cannot grow memory; beyond that, counts go to ``"<other>"`` and logging stops.
    Thread-safe: zenoh callbacks run on zenoh's threads.
    """

    MAX_TRACKED = 1024

    def __init__(self, logger: logging.Logger | None = None):
        self._log = logger or log
        self._lock = threading.Lock()
        self.total = 0
        self.by_key: dict[str, int] = {}
        self._seen: set[str] = set()

    def reject(self, key: str, sender: str, error: Exception) -> None:
        with self._lock:
            self.total += 1
            if key not in self.by_key and len(self.by_key) >= self.MAX_TRACKED:
                key = "<other>"
            self.by_key[key] = self.by_key.get(key, 0) + 1
            first = sender not in self._seen and len(self._seen) < self.MAX_TRACKED
            if first:
                self._seen.add(sender)
        if first:
            self._log.warning("dropped invalid message on %s from %s: %s", key, sender, error)

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {"total": self.total, "by_key": dict(self.by_key)}


def wrap_angle(a: float) -> float:
    """Wrap to [-pi, pi]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
