"""The dashboard's side of the bus: subscribers that decode into a latest-state store.

The dashboard reads only what the twin publishes: ``WorldState`` (ground truth, 10 Hz), each
agent's ``AgentState`` (what it believes, 10 Hz), the ``Event`` log and ``RunInfo``; on a
replay, also its ``ReplayStatus`` (a seek there starts the event log again: the replay sends
the latest events before the instant it goes to). Zenoh
callbacks here only decode, validate and store under a lock; they never block and never call
zenoh. Operator commands (``MaintainCommand`` and ``ControlCommand`` queries) are sent from the
bus's own worker thread, one at a time, in the order they were asked for.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import zenoh

from twin.protocol.transport import encoding, undeclare_all
from twin.protocol.wire import (
    AgentState,
    CommandReply,
    ControlCommand,
    Event,
    Keys,
    MaintainCommand,
    RejectCounter,
    ReplayCommand,
    ReplayStatus,
    RunInfo,
    WireError,
    WorldState,
    decode,
)

log = logging.getLogger("dashboard.bus")
R = TypeVar("R", CommandReply, ReplayStatus)

EVENT_LOG_LEN = 500  # events kept for the log panel (its filters search them all)
COMMAND_LOG_LEN = 20  # operator commands and the world's answers kept for the panel
PACE_SAMPLES = 30  # world states (10 Hz) the achieved speed is measured over: 3 s


@dataclass
class Snapshot:
    """A consistent copy of the store, for one update of the dashboard."""

    world: WorldState | None
    agents: dict[int, AgentState]
    run: RunInfo | None
    events: list[Event]
    replies: dict[int, CommandReply]
    version: int  # grows by one on every stored message
    commands: list[tuple[str, CommandReply]] = field(default_factory=list)  # (what, answer)
    achieved_speed: float | None = None  # simulated seconds per wall second, lately
    agent_age_s: dict[int, float] = field(default_factory=dict)  # since each agent's last state
    replay: ReplayStatus | None = None  # a replay's newest status (None: a live world)
    replay_age_s: float = 0.0  # since it came


@dataclass
class Store:
    """Thread-safe latest-state store, filled by the zenoh callbacks."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    world: WorldState | None = None
    agents: dict[int, AgentState] = field(default_factory=dict)
    run: RunInfo | None = None
    events: deque = field(default_factory=lambda: deque(maxlen=EVENT_LOG_LEN))
    replies: dict[int, CommandReply] = field(default_factory=dict)
    commands: deque = field(default_factory=lambda: deque(maxlen=COMMAND_LOG_LEN))
    version: int = 0
    #: (wall clock, simulated time) of the latest world states: the speed the run reaches
    pace: deque = field(default_factory=lambda: deque(maxlen=PACE_SAMPLES))
    heard_at: dict[int, float] = field(default_factory=dict)  # each agent's last state, wall
    replay: ReplayStatus | None = None
    replay_at: float = 0.0  # (wall clock, monotonic)
    world_news: threading.Event = field(default_factory=threading.Event)  # set on a world state

    def achieved_speed(self) -> float | None:
        """Simulated seconds per wall second over the latest world states (at least 1 s of
        wall clock), or None before there are enough."""
        if len(self.pace) < 2:
            return None
        (w0, t0), (w1, t1) = self.pace[0], self.pace[-1]
        return (t1 - t0) / (w1 - w0) if w1 - w0 >= 1.0 else None

    def snapshot(self) -> Snapshot:
        """Copy the store's latest values (the messages themselves are never mutated)."""
        with self.lock:
            return Snapshot(
                self.world,
                dict(self.agents),
                self.run,
                list(self.events),
                dict(self.replies),
                self.version,
                list(self.commands),
                self.achieved_speed(),
                {r: time.monotonic() - t for r, t in self.heard_at.items()},
                self.replay,
                time.monotonic() - self.replay_at,
            )


