"""The world node's queryables: maintenance (``cmd/maintain``) and control (``cmd/control``),
each decoded, authorised by the operator token and answered with a CommandReply; and the run's
config (``world/config``), answered from a thread of its own.

A mixin of :class:`twin.world.node.WorldNode`, which holds the world and the session (what of
its state this mixin uses is declared in the class).
"""

from __future__ import annotations

import hmac
import logging
import queue
from typing import TYPE_CHECKING

from twin.protocol.transport import encoding
from twin.protocol.wire import (
    SPEED_RANGE,
    CommandReply,
    ControlCommand,
    MaintainCommand,
    RunInfo,
    WireError,
    decode,
)

if TYPE_CHECKING:
    import threading

    import zenoh
    from zenoh.handlers import Handler

    from twin.protocol.config import RunConfig
    from twin.protocol.keys import Keys
    from twin.protocol.wire_fields import RejectCounter
    from twin.world.world import World

log = logging.getLogger("twin.world")


class CommandQueries:
    """Maintenance and control commands and config queries, answered; mixed into the world
    node."""

    # the world node's state (set in its __init__ and _declare)
    config: RunConfig
    keys: Keys
    world: World
    rejects: RejectCounter
    operator_token: str  # "": no token needed
    demo: bool  # the degrade command is accepted
    _stop: threading.Event
    _config_queries: queue.Queue[zenoh.Query]
    _q_maintain: zenoh.Queryable[Handler[zenoh.Query]]
    _q_control: zenoh.Queryable[Handler[zenoh.Query]]
    _paused: bool
    _pending_reset: int | None  # seed of a reset to apply before the next step
    _rebase: bool  # realtime: restart the wall clock from now

    if TYPE_CHECKING:  # the world node's

        def _run_info(self) -> RunInfo: ...

        def _publish_run(self) -> None: ...

        def _event(self, kind: str, robot: int, detail: str) -> None: ...

        def _set_status(self, status: str) -> None: ...

    def _on_config_query(self, query: zenoh.Query) -> None:
        try:
            self._config_queries.put_nowait(query)
        except queue.Full:  # a flood of config queries: the askers time out, the world goes on
            pass

    def _serve_config(self) -> None:
        # Our own thread, not a zenoh callback: replying here cannot deadlock zenoh. It polls a
        # Python queue (not a blocking zenoh recv) so that close() can join it: a thread still
        # inside zenoh when the interpreter exits aborts the process.
        while not self._stop.is_set():
            try:
                query = self._config_queries.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                # leaving the with-block finalises the query: the asker's get() ends now, not
                # when the next query comes (or its timeout)
                with query:
                    query.reply(
                        self.keys.world_config,
                        self._run_info().to_msgpack(),
                        encoding=encoding(RunInfo),
                    )
            except Exception as e:  # a query from a vanished client
                log.debug("config reply failed: %s", e)

    def _serve_commands(self) -> None:
        """Answer queued operator commands (from the stepping thread: they may change the world)."""
        for queryable, key, handle in (
            (self._q_maintain, self.keys.cmd_maintain, self._maintain),
            (self._q_control, self.keys.cmd_control, self._control),
        ):
            while True:
                query = queryable.try_recv()
                if query is None:
                    break
                try:
                    # leaving the with-block finalises the query: the asker's get() ends now
                    with query:
                        query.reply(
                            key, handle(query).to_msgpack(), encoding=encoding(CommandReply)
                        )
                except Exception as e:
                    log.debug("command reply failed: %s", e)

    def _authorised(self, token: str) -> bool:
        return not self.operator_token or hmac.compare_digest(
            token.encode(), self.operator_token.encode()
        )

    def _command(self, query: zenoh.Query, cls, key: str):
        """The query's validated command, or the CommandReply refusing it (counted)."""
        payload = query.payload
        try:
            if payload is None:
                raise WireError(f"{cls.__name__}: empty query payload")
            return decode(cls, payload.to_bytes())
        except WireError as e:
            self.rejects.reject(key, "operator", e)
            return CommandReply(ok=False, reason=str(e))

    def _maintain(self, query: zenoh.Query) -> CommandReply:
        cmd = self._command(query, MaintainCommand, self.keys.cmd_maintain)
        if isinstance(cmd, CommandReply):
            return cmd
        if not self._authorised(cmd.token):
            self._event("command_refused", cmd.robot, "bad operator token")
            return CommandReply(ok=False, reason="not authorised: bad operator token")
        ok, reason = self.world.service(cmd.robot, cmd.subsystems)
        if not ok:
            self._event("command_refused", cmd.robot, reason)
        return CommandReply(ok=ok, reason=reason)

    def _control(self, query: zenoh.Query) -> CommandReply:
        cmd = self._command(query, ControlCommand, self.keys.cmd_control)
        if isinstance(cmd, CommandReply):
            return cmd
        if not self._authorised(cmd.token):
            ok, reason = False, "not authorised: bad operator token"
        else:
            ok, reason = self._apply_control(cmd)
        self._event(
            "command_accepted" if ok else "command_refused", cmd.robot, f"{cmd.action}: {reason}"
        )
        return CommandReply(ok=ok, reason=reason)

    def _apply_control(self, cmd: ControlCommand) -> tuple[bool, str]:
        """Validate and apply one run-control command; ``(accepted, reason)``."""
        a = cmd.action
        if a == "pause":
            if self._paused:
                return True, "already paused"
            self._paused = True
            self._set_status("paused")
            return True, f"paused at t={self.world.t:.1f} s"
        if a == "resume":
            if not self._paused:
                return True, "already running"
            self._paused, self._rebase = False, True
            self._set_status("running")
            return True, f"resumed at t={self.world.t:.1f} s"
        if a == "speed":
            lo, hi = SPEED_RANGE
            if self.config.clock != "realtime":
                return False, "speed applies to realtime runs (lockstep goes as fast as it can)"
            if not lo <= cmd.value <= hi:
                return False, f"speed {cmd.value:g} must be in [{lo:g}, {hi:g}]"
            self.config = self.config.replace(speed=cmd.value)
            self._rebase = True
            self._publish_run()
            return True, f"speed {cmd.value:g}x"
        if a == "reset":
            seed = self.config.seed if cmd.seed < 0 else cmd.seed
            self.config = self.config.replace(seed=seed)
            self._pending_reset = seed
            return True, f"reset with seed {seed}"
        if a == "recall":
            ok, reason = self.world.set_recall(cmd.robot, cmd.on)
            if ok:
                self._publish_run()
            return ok, reason
        if a == "auto_maintenance":
            mode = "auto" if cmd.on else "operator"
            ok, reason = self.world.set_maintenance_mode(mode)
            if ok:
                self.config = self.config.replace(maintenance=mode)
                self._publish_run()
            return ok, reason
        if a == "degrade":
            if not self.demo:
                return False, "demo mode is off (start the twin with swarm-twin up --demo)"
            return self.world.inject_degradation(cmd.robot, cmd.subsystem, cmd.value)
        return False, f"unknown action {a!r}"  # (the schema already refuses these)
