"""What a recording's channels hold, and the writing of each recorded sample into them.

A sample on key K becomes a message on the channel of topic K: its payload as JSON (message
encoding ``json``, the wire class's JSON Schema from ``twin.protocol.json_schema``, schema
encoding ``jsonschema``) where the JSON gives its bytes back exactly (``twin.launch.transcode``),
else its bytes as they are (message encoding ``msgpack``, on a second channel of the same
topic). ``log_time`` is the simulated time of the message (``transcode.SimClock``),
``publish_time`` the wall clock (the sender's zenoh timestamp, or when the recorder got it).
Each channel's ``metadata["kind"]``: ``put`` (the bus's samples: a replay publishes them),
``liveliness`` (a token up or down: ``{"alive": true|false}``), ``foxglove`` (the scene, made
by ``twin.launch.foxglove``: a replay skips them).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import msgspec
from mcap.writer import Writer

from twin.launch import foxglove
from twin.launch.transcode import SimClock, to_json
from twin.protocol import wire
from twin.protocol.json_schema import json_schema

PUT, LIVELINESS, FOXGLOVE = "put", "liveliness", "foxglove"
_ENCODE = msgspec.json.Encoder().encode

#: Wire class of each key under ``<root>/``: ``robot/*/<leaf>`` by leaf, the rest by path.
ROBOT_LEAVES: dict[str, type[wire.Message]] = {
    "sense": wire.SenseFrame,
    "act": wire.Act,
    "peer": wire.Peer,
    "state": wire.AgentState,
}
WORLD_KEYS: dict[str, type[wire.Message]] = {
    "world/state": wire.WorldState,
    "world/events": wire.Event,
    "world/run": wire.RunInfo,
    "world/results": wire.RunResults,
    "replay/status": wire.ReplayStatus,
}
#: The world's own messages: their ticks are the run's time (SimClock)
WORLD_CLASSES = (wire.SenseFrame, wire.WorldState, wire.Event, wire.RunInfo)
LIVELINESS_SCHEMA = {
    "title": "Liveliness",
    "description": "A liveliness token of the bus came up (alive) or went down",
    "type": "object",
    "properties": {"alive": {"type": "boolean"}},
    "required": ["alive"],
}


def wire_class(root: str, key: str) -> type[wire.Message] | None:
    """The message class published on ``key`` (under ``root``), or None for an unknown key."""
    if not key.startswith(root + "/"):
        return None
    rest = key[len(root) + 1 :]
    parts = rest.split("/")
    if len(parts) == 3 and parts[0] == "robot":
        return ROBOT_LEAVES.get(parts[2])
    return WORLD_KEYS.get(rest)


def encoded_class(enc: str) -> type[wire.Message] | None:
    """The wire class an encoding names (``application/msgpack;Act``), or None."""
    mime, _, schema = enc.partition(";")
    cls = getattr(wire, schema, None) if mime == "application/msgpack" and schema else None
    return cls if isinstance(cls, type) and issubclass(cls, wire.Message) else None


class Channels:
    """Writes samples of the bus under ``root`` into ``writer`` (one thread only)."""

    def __init__(self, writer: Writer, root: str):
        self._writer = writer
        self.root = root
        self.clock = SimClock()
        self.scene = foxglove.Scene()
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._classes: dict[tuple[str, str], Any] = {}  # (key, encoding) -> wire class or None

    def sample(self, key: str, data: bytes, enc: str, publish_time: int) -> None:
        """A put on ``key``: its payload ``data`` (zenoh encoding ``enc``) and what it shows."""
        cls = self._classes.get((key, enc), False)
        if cls is False:  # what the sample says it is (its encoding), else what its key implies
            cls = self._classes[(key, enc)] = encoded_class(enc) or wire_class(self.root, key)
        converted = to_json(data)
        if converted is None:  # kept as it came: its time is the latest instant
            self._add(key, PUT, "msgpack", cls, data, self.clock.latest_ns, publish_time)
            return
        text, value = converted
        log_time = self.clock.stamp(value, world=cls in WORLD_CLASSES)
        self._add(key, PUT, "json", cls, text, log_time, publish_time)
        if cls is not None and type(value) is dict:
            for topic, schema_name, message in self.scene.views(cls.__name__, value, log_time):
                sid = self._schema(schema_name, foxglove.schema, schema_name)
                cid = self._channel(topic, FOXGLOVE, "json", sid)
                self._write(cid, _ENCODE(message), log_time, publish_time)

    def liveliness(self, key: str, alive: bool, publish_time: int) -> None:
        """A liveliness token on ``key`` came up (``alive``) or went down."""
        sid = self._schema("Liveliness", _liveliness_schema, None)
        cid = self._channel(key, LIVELINESS, "json", sid)
        data = json.dumps({"alive": alive}).encode()
        self._write(cid, data, self.clock.latest_ns, publish_time)

    def _add(self, key, kind, encoding, cls, data, log_time, publish_time) -> None:
        sid = 0 if cls is None else self._schema(cls.__name__, _wire_schema, cls)
        self._write(self._channel(key, kind, encoding, sid), data, log_time, publish_time)

    def _write(self, cid: int, data: bytes, log_time: int, publish_time: int) -> None:
        seq = self._sequence.get(cid, 0)
        self._sequence[cid] = seq + 1
        self._writer.add_message(
            cid, log_time=log_time, data=data, publish_time=publish_time, sequence=seq
        )

    def _channel(self, topic: str, kind: str, encoding: str, sid: int) -> int:
        cid = self._channels.get((topic, kind, encoding))
        if cid is None:
            cid = self._writer.register_channel(topic, encoding, sid, {"kind": kind})
            self._channels[(topic, kind, encoding)] = cid
        return cid

    def _schema(self, name: str, make: Callable[[Any], bytes], arg: Any) -> int:
        """The id of schema ``name``, registered the first time as ``make(arg)``."""
        sid = self._schemas.get(name)
        if sid is None:
            data = make(arg)
            sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", data)
        return sid


def _wire_schema(cls: type[wire.Message]) -> bytes:
    return json.dumps(json_schema(cls)).encode()


def _liveliness_schema(_: Any) -> bytes:
    return json.dumps(LIVELINESS_SCHEMA).encode()
