"""A recording to replay: an MCAP file made by ``twin.launch.record``, opened and checked, its
bus messages read back in order as the wire's bytes (:mod:`twin.launch.replay` publishes them).

Both layouts read: JSON channels (recordings since Foxglove-readable ones, issue 16: turned back
into the msgpack they were) and msgpack channels (older recordings, and payloads JSON could not
hold exactly: their bytes as they are). The Foxglove scene's channels are not the bus's: left
out.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

from mcap.reader import make_reader

from twin.launch.record import METADATA_NAME
from twin.launch.record_channels import FOXGLOVE, LIVELINESS
from twin.launch.transcode import to_msgpack
from twin.protocol import wire


def _why(e: BaseException) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


class ReplayError(ValueError):
    """The file is missing, not an MCAP file, truncated or not a swarm-twin recording."""


class Recording:
    """An MCAP file written by ``twin.launch.record.Recorder``, opened and checked."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        if not os.path.isfile(self.path):
            raise ReplayError(f"{self.path}: no such file")
        self._file = open(self.path, "rb")  # noqa: SIM115 (closed by close())
        try:
            self._reader = make_reader(self._file)
            summary = self._reader.get_summary()
            if summary is None or summary.statistics is None:
                raise ReplayError(
                    f"{self.path}: MCAP file without a summary (an unfinished recording?)"
                )
            meta = {m.name: m.metadata for m in self._reader.iter_metadata()}
        except ReplayError:
            self._file.close()
            raise
        except Exception as e:  # mcap raises many kinds for a bad file; all mean the same here
            self._file.close()
            raise ReplayError(f"{self.path}: not a readable MCAP file ({_why(e)})") from None
        if METADATA_NAME not in meta or "root" not in meta[METADATA_NAME]:
            self._file.close()
            raise ReplayError(
                f"{self.path}: not a swarm-twin recording (no {METADATA_NAME!r} metadata)"
            )
        self.meta = meta[METADATA_NAME]
        self.root = self.meta["root"]
        self.prefix = self.meta.get("prefix", wire.DEFAULT_PREFIX)
        self.run = self.meta.get("run", "default")
        self.summary = summary
        stats = summary.statistics
        bus = [c for c in summary.channels.values() if c.metadata.get("kind") != FOXGLOVE]
        self.topics = sorted({c.topic for c in bus})  # the bus's, to replay
        self.total = sum(stats.channel_message_counts.get(c.id, 0) for c in bus)
        self.start_ns = stats.message_start_time
        self.end_ns = stats.message_end_time

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def messages(
        self,
        topics: list[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[Any, Any]]:
        """``(channel, message)`` of the bus (of ``topics`` only, if given) in recorded order;
        only those logged at ``start_ns`` or later and before ``end_ns``, if given."""
        try:
            for _schema, channel, message in self._reader.iter_messages(
                topics=self.topics if topics is None else topics,
                starting_at=start_ns,
                ending_before=end_ns,
                log_time_order=False,
            ):
                if channel.metadata.get("kind") != FOXGLOVE:
                    yield channel, message
        except Exception as e:  # McapError, and the zstd, struct and EOF errors of a damaged file
            raise ReplayError(f"{self.path}: corrupt MCAP data ({_why(e)})") from None

    @staticmethod
    def payload(channel: Any, data: bytes) -> bytes:
        """What was on the bus: a JSON message as the msgpack it was, other bytes as they are
        (a liveliness record stays its JSON ``{"alive": ...}``)."""
        if channel.message_encoding == "json" and channel.metadata.get("kind") != LIVELINESS:
            try:
                return to_msgpack(data)
            except ValueError as e:  # (json's errors are ValueErrors)
                raise ReplayError(f"{channel.topic}: a message is not JSON ({_why(e)})") from None
        return data

    def latest(self, topics: list[str], before_ns: int, since_ns: int | None = None) -> dict:
        """The last ``(channel, message)`` of each of ``topics`` logged before ``before_ns``
        (and at ``since_ns`` or later, if given): what a subscriber had seen at that instant."""
        last: dict[str, tuple[Any, Any]] = {}
        for channel, message in self.messages(topics, since_ns, before_ns):
            last[channel.topic] = (channel, message)
        return last

    def first(self, topic: str) -> bytes | None:
        """The first payload on ``topic`` as it was on the bus, or None."""
        for channel, message in self.messages([topic]):
            return self.payload(channel, message.data)
        return None

    def close(self) -> None:
        self._file.close()