class Bus:
    """Subscribes to one run's telemetry on ``session`` and sends operator commands.

    Args:
        session: an open zenoh session (shared with the world in ``swarm-twin up``).
        run_id: the run to watch.
        prefix: key-expression prefix (default ``swarm/@v1``).
        name: this dashboard's name in its liveliness token ``alive/dashboard/<name>``.
        token: operator token sent with every command ("" if none).
    """

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str = "default",
        *,
        prefix: str | None = None,
        name: str = "viser",
        token: str = "",
    ):
        self.session = session
        self.keys = Keys(run_id, prefix) if prefix else Keys(run_id)
        self.store = Store()
        self.rejects = RejectCounter(log)
        self.token = token
        self._commands: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        k = self.keys
        self._entities = [
            session.declare_subscriber(k.world_state, self._on_world),
            session.declare_subscriber(k.all_robots("state"), self._on_agent),
            session.declare_subscriber(k.world_events, self._on_event),
            session.declare_subscriber(k.world_run, self._on_run),
            session.declare_subscriber(k.replay_status, self._on_replay),
            session.liveliness().declare_token(k.alive_dashboard(name)),
        ]
        self._worker = threading.Thread(target=self._serve, name="dashboard-bus", daemon=True)
        self._worker.start()

    # --- zenoh callbacks: decode and store only ------------------------------------------------

    def _decode(self, cls, sample: zenoh.Sample, robot: int | None = None):
        key = str(sample.key_expr)
        try:
            return decode(cls, sample.payload.to_bytes(), robot=robot)
        except WireError as e:
            self.rejects.reject(key, key, e)
            return None

    def _on_world(self, sample: zenoh.Sample) -> None:
        msg = self._decode(WorldState, sample)
        if msg is not None:
            with self.store.lock:
                prev = self.store.world
                if prev is not None and msg.tick < prev.tick:
                    self.store.agents.clear()  # a reset world: the agents start afresh too
                if prev is not None and (msg.tick < prev.tick or msg.t == prev.t):
                    self.store.pace.clear()  # a reset, or a pause: measure afresh
                self.store.pace.append((time.monotonic(), msg.t))
                self.store.world = msg
                self.store.version += 1
            self.store.world_news.set()

    def _on_agent(self, sample: zenoh.Sample) -> None:
        robot = self.keys.robot_id(str(sample.key_expr))
        if robot is None:
            return
        msg = self._decode(AgentState, sample, robot)
        if msg is not None:
            with self.store.lock:
                prev = self.store.agents.get(robot)
                if prev is None or msg.tick >= prev.tick or msg.tick < prev.tick - 1000:
                    self.store.agents[robot] = msg  # (a restarted run starts again at tick 0)
                self.store.heard_at[robot] = time.monotonic()
                self.store.version += 1

    def _on_event(self, sample: zenoh.Sample) -> None:
        msg = self._decode(Event, sample)
        if msg is not None and msg.kind != "block_excavated":  # too many for a log
            with self.store.lock:
                self.store.events.append(msg)
                self.store.version += 1

    def _on_run(self, sample: zenoh.Sample) -> None:
        msg = self._decode(RunInfo, sample)
        if msg is not None:
            with self.store.lock:
                self.store.run = msg
                self.store.version += 1

    def _on_replay(self, sample: zenoh.Sample) -> None:
        msg = self._decode(ReplayStatus, sample)
        if msg is not None:
            self._store_replay(msg)

    def _store_replay(self, msg: ReplayStatus) -> None:
        with self.store.lock:
            prev = self.store.replay
            if prev is not None and msg.seeks != prev.seeks:
                self.store.events.clear()  # the replay sends the log as it was there
                self.store.pace.clear()
            self.store.replay = msg
            self.store.replay_at = time.monotonic()
            self.store.version += 1

    # --- queries, from our own threads ---------------------------------------------------------

    def fetch_run_info(self, timeout_s: float = 1.0) -> RunInfo | None:
        """Ask the world for the run's configuration once; None if nobody answered."""
        for reply in self.session.get(self.keys.world_config, timeout=timeout_s):
            if reply.ok is None:
                continue
            try:
                info = decode(RunInfo, reply.ok.payload.to_bytes())
            except WireError as e:
                log.warning("ignoring invalid world config reply: %s", e)
                continue
            with self.store.lock:
                if self.store.run is None:
                    self.store.run = info
            return info
        return None

    def request_maintain(
        self,
        robot: int,
        subsystems: list[str] | None = None,
        on_reply: Callable[[CommandReply], None] | None = None,
    ) -> None:
        """Queue a ``MaintainCommand`` for ``robot``; its reply lands in ``store.replies`` and
        goes to ``on_reply`` (called from the bus's worker)."""
        cmd = MaintainCommand(robot=robot, subsystems=list(subsystems or []), token=self.token)
        self._commands.put((cmd, on_reply))

    def request_control(
        self, action: str, on_reply: Callable[[CommandReply], None] | None = None, **fields
    ) -> None:
        """Queue a ``ControlCommand`` (``robot``, ``value``, ``on``, ``seed``, ``subsystem`` as
        keywords); its reply lands in ``store.commands`` and goes to ``on_reply``."""
        try:
            cmd = ControlCommand(action=action, token=self.token, **fields)
        except TypeError as e:  # a bug in the caller: answer it like the world would
            if on_reply is not None:
                on_reply(CommandReply(ok=False, reason=str(e)))
            return
        self._commands.put((cmd, on_reply))

    def request_replay(
        self, action: str, on_reply: Callable[[CommandReply], None] | None = None, **fields
    ) -> None:
        """Queue a ``ReplayCommand`` (``speed``, ``position_s`` as keywords); the replay's
        status lands in ``store.replay``, and ``on_reply`` gets whether it was obeyed."""
        self._commands.put((ReplayCommand(action=action, **fields), on_reply))

    def replay_command(self, cmd: ReplayCommand, timeout_s: float = 5.0) -> CommandReply:
        """Send one ``ReplayCommand``; its ``ReplayStatus`` is stored, its gist returned."""
        status = self._query(self.keys.replay_cmd, cmd, ReplayStatus, "replay", timeout_s)
        if isinstance(status, CommandReply):
            return status  # (no answer, or a bad one)
        self._store_replay(status)
        return CommandReply(ok=not status.reason, reason=status.reason or "ok")

    def maintain(self, cmd: MaintainCommand, timeout_s: float = 5.0) -> CommandReply:
        """Send one ``MaintainCommand`` and wait for the world's ``CommandReply``."""
        return self._ask(self.keys.cmd_maintain, cmd, timeout_s)

    def control(self, cmd: ControlCommand, timeout_s: float = 5.0) -> CommandReply:
        """Send one ``ControlCommand`` and wait for the world's ``CommandReply``."""
        return self._ask(self.keys.cmd_control, cmd, timeout_s)

    def _ask(self, key: str, cmd, timeout_s: float) -> CommandReply:
        return self._query(key, cmd, CommandReply, "world", timeout_s)

    def _query(
        self, key: str, cmd, reply_cls: type[R], who: str, timeout_s: float
    ) -> R | CommandReply:
        """``cmd`` as a query on ``key``: the first answer as ``reply_cls``, or a refusing
        ``CommandReply`` saying that ``who`` did not answer, or answered nonsense."""
        for reply in self.session.get(
            key, payload=cmd.to_msgpack(), encoding=encoding(type(cmd)), timeout=timeout_s
        ):
            if reply.ok is None:
                continue
            try:
                return decode(reply_cls, reply.ok.payload.to_bytes())
            except WireError as e:
                return CommandReply(ok=False, reason=f"invalid reply from the {who}: {e}")
        return CommandReply(ok=False, reason=f"no {who} answered within {timeout_s:.0f} s")

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                cmd, on_reply = self._commands.get(timeout=0.2)
            except queue.Empty:
                continue
            maintain = isinstance(cmd, MaintainCommand)
            try:
                if isinstance(cmd, ReplayCommand):
                    answer = self.replay_command(cmd)
                else:
                    answer = self.maintain(cmd) if maintain else self.control(cmd)
            except Exception as e:  # a closed session while stopping
                answer = CommandReply(ok=False, reason=f"command failed: {e}")
            what = f"service robot {cmd.robot}" if maintain else command_name(cmd)
            with self.store.lock:
                if maintain:
                    self.store.replies[cmd.robot] = answer
                self.store.commands.append((what, answer))
                self.store.version += 1
            if on_reply is not None:
                try:
                    on_reply(answer)
                except Exception:  # e.g. the browser that asked has gone
                    log.debug("reply callback failed", exc_info=True)

    def wait_for(self, predicate, timeout_s: float) -> bool:
        """Poll ``predicate(snapshot)`` until true or ``timeout_s`` passed (for tests, tools)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.store.snapshot()):
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        """Stop the worker and undeclare everything (before the session closes)."""
        self._stop.set()
        self._worker.join(timeout=6.0)
        undeclare_all(self._entities)


def command_name(cmd: ControlCommand | ReplayCommand) -> str:
    """A short human name of a control command, for the operator's log."""
    a = cmd.action
    if isinstance(cmd, ReplayCommand):
        if a == "seek":
            return f"replay seek {cmd.position_s:.1f} s"
        return f"replay speed {cmd.speed:g}x" if a == "speed" else f"replay {a}"
    if a == "speed":
        return f"speed {cmd.value:g}x"
    if a == "reset":
        return "reset" + (f" seed {cmd.seed}" if cmd.seed >= 0 else "")
    if a == "recall":
        return f"{'recall' if cmd.on else 'release'} robot {cmd.robot}"
    if a == "auto_maintenance":
        return f"automatic maintenance {'on' if cmd.on else 'off'}"
    if a == "degrade":
        return f"degrade robot {cmd.robot} {cmd.subsystem} +{cmd.value:g}"
    return a
