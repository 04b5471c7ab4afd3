"""Recording the bus: every sample under a run's root into an MCAP file that Foxglove opens and
decodes as it is, and that ``swarm-twin replay`` puts back on the bus byte for byte.

What the channels hold (JSON, with the wire's JSON Schemas; the scene in Foxglove's well-known
schemas; times in simulated time): ``twin.launch.record_channels`` and ``twin.launch.foxglove``.
Liveliness tokens are recorded too, so that a replay brings the same tokens up and down. The
file's ``swarm-twin`` metadata record names the recorded prefix and run.

The file is written under a temporary name in the target's directory and renamed into place when
the recorder closes, so FILE.mcap is either absent or a complete recording (a SIGKILLed recorder
leaves only its ``.FILE.mcap.*.tmp``). Memory is bounded: samples wait in a bounded queue (a full
queue holds the sender back, like zenoh's FifoChannel) and the MCAP writer streams 1 MiB chunks to
disk.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh
from mcap.writer import CompressionType, Writer

from twin import __version__
from twin.launch.record_channels import Channels
from twin.protocol import wire
from twin.protocol.config import RunConfig
from twin.protocol.transport import undeclare_all

log = logging.getLogger("twin.record")

QUEUE_SIZE = 8192  # samples between zenoh and the disk (a few MiB at most)
FLUSH_TIMEOUT_S = 30.0
METADATA_NAME = "swarm-twin"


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
                "log_time": "simulated",  # (older recordings: receive time; docs/protocol.md)
            },
        )
        self._channels = Channels(self._writer, keys.root)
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
        publish_time = self._now()
        ts = sample.timestamp
        if ts is not None:
            with contextlib.suppress(Exception):
                publish_time = int(ts.get_time().timestamp() * 1e9)
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        self._q.put((publish_time, key, None, data, str(sample.encoding)))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        self._q.put((self._now(), str(sample.key_expr), alive, b"", ""))

    # --- the writer thread -------------------------------------------------------------------

    def _drain(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            if self._error is not None:
                continue  # keep draining so that no zenoh thread waits on a dead recorder
            publish_time, key, alive, data, enc = item
            try:
                if alive is None:
                    self._channels.sample(key, data, enc, publish_time)
                else:
                    self._channels.liveliness(key, alive, publish_time)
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
    agents_per_process: int = 1,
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
        agents_per_process=agents_per_process,
    )
