"""Replaying a recording: publish an MCAP file made by ``twin.launch.record`` back onto the bus.

Each message goes out on its recorded key (under another run id or prefix if asked), with the
recorded gaps between messages divided by the speed (0 = as fast as possible); liveliness
tokens come up and go down as they did. While it runs, the replay serves, under its root:

- ``world/config``: the newest replayed ``RunInfo`` (the first recorded one before that), so a
  dashboard or any client can attach as to a live world;
- ``world/cmd/maintain``: refuses (a recorded run cannot be serviced);
- ``world/cmd/control``: ``pause``, ``resume`` and ``speed`` steer the replay (so a dashboard's
  run controls work on it); the other actions are refused;
- ``replay/cmd``: a ``ReplayCommand`` (pause, resume, toggle, speed, seek, stop, status)
  answered with a ``ReplayStatus``, which is also published on ``replay/status`` at 1 Hz and
  on each change.

A seek goes on from the instant asked for, after sending what a subscriber had seen there
(``twin.launch.replay_seek``): the newest state of each topic, the latest events, the
liveliness tokens up at that instant. A seek after the end plays from there again, while the
replay lingers (``swarm-twin replay --stay``: until stopped).
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import msgpack
import zenoh

from twin.launch.record_channels import LIVELINESS, wire_class
from twin.launch.recording import Recording, ReplayError
from twin.launch.replay_queries import ReplayQueries
from twin.launch.replay_seek import instant
from twin.protocol import wire
from twin.protocol.transport import encoding, undeclare_all

log = logging.getLogger("twin.replay")

STATUS_EVERY_S = 1.0
MAX_WAIT_S = 0.25  # longest sleep between checks for pause, speed, seek and stop


class Replay(ReplayQueries):
    """Publishes a :class:`Recording` on ``session``.

    Args:
        run_id, prefix: publish under this run id / prefix instead of the recorded one.
        speed: real-time factor over the recording's own timing; 0 = as fast as possible.
        loop: start again at the end (until :meth:`stop`).
        paused: start paused (a ``resume`` command starts it).
        progress: called with a :class:`wire.ReplayStatus` about once a second.
    """

    def __init__(
        self,
        session: zenoh.Session,
        recording: Recording,
        *,
        run_id: str | None = None,
        prefix: str | None = None,
        speed: float = 1.0,
        loop: bool = False,
        paused: bool = False,
        progress: Callable[[wire.ReplayStatus], None] | None = None,
    ):
        if not 0.0 <= speed <= 1000.0:
            raise ValueError(f"--speed: must be in [0, 1000], got {speed}")
        self.session = session
        self.rec = recording
        self.keys = wire.Keys(run_id or recording.run, prefix or recording.prefix)
        self._remap_run = self.keys.run != recording.run
        self.loop = loop
        self.progress = progress
        self._cv = threading.Condition()
        self._speed = float(speed)
        self._paused = paused
        self._rec_anchor = recording.start_ns  # recording time at wall time _wall_anchor
        self._wall_anchor = time.monotonic_ns()
        self._stop = threading.Event()
        self._seek_ns: int | None = None  # a seek asked for, not yet taken by the run loop
        self.seeks = 0
        self._done = False
        self.sent = 0
        self._t = 0.0
        self._run_info = self._remap_payload(recording.first(f"{recording.root}/world/run"))
        self._publishers: dict[str, Any] = {}
        self._tokens: dict[str, Any] = {}
        self._entities: list[Any] = []
        self._threads: list[threading.Thread] = []

    # --- the clock ---------------------------------------------------------------------------

    def _position_ns(self) -> int:
        """Where in the recording the replay is now (recording ns)."""
        if self._paused or self._speed == 0:
            return self._rec_anchor
        return self._rec_anchor + int((time.monotonic_ns() - self._wall_anchor) * self._speed)

    def _reanchor(self) -> None:
        self._rec_anchor = self._position_ns()
        self._wall_anchor = time.monotonic_ns()

    def _wait_until(self, log_time: int) -> None:
        with self._cv:
            while not self._stop.is_set() and self._seek_ns is None:
                if self._paused:
                    self._cv.wait(MAX_WAIT_S)
                    continue
                if self._speed == 0:
                    self._rec_anchor = max(self._rec_anchor, log_time)
                    self._wall_anchor = time.monotonic_ns()
                    return
                ahead = log_time - self._position_ns()
                if ahead <= 0:
                    return
                self._cv.wait(min(ahead / self._speed / 1e9, MAX_WAIT_S))

    # --- control -------------------------------------------------------------------------------

    def pause(self) -> None:
        self.command(wire.ReplayCommand(action="pause"))

    def resume(self) -> None:
        self.command(wire.ReplayCommand(action="resume"))

    def set_speed(self, speed: float) -> None:
        self.command(wire.ReplayCommand(action="speed", speed=speed))

    def seek(self, position_s: float) -> None:
        self.command(wire.ReplayCommand(action="seek", position_s=position_s))

    def stop(self) -> None:
        self._stop.set()
        with self._cv:
            self._cv.notify_all()

    def command(self, cmd: wire.ReplayCommand) -> wire.ReplayStatus:
        with self._cv:
            action = cmd.action
            if action == "toggle":
                action = "resume" if self._paused else "pause"
            if action == "pause" and not self._paused:
                self._reanchor()
                self._paused = True
            elif action == "resume" and self._paused:
                self._wall_anchor = time.monotonic_ns()
                self._paused = False
            elif action == "speed":
                self._reanchor()
                self._speed = float(cmd.speed)
            elif action == "seek":
                at = self.rec.start_ns + round(min(cmd.position_s, self.rec.duration_s) * 1e9)
                self._seek_ns = self._rec_anchor = at
                self._wall_anchor = time.monotonic_ns()
                self._done = False
                self.seeks += 1
                # on the bus before what the seek sends (the run loop waits for this lock): a
                # client that sees ``seeks`` change knows that the state of another instant follows
                self._publish_status(self.status())
            elif action == "stop":
                self._stop.set()
            self._cv.notify_all()
        status = self.status()
        if action not in ("status", "seek"):  # (a seek's went out above, under the lock)
            self._publish_status(status)
        return status

    def status(self, reason: str = "") -> wire.ReplayStatus:
        with self._cv:
            pos = min(max(0, self._position_ns() - self.rec.start_ns) / 1e9, self.rec.duration_s)
            return wire.ReplayStatus(
                paused=self._paused,
                speed=self._speed,
                position_s=pos,
                duration_s=self.rec.duration_s,
                t=self._t,
                messages=self.sent,
                total=self.rec.total,
                loop=self.loop,
                done=self._done,
                reason=reason,
                seeks=self.seeks,
            )

    def _publish_status(self, status: wire.ReplayStatus) -> None:
        with contextlib.suppress(Exception):  # the session may be closing
            self.session.put(
                self.keys.replay_status, status.to_msgpack(), encoding=encoding(wire.ReplayStatus)
            )

    # --- publishing ------------------------------------------------------------------------------

    def _remap_key(self, key: str) -> str | None:
        head = self.rec.root + "/"
        if not key.startswith(head):
            return None
        return self.keys.root + "/" + key[len(head) :]

    def _remap_payload(self, data: bytes | None) -> bytes | None:
        """A RunInfo under another run id names that run in its config (clients check it)."""
        if data is None or not self._remap_run:
            return data
        try:
            d = msgpack.unpackb(data, raw=False)
            d["config"]["run_id"] = self.keys.run
            return msgpack.packb(d, use_bin_type=True)
        except Exception:
            return data

    def _note_time(self, leaf: str, data: bytes) -> None:
        if leaf in ("world/run", "world/state"):
            with contextlib.suppress(Exception):
                self._t = float(msgpack.unpackb(data, raw=False)["t"])

    def _publish(self, channel: Any, data: bytes) -> None:
        key = self._remap_key(channel.topic)
        if key is None:
            log.warning("skipping %s: not under the recorded root %s", channel.topic, self.rec.root)
            return
        if channel.metadata.get("kind") == LIVELINESS:
            try:
                alive = bool(json.loads(data)["alive"])
            except Exception:
                log.warning("skipping a bad liveliness record on %s", key)
                return
            token = self._tokens.pop(key, None)
            if token is not None:
                token.undeclare()
            if alive:
                self._tokens[key] = self.session.liveliness().declare_token(key)
            return
        try:
            data = self.rec.payload(channel, data)
        except ReplayError as e:
            log.warning("skipping %s", e)
            return
        leaf = key[len(self.keys.root) + 1 :]
        if leaf == "world/run":
            data = self._remap_payload(data) or data
            self._run_info = data
        self._note_time(leaf, data)
        pub = self._publishers.get(key)
        if pub is None:
            # BLOCK: a replay is worth something only if every message gets there
            cls = wire_class(self.keys.root, key)
            pub = self._publishers[key] = self.session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                encoding=encoding(cls) if cls is not None else None,
            )
        pub.put(data)

    def _drop_tokens(self) -> None:
        while self._tokens:
            _key, token = self._tokens.popitem()
            with contextlib.suppress(Exception):
                token.undeclare()

    # --- the run -------------------------------------------------------------------------------

    def run(self, linger_s: float = 0.0) -> wire.ReplayStatus:
        """Replay to the end (every pass with ``loop``) or until :meth:`stop`; the last status.

        ``linger_s``: then stay up that long (``math.inf``: until a ``stop`` command or
        :meth:`stop`), still answering queries, so that what is still in flight to slow
        subscribers gets there before the session closes (zenoh drops what a closing session
        has not sent yet), and so that a seek can play the recording again from there.
        """
        self._declare()
        beat = threading.Thread(target=self._heartbeat, daemon=True, name="replay-status")
        beat.start()
        self._threads.append(beat)
        try:
            start: int | None = None  # (None: a pass from the recording's start)
            while not self._stop.is_set():
                if start is None:
                    with self._cv:
                        self._rec_anchor = self.rec.start_ns
                        self._wall_anchor = time.monotonic_ns()
                seek = self._pass(start)
                if seek is None:
                    self._drop_tokens()  # the recorded processes are gone at the end
                    if self.loop and not self._stop.is_set():
                        start = None
                        continue
                    seek = self._end(linger_s)
                if seek is None:
                    break
                with self._cv:  # (as _pass's messages: a command is wholly before it or after)
                    self._jump(seek)
                start = seek
            return self.status()
        finally:
            self.close()

    def _heartbeat(self) -> None:
        """The status on ``replay/status`` once a second, playing, paused or lingering (a
        dashboard shows its timeline from the first it hears)."""
        while not self._stop.wait(STATUS_EVERY_S):
            self._publish_status(self.status())

    def _pass(self, start_ns: int | None) -> int | None:
        """Publish from ``start_ns`` (the start: None) to the end, or until a stop (None) or a
        seek (its instant)."""
        last_status = 0.0
        for channel, message in self.rec.messages(start_ns=start_ns):
            # published under the lock the commands take (an RLock: the calls below take it
            # again): a pause or a seek is then wholly before this message or wholly after it,
            # never between the check and the put (a state of before a seek once came after it)
            with self._cv:
                self._wait_until(message.log_time)
                if self._stop.is_set():
                    return None
                if (seek := self._take_seek()) is not None:
                    return seek
                self._publish(channel, message.data)
                self.sent += 1
            now = time.monotonic()
            if now - last_status >= STATUS_EVERY_S and self.progress is not None:
                last_status = now
                self.progress(self.status())
        return self._take_seek()

    def _end(self, linger_s: float) -> int | None:
        """At the end: say so, then linger ``linger_s``; a seek meanwhile (its instant)."""
        with self._cv:
            self._done = not self._stop.is_set()
        self._report(self.status())
        deadline = time.monotonic() + linger_s
        with self._cv:
            while not self._stop.is_set() and self._seek_ns is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(min(left, MAX_WAIT_S))
        return self._take_seek()

    def _take_seek(self) -> int | None:
        with self._cv:
            at, self._seek_ns = self._seek_ns, None
            return at

    def _jump(self, at_ns: int) -> None:
        """Make the bus as it was at ``at_ns``: the tokens up there, the newest states, the
        latest events."""
        now = instant(self.rec, at_ns)
        for key in list(self._tokens):
            rec_key = self.rec.root + key[len(self.keys.root) :]
            if rec_key not in now.alive:
                with contextlib.suppress(Exception):
                    self._tokens.pop(key).undeclare()
        for rec_key in sorted(now.alive):
            up = self._remap_key(rec_key)
            if up is not None and up not in self._tokens:
                self._tokens[up] = self.session.liveliness().declare_token(up)
        for channel, message in now.messages:
            self._publish(channel, message.data)

    def _report(self, status: wire.ReplayStatus) -> None:
        self._publish_status(status)
        if self.progress is not None:
            self.progress(status)

    def close(self) -> None:
        self.stop()
        self._drop_tokens()
        undeclare_all(self._entities)
        # a thread still inside zenoh when the interpreter exits aborts the process
        # ("FATAL: exception not rethrown"): wait for the queryables' threads to leave
        for t in self._threads:
            t.join(timeout=5.0)
        while self._publishers:
            _key, pub = self._publishers.popitem()
            with contextlib.suppress(Exception):
                pub.undeclare()
