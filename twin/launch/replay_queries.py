"""The queries a replay answers (:class:`ReplayQueries`, a base of ``twin.launch.replay.Replay``):
its own ``replay/cmd``, and the world's ``world/config``, ``world/cmd/maintain`` and
``world/cmd/control``, so that clients of a live world attach to a replay as to one."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import zenoh

from twin.protocol import wire

log = logging.getLogger("twin.replay")

M = TypeVar("M", bound=wire.Message)
SERVE_POLL_S = 0.02  # queryables are polled this often (a command waits at most this long)


class ReplayQueries:
    """Serves a replay's queryables, each from a thread of its own (never a zenoh callback)."""

    # the replay's (twin.launch.replay.Replay)
    session: zenoh.Session
    keys: wire.Keys
    _stop: threading.Event
    _run_info: bytes | None
    _entities: list[Any]
    _threads: list[threading.Thread]

    if TYPE_CHECKING:  # (the replay's own, which these queries call)

        def command(self, cmd: wire.ReplayCommand) -> wire.ReplayStatus: ...

        def status(self, reason: str = "") -> wire.ReplayStatus: ...

    def _serve(self, queryable: zenoh.Queryable, answer: Callable[[zenoh.Query], bytes]) -> None:
        while not self._stop.is_set():
            # polled, not ``recv()``: a blocked ``recv()`` outlives ``undeclare()``, and each
            # of four threads then held up close() for its whole 5 s join
            try:
                query = queryable.try_recv()
            except Exception:
                return  # undeclared
            if query is None:
                self._stop.wait(SERVE_POLL_S)
                continue
            with query:  # leaving it sends the query's final reply: the client's get ends
                try:
                    query.reply(str(queryable.key_expr), answer(query))
                except Exception as e:  # a query from a vanished client
                    log.debug("reply on %s failed: %s", queryable.key_expr, e)

    def _answer_cmd(self, query: zenoh.Query) -> bytes:
        try:
            cmd = _decoded(wire.ReplayCommand, query)
        except wire.WireError as e:
            log.warning("replay command refused: %s", e)
            return self.status(reason=str(e)).to_msgpack()
        return self.command(cmd).to_msgpack()

    def _answer_config(self, query: zenoh.Query) -> bytes:
        return self._run_info or b""

    def _answer_maintain(self, query: zenoh.Query) -> bytes:
        return wire.CommandReply(
            ok=False, reason="this is a replay of a recorded run: nothing to service"
        ).to_msgpack()

    def _answer_control(self, query: zenoh.Query) -> bytes:
        """The world's run controls, applied to the replay where they mean something."""
        try:
            cmd = _decoded(wire.ControlCommand, query)
        except wire.WireError as e:
            return wire.CommandReply(ok=False, reason=str(e)).to_msgpack()
        if cmd.action in ("pause", "resume"):
            self.command(wire.ReplayCommand(action=cmd.action))
            return wire.CommandReply(ok=True, reason=f"replay {cmd.action}d").to_msgpack()
        lo, hi = wire.SPEED_RANGE
        if cmd.action == "speed" and lo <= cmd.value <= hi:
            self.command(wire.ReplayCommand(action="speed", speed=cmd.value))
            return wire.CommandReply(ok=True, reason=f"replay speed {cmd.value:g}x").to_msgpack()
        if cmd.action == "speed":
            reason = f"speed must be in [{lo:g}, {hi:g}], got {cmd.value:g}"
        else:
            reason = f"this is a replay of a recorded run: {cmd.action} does not apply"
        return wire.CommandReply(ok=False, reason=reason).to_msgpack()

    def _declare(self) -> None:
        """Every queryable declared before any is served, ``replay/cmd`` last: a client that
        has had an answer there (the tests' and dashboards' sign that the replay is up) finds
        the world's queryables in place too. (Declared in the other order, one at a time, a
        client on a busy machine once asked ``world/cmd/maintain`` before it existed.)"""
        k = self.keys
        served = []
        for key, answer in (
            (k.world_config, self._answer_config),
            (k.cmd_maintain, self._answer_maintain),
            (k.cmd_control, self._answer_control),
            (k.replay_cmd, self._answer_cmd),
        ):
            q = self.session.declare_queryable(key)
            self._entities.append(q)  # (undeclared on close, even if a later one fails)
            served.append((q, answer))
        for q, answer in served:
            t = threading.Thread(
                target=self._serve,
                args=(q, answer),
                daemon=True,
                name=f"replay-{str(q.key_expr).rsplit('/', 1)[-1]}",
            )
            t.start()
            self._threads.append(t)


def _decoded(cls: type[M], query: zenoh.Query) -> M:
    """A query's payload as a ``cls`` message; a ``WireError`` if it has none or a bad one."""
    if query.payload is None:
        raise wire.WireError(f"{cls.__name__}: empty query payload")
    return wire.decode(cls, query.payload.to_bytes())
