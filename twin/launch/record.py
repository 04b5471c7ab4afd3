"""Recording the bus: every sample under a run's root, with its receive time, into an MCAP file.

The file has one MCAP channel per key expression (topic = the key, e.g.
``swarm/@v1/default/robot/3/sense``) whose messages are the payload bytes exactly as they were on
the wire (message encoding ``msgpack``), and one schema per wire message (schema name = the class
in ``twin.protocol.wire``, a JSON schema of its fields). Liveliness tokens are recorded too, on
channels with ``metadata["kind"] == "liveliness"`` (message encoding ``json``, ``{"alive":
true|false}``), so that a replay brings the same tokens up and down. The file's ``swarm-twin``
metadata record names the recorded prefix and run.

``log_time`` is the receive time (ns since the Unix epoch, taken from a monotonic clock so that
it never goes back); ``publish_time`` is the sender's zenoh timestamp where the sample has one,
else the receive time.

The file is written under a temporary name in the target's directory and renamed into place when
the recorder closes, so FILE.mcap is either absent or a complete recording (a SIGKILLed recorder
leaves only its ``.FILE.mcap.*.tmp``). Memory is bounded: samples wait in a bounded queue (a full
queue holds the sender back, like zenoh's FifoChannel) and the MCAP writer streams 1 MiB chunks to
disk.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import zenoh
from mcap.writer import CompressionType, Writer

from twin import __version__
from twin.protocol import wire
from twin.protocol.config import RunConfig
from twin.protocol.transport import undeclare_all

log = logging.getLogger("twin.record")

QUEUE_SIZE = 8192  # samples between zenoh and the disk (a few MiB at most)
FLUSH_TIMEOUT_S = 30.0
METADATA_NAME = "swarm-twin"
LIVELINESS = "liveliness"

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

_JSON_TYPES = {
    "int": "integer",
    "float": "number",
    "bool": "boolean",
    "str": "string",
    "list": "array",
    "dict": "object",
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


def _encoded_class(enc: str) -> type[wire.Message] | None:
    """The wire class an encoding names (``application/msgpack;Act``), or None."""
    mime, _, schema = enc.partition(";")
    cls = getattr(wire, schema, None) if mime == "application/msgpack" and schema else None
    return cls if isinstance(cls, type) and issubclass(cls, wire.Message) else None


def json_schema(cls: type[wire.Message]) -> bytes:
    """A JSON schema of ``cls``'s fields, for tools that show a channel's structure."""
    props: dict[str, Any] = {"v": {"type": "integer", "const": wire.SCHEMA_VERSION}}
    for f in fields(cls):
        props[f.name] = {"type": _JSON_TYPES.get(str(f.type), "object")}
    doc = (cls.__doc__ or "").strip().splitlines()
    return json.dumps(
        {
            "title": cls.__name__,
            "description": doc[0] if doc else "",
            "type": "object",
            "properties": props,
            "required": ["v", *(f.name for f in fields(cls))],
        }
    ).encode()


class Recorder:
    """Records everything under ``keys.root`` on ``session`` into the MCAP file ``path``.

    Subscribes at construction: make the recorder before the world and agents start, on the
    session (or a session routed to the one) they talk on. ``close`` finishes the file and
    renames it into place; use it as a context manager so that an interrupted run still leaves a
    complete (shorter) recording.
    """

    def __init__(
        self,
        session: zenoh.Session,
        path: str | os.PathLike,
        keys: wire.Keys,
        *,
        queue_size: int = QUEUE_SIZE,
    ):
        self.path = Path(path)
        self.keys = keys
        self.messages = 0
        self.bytes = 0
        self._error: BaseException | None = None
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent
        )
        self._tmp = Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        self._file = os.fdopen(fd, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"swarm-twin/{__version__}")
        self._t0_wall = time.time_ns()
        self._t0_mono = time.monotonic_ns()
        self._writer.add_metadata(
            METADATA_NAME,
            {
                "version": __version__,
                "prefix": keys.prefix,
                "run": keys.run,
                "root": keys.root,
                "started_unix_ns": str(self._t0_wall),
            },
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._q: queue.Queue = queue.Queue(maxsize=queue_size)
        self._flush_key = f"{keys.root}/record/flush"
        self._flush_token = os.urandom(16)
        self._flushed = threading.Event()
        self._thread = threading.Thread(target=self._drain, name="recorder", daemon=True)
        self._thread.start()
        self._session = session
        everything = f"{keys.root}/**"
        self._entities: list[Any] = [
            session.declare_subscriber(everything, self._on_sample),
            session.liveliness().declare_subscriber(everything, self._on_alive, history=True),
        ]

    # --- zenoh callbacks: stamp and queue only ------------------------------------------------

    def _now(self) -> int:
        return self._t0_wall + time.monotonic_ns() - self._t0_mono

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return  # nobody deletes on this bus; a replay has no use for it
        if str(sample.key_expr) == self._flush_key:
            if sample.payload.to_bytes() == self._flush_token:
                self._flushed.set()
            return  # a recorder's barrier, never recorded
        log_time = self._now()
        publish_time = log_time
        ts = sample.timestamp
        if ts is not None:
            with contextlib.suppress(Exception):
                publish_time = int(ts.get_time().timestamp() * 1e9)
        self._q.put(
            (
                log_time,
                publish_time,
                str(sample.key_expr),
                False,
                sample.payload.to_bytes(),
                str(sample.encoding),
            )
        )

    def _on_alive(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        now = self._now()
        self._q.put(
            (now, now, str(sample.key_expr), True, json.dumps({"alive": alive}).encode(), "")
        )

    # --- the writer thread -------------------------------------------------------------------

    def _channel(self, key: str, liveliness: bool, enc: str = "") -> int:
        kind = LIVELINESS if liveliness else "put"
        cid = self._channels.get((key, kind))
        if cid is not None:
            return cid
        if liveliness:
            sid = self._schema(
                "Liveliness",
                json.dumps(
                    {
                        "title": "Liveliness",
                        "type": "object",
                        "properties": {"alive": {"type": "boolean"}},
                        "required": ["alive"],
                    }
                ).encode(),
            )
            cid = self._writer.register_channel(key, "json", sid, {"kind": kind})
        else:
            # what the sample says it is (its encoding's schema), else what its key implies
            cls = _encoded_class(enc) or wire_class(self.keys.root, key)
            sid = self._schema(cls.__name__, json_schema(cls)) if cls is not None else 0
            cid = self._writer.register_channel(key, "msgpack", sid, {"kind": kind})
        self._channels[(key, kind)] = cid
        return cid

    def _schema(self, name: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", data)
        return sid

    def _drain(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            if self._error is not None:
                continue  # keep draining so that no zenoh thread waits on a dead recorder
            log_time, publish_time, key, liveliness, data, enc = item
            try:
                cid = self._channel(key, liveliness, enc)
                seq = self._sequence.get(cid, 0)
                self._sequence[cid] = seq + 1
                self._writer.add_message(
                    cid, log_time=log_time, data=data, publish_time=publish_time, sequence=seq
                )
                self.messages += 1
                self.bytes += len(data)
            except BaseException as e:  # disk full, ...: reported by close()
                self._error = e
                log.error("recording to %s failed: %s", self.path, e)

    # --- the end -------------------------------------------------------------------------------

    def _flush(self) -> None:
        """Wait until zenoh has handed over every sample put on our session before now.

        Zenoh runs subscriber callbacks on its own threads, even for puts on the same session:
        the world's last messages (its RunResults) may not have reached us yet when the run
        returns. A barrier put on our own key arrives after them.
        """
        try:
            self._session.put(
                self._flush_key, self._flush_token, congestion_control=zenoh.CongestionControl.BLOCK
            )
        except Exception as e:  # a closed session: nothing more can arrive anyway
            log.debug("flush put failed: %s", e)
            return
        if not self._flushed.wait(FLUSH_TIMEOUT_S):
            log.warning(
                "recorder: zenoh did not deliver the flush barrier in %.0f s; "
                "the last messages may be missing",
                FLUSH_TIMEOUT_S,
            )

    def _stop(self) -> None:
        if self._entities:
            self._flush()
        undeclare_all(self._entities)  # no callback runs after this
        self._q.put(None)
        self._thread.join()

    def close(self) -> None:
        """Write the file's index and summary, fsync, rename to ``path``."""
        if self._closed:
            return
        self._closed = True
        try:
            self._stop()
            if self._error is not None:
                raise OSError(f"recording to {self.path} failed: {self._error}")
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self._tmp, self.path)
        except BaseException:
            self._discard()
            raise
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)

    def abort(self) -> None:
        """Stop recording and leave nothing behind."""
        if self._closed:
            return
        self._closed = True
        try:
            self._stop()
        finally:
            self._discard()

    def _discard(self) -> None:
        with contextlib.suppress(Exception):
            self._file.close()
        with contextlib.suppress(FileNotFoundError):
            self._tmp.unlink()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- `swarm-twin run --record` -------------------------------------------------------------------

