"""A recording's two conversions: a bus payload to JSON and back, exactly; a message to its
simulated time.

**Exactly.** A recording holds JSON (which Foxglove and any JSON reader decode) but a replay
must put the wire's msgpack bytes back on the bus. :func:`to_json` gives the JSON text of a
payload only if :func:`to_msgpack` of that text gives the payload again, byte for byte, and it
checks that on every payload (it costs about 5 us of a message's 20 in the recorder). It holds
for what the wire's senders write: msgspec writes a float as its shortest repr, which reads back
to the same double (-0.0 included), ints stay ints (1.0 stays a float), bools, None, strings and
nested lists and maps keep their type and order. It fails, and the recorder keeps the bytes as
they are, for a float32, a non-minimal integer or a str8 header where msgpack writes another, a
bin value (JSON has no bytes: msgspec writes base64 text), and NaN or an infinity (msgspec writes
null; the wire refuses them anyway). ``tests/twin/launch/test_foxglove.py`` checks both on
arbitrary msgpack values.

**Simulated time.** :class:`SimClock` stamps each message with the simulated instant it is
about: ``tick`` x 10 ms (every message with a ``t`` has its ``tick``); one without (results,
liveliness, a replay's status) gets the latest instant seen.
"""

from __future__ import annotations

from typing import Any

import msgpack
import msgspec

from twin.protocol import params as P
from twin.protocol.wire_fields import WireError, unpack

DT_NS = round(P.DT * 1e9)
#: The world's tick going back by more than this is a reset (a new epoch of the run), not two
#: of its messages handed over out of order
RESET_TICKS = 100
#: A message of an agent this far ahead of the world is of the world before a reset
AHEAD_NS = 1_000_000_000
_ENCODE = msgspec.json.Encoder().encode
_DECODE = msgspec.json.Decoder().decode


def to_json(data: bytes) -> tuple[bytes, Any] | None:
    """``(JSON text, value)`` of the msgpack payload ``data``, or None where the JSON text would
    not give ``data`` back exactly (or ``data`` is no msgpack the wire would take)."""
    try:
        value = unpack(data)
        text = _ENCODE(value)
        if msgpack.packb(_DECODE(text), use_bin_type=True) != data:
            return None
    except (WireError, msgspec.EncodeError, TypeError, ValueError, RecursionError):
        return None  # not msgpack the wire takes, or too deep
    return text, value


def to_msgpack(text: bytes) -> bytes:
    """The wire payload of a JSON text :func:`to_json` made."""
    return msgpack.packb(_DECODE(text), use_bin_type=True)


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
