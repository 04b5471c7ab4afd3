"""A recording's two conversions: a bus payload to JSON and back, exactly; a message to its
simulated time.

**Exactly.** A recording holds JSON (which Foxglove and any JSON reader decode) but a replay
must put the wire's msgpack bytes back on the bus. :func:`to_json` gives the JSON text of a
payload only if :func:`to_msgpack` of that text gives the payload again, byte for byte. Two
steps make sure of it: msgpack must write the decoded value as the very bytes it came in (a
float32, a non-minimal integer or a str8 header where msgpack writes another fails that, and
the recorder keeps such bytes as they are); and JSON keeps the value as it is: Python's
``json`` writes a float as its shortest repr, which reads back to the same double (-0.0
included), ints of any size stay ints, bools, None, strings and nested lists and maps keep
their type and order; a bin value (no JSON type), NaN and infinities are refused
(``allow_nan=False``; the wire refuses them too). ``tests/twin/launch/test_foxglove.py`` checks
both on arbitrary msgpack values.

**Simulated time.** :class:`SimClock` stamps each message with the simulated instant it is
about: ``tick`` x 10 ms (every message with a ``t`` has its ``tick``); one without (results,
liveliness, a replay's status) gets the latest instant seen.
"""

from __future__ import annotations

import json
from typing import Any

import msgpack

from twin.protocol import params as P
from twin.protocol.wire_fields import WireError, unpack

DT_NS = round(P.DT * 1e9)
#: The world's tick going back by more than this is a reset (a new epoch of the run), not two
#: of its messages handed over out of order
RESET_TICKS = 100
#: A message of an agent this far ahead of the world is of the world before a reset
AHEAD_NS = 1_000_000_000
_JSON = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":"))


def to_json(data: bytes) -> tuple[bytes, Any] | None:
    """``(JSON text, value)`` of the msgpack payload ``data``, or None where the JSON text would
    not give ``data`` back exactly (or ``data`` is no msgpack the wire would take)."""
    try:
        value = unpack(data)
        if msgpack.packb(value, use_bin_type=True) != data:
            return None  # msgpack itself would not write these bytes again
        return _JSON.encode(value).encode(), value
    except (WireError, TypeError, ValueError, RecursionError):
        return None  # not msgpack, a bin value (no JSON type), NaN or infinity, too deep


def to_msgpack(text: bytes) -> bytes:
    """The wire payload of a JSON text :func:`to_json` made."""
    return msgpack.packb(json.loads(text), use_bin_type=True)


class SimClock:
    """Simulated time (ns) of the messages of one run, in the order the recorder gets them.

    The world's own messages (``world=True``) set the run's time; a reset (its tick goes back to
    0) starts a new epoch just after the latest instant, so that time still never goes back
    across the recording. Messages of agents take their tick in the current epoch.
    """

    def __init__(self) -> None:
        self.latest_ns = 0
        self._epoch_ns = 0
        self._world_tick = -1

    def stamp(self, value: Any, *, world: bool) -> int:
        tick = value.get("tick") if type(value) is dict else None
        if type(tick) is not int or tick < 0:
            return self.latest_ns
        if world and tick + RESET_TICKS < self._world_tick:
            self._epoch_ns = self.latest_ns + DT_NS
            self._world_tick = tick
        elif world:
            self._world_tick = max(tick, self._world_tick)
        ns = self._epoch_ns + tick * DT_NS
        if not world and ns > self.latest_ns + AHEAD_NS:
            return self.latest_ns  # sent in the world before a reset, received after it
        self.latest_ns = max(self.latest_ns, ns)
        return ns