Progress = Callable[[float, float], None]


def record_in_process(
    config: RunConfig, path: str | os.PathLike, progress: Progress | None = None
) -> dict[str, Any]:
    """``run_in_process`` on one in-memory session, with a recorder on that session."""
    from twin.launch import runner
    from twin.protocol.transport import in_memory_config

    with (
        zenoh.open(in_memory_config()) as session,
        Recorder(session, path, wire.Keys(config.run_id)),
    ):
        return runner.run_in_process(config, session=session, progress=progress)


def record_multiprocess(
    config: RunConfig,
    path: str | os.PathLike,
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | None = None,
    prefix: str | None = None,
    progress: Progress | None = None,
    log_level: str = "WARNING",
) -> dict[str, Any]:
    """``runner.run_multiprocess`` with a recorder on the world's router session.

    The recorder subscribes on the router itself, before the world declares anything, so that
    it misses nothing (a recorder joining as a separate client could miss the run's start).
    """
    from twin.launch import runner

    keys = wire.Keys(config.run_id, prefix) if prefix else wire.Keys(config.run_id)
    return runner.run_multiprocess(
        config,
        listen=listen,
        connect=connect,
        config_file=config_file,
        prefix=prefix,
        progress=progress,
        log_level=log_level,
        attach=lambda session: Recorder(session, path, keys),
    )
