"""The world process shell: a pure :class:`twin.world.world.World` wired to zenoh and a clock.

Lockstep: the world publishes tick k's SenseFrame to every live agent, waits until each of them
has answered with its Act for tick k (or its liveliness token is gone), then steps. Realtime: the
world steps on the wall clock x speed with the latest Act of each agent; an agent silent for
more than ``STALE_TICKS`` steps leaves its robot holding still. Nothing here touches the model:
zenoh callbacks only decode, validate and queue; the world is stepped from one thread.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from twin import __version__
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.transport import PublisherQoS, encoding, subscriber_callback, undeclare_all
from twin.protocol.wire import (
    Act,
    Event,
    Keys,
    RejectCounter,
    RunInfo,
    RunResults,
    SenseFrame,
    WireError,
    WorldState,
    decode,
)
from twin.world.node_commands import CommandQueries
from twin.world.node_lockstep import LockstepWait
from twin.world.world import World

log = logging.getLogger("twin.world")

STALE_TICKS = 50  # realtime: 0.5 s without an Act and the robot holds still
TELEMETRY_EVERY = 10  # world state at 10 Hz
RUNINFO_EVERY = 100  # run info at 1 Hz
RESET_QUIET_S = 0.5  # wall seconds between the old world's last frame and a reset's first


class WorldNode(CommandQueries, LockstepWait):
    """Runs one experiment on a zenoh session.

    Args:
        session: an open zenoh session (in-memory, peer or router).
        config: the run's configuration; its ``clock`` picks lockstep or realtime.
        prefix: key-expression prefix (see ``twin.protocol.wire``).
        operator_token: if non-empty, maintenance and control commands must carry it.
        demo: accept the ``degrade`` control command (an operator raises a robot's dc to
            show PFDDR at work); refused otherwise.
        agent_wait_s: how long to wait for every agent to join before starting anyway.
        progress: optional callback ``progress(t, duration)`` called about once a simulated second.
        inline: the Acts' callback runs in the thread that delivers them (on one in-memory
            session with inline agents, an Act is in before its frame's put returns).
    """

    def __init__(
        self,
        session: zenoh.Session,
        config: RunConfig,
        *,
        prefix: str | None = None,
        operator_token: str = "",
        agent_wait_s: float = 120.0,
        progress: Callable[[float, float], None] | None = None,
        demo: bool = False,
        inline: bool = False,
    ):
        self.session = session
        self.inline = inline
        self.config = config
        self.keys = Keys(config.run_id, prefix) if prefix else Keys(config.run_id)
        self.world = World(config)
        self.rejects = RejectCounter(log)
        self.operator_token = operator_token
        self.agent_wait_s = agent_wait_s
        self.progress = progress
        self.robot_ids = list(range(1, config.robots + 1))
        self._cond = threading.Condition()
        self._acts: dict[int, Act] = {}  # lockstep: acts for the tick being collected
        self._latest: dict[int, Act] = {}  # realtime: newest act of each robot
        self._waiting_tick = -1
        self._live: set[int] = set()
        self._joined: set[int] = set()  # every robot whose agent was ever live
        self._abandoned: set[int] = set()  # agents whose process ended before they joined
        self._lost_at: dict[int, float] = {}  # when each agent's liveliness last went
        self._frame_bytes: dict[int, bytes] = {}  # this tick's frames, for a lockstep re-send
        self._sent: frozenset[int] = frozenset()  # robots sent the frame of the waiting tick
        self._responsive = {r: True for r in self.robot_ids}  # in the world: acts or holds
        self._announced = dict(self._responsive)  # what the bus was last told of each agent
        self._status = "waiting"
        self._stop = threading.Event()
        self._interrupted = False  # stopped by ``interrupt``: the run does not end on the bus
        self._idle = threading.Event()  # set while run() is not stepping
        self._idle.set()
        self._entities: list[Any] = []
        self._config_queries: queue.Queue = queue.Queue(maxsize=1024)
        self._config_thread: threading.Thread | None = None
        self.demo = demo
        # Run control, set by commands between steps (the stepping thread serves them):
        self._paused = False
        self._pending_reset: int | None = None  # seed of a reset to apply before the next step
        self._rebase = False  # realtime: restart the wall clock from now (resume, speed, reset)
        self._frame_tick = 0  # newest tick whose frames went out: no Act can answer a later one

    # --- zenoh callbacks (decode and queue only; never call zenoh or the world here) ---------

    def _on_act(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        robot = self.keys.robot_id(key)
        try:
            if robot is None or robot not in self._responsive:
                raise WireError(f"no robot {robot} in this run")
            act = decode(Act, sample.payload.to_bytes(), robot=robot)
        except WireError as e:
            self.rejects.reject(key, key, e)
            return
        with self._cond:
            if self.config.clock == "lockstep":
                if act.tick != self._waiting_tick:
                    return  # late or early answer: not part of this step
                self._acts[robot] = act
                # wake the stepping thread once, when the last awaited agent has answered
                if all(r in self._acts or r not in self._live for r in self._sent):
                    self._cond.notify_all()
            else:
                if act.tick > self._frame_tick:
                    return  # answers a frame of the world before a reset
                prev = self._latest.get(robot)
                if prev is None or act.tick >= prev.tick:
                    self._latest[robot] = act

    def _on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        robot = self.keys.robot_id(key)
        if robot is None or robot not in self._responsive:
            # a token for a robot this run has not got must not count as one of its agents
            if sample.kind == zenoh.SampleKind.PUT:
                self.rejects.reject(key, key, WireError(f"no robot {robot} in this run"))
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._live.add(robot)
                self._joined.add(robot)
            else:
                self._live.discard(robot)
                self._lost_at[robot] = time.monotonic()
            self._cond.notify_all()

    # --- helpers -------------------------------------------------------------------------------

    def _run_info(self) -> RunInfo:
        return RunInfo(
            status=self._status,
            tick=self.world.tick,
            t=self.world.t,
            config=self.config.to_dict(),
            version=__version__,
            demo=self.demo,
            recalled=[i + 1 for i, on in enumerate(getattr(self.world, "recall", ())) if on],
        )

    def _publish_run(self) -> None:
        self._pub_run.put(self._run_info().to_msgpack())

    def _event(self, kind: str, robot: int, detail: str) -> None:
        ev = Event(tick=self.world.tick, t=self.world.t, kind=kind, robot=robot, detail=detail)
        self._pub_events.put(ev.to_msgpack())

    def _sync_liveliness(self, held: frozenset[int] = frozenset()) -> None:
        """Apply liveliness changes (from the stepping thread only): each is announced at once;
        robots the lockstep clock is ``held`` for keep their state in the world until the hold
        ends (node_lockstep)."""
        with self._cond:
            live = set(self._live)
        for r in self.robot_ids:
            up = r in live
            if up != self._announced[r]:
                self._announced[r] = up
                self._event("agent_rejoined" if up else "agent_lost", r, "liveliness")
                log.warning("robot %d agent %s", r, "rejoined" if up else "lost")
            if r not in held and up != self._responsive[r]:
                self._responsive[r] = up
                self.world.set_responsive(r, up)

    @property
    def status(self) -> str:
        """``waiting`` (for agents to join), ``running`` or ``ended``."""
        return self._status

    def abandon(self, robot: int, why: str) -> None:
        """Its agent will not come (its process ended during start-up): stop waiting for it."""
        with self._cond:
            if robot in self._joined or robot in self._abandoned:
                return
            self._abandoned.add(robot)
            self._cond.notify_all()
        log.warning("robot %d agent %s before it joined: the run goes on without it", robot, why)

    def never_joined(self) -> list[int]:
        """The robots whose agent has not joined the run once (one that joined and was lost
        later is the run's to handle: its robot holds still until the agent is back)."""
        with self._cond:
            return sorted(set(self.robot_ids) - self._joined)

    def _set_status(self, status: str) -> None:
        if status != self._status:
            self._status = status
            self._publish_run()

    def _publish_frames(self, frames: dict, peers_expected: list[int]) -> None:
        with self._cond:
            self._frame_tick = self.world.tick  # before the frames go: an answer may be quick
        sent = []
        for r, frame in frames.items():
            if not self._responsive[r]:
                continue
            frame.peers_expected = peers_expected
            self._frame_bytes[r] = payload = frame.to_msgpack()
            self._pub_sense[r].put(payload)
            sent.append(r)
        with self._cond:
            # lockstep waits only for those that were sent this tick's frame: an agent that
            # joins mid-tick is served from the next tick on (one that was sent it and came back
            # gets it again, node_lockstep)
            self._sent = frozenset(sent)

    def _after_step(self) -> None:
        tick = self.world.tick
        for ev in self.world.drain_events():
            self._pub_events.put(ev.to_msgpack())
        if tick % TELEMETRY_EVERY == 0:
            self._pub_state.put(self.world.world_state().to_msgpack())
        if tick % RUNINFO_EVERY == 0:
            self._publish_run()
            if self.progress is not None:
                self.progress(self.world.t, self.config.duration)
        self._serve_commands()

    # --- the run -------------------------------------------------------------------------------

    def _declare(self) -> None:
        s, k = self.session, self.keys
        # Commands (frames, run info) must arrive: BLOCK + RELIABLE. Telemetry must never slow the
        # world: a stalled dashboard loses samples (DROP) instead of back-pressuring the tick.
        reliable: PublisherQoS = dict(
            congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
        )
        drop: PublisherQoS = dict(congestion_control=zenoh.CongestionControl.DROP)
        self._pub_sense = {
            r: s.declare_publisher(
                k.sense(r), express=True, encoding=encoding(SenseFrame), **reliable
            )
            for r in self.robot_ids
        }
        self._pub_state = s.declare_publisher(k.world_state, encoding=encoding(WorldState), **drop)
        self._pub_events = s.declare_publisher(k.world_events, encoding=encoding(Event), **drop)
        self._pub_run = s.declare_publisher(k.world_run, encoding=encoding(RunInfo), **reliable)
        self._entities += [
            s.declare_subscriber(
                k.all_robots("act"), subscriber_callback(self._on_act, self.inline)
            ),
            s.liveliness().declare_subscriber(k.alive_robots, self._on_alive, history=True),
        ]
        # the commands first: a client answered on world/config finds them in place
        self._q_maintain = s.declare_queryable(k.cmd_maintain)
        self._q_control = s.declare_queryable(k.cmd_control)
        q_config = s.declare_queryable(k.world_config, self._on_config_query)
        self._entities += [q_config, self._q_maintain, self._q_control]
        self._config_thread = threading.Thread(target=self._serve_config, daemon=True)
        self._config_thread.start()
        self._token = s.liveliness().declare_token(k.alive_world)

    def _reset(self) -> dict:
        """Apply a pending reset: tick 0 again; agents see the tick go back and start afresh."""
        seed, self._pending_reset = self._pending_reset, None
        frames = self.world.reset(seed=seed)
        with self._cond:
            self._latest.clear()  # acts of the old world must not steer the new one
            self._acts = {}
            self._waiting_tick = 0
            self._frame_tick = 0
        self._rebase = True
        # A quiet moment before the new world's first frame: what the agents sent in the old
        # one (peer messages with its later ticks) arrives before any agent starts afresh, and
        # cannot shadow the new world's (an agent keeps the newest tick of each peer).
        self._stop.wait(RESET_QUIET_S)
        self._pub_state.put(self.world.world_state().to_msgpack())
        self._publish_run()
        self._event("run_started", 0, f"reset: {self.config.scenario} seed {seed}")
        return frames

    def _hold(self) -> None:
        """Paused: serve commands and liveliness, and show the world now and then, until resumed."""
        last = 0.0
        while self._paused and self._pending_reset is None and not self._stop.is_set():
            self._sync_liveliness()
            self._serve_commands()
            if time.monotonic() - last >= 1.0:
                last = time.monotonic()
                self._pub_state.put(self.world.world_state().to_msgpack())
                self._publish_run()
            self._stop.wait(0.02)

    def stop(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def interrupt(self) -> None:
        """Stop the run where it is, as an interrupted one: it does not end on the bus (no
        "ended" status, no final results), and ``run`` returns the results so far."""
        self._interrupted = True
        self.stop()

    def run(self) -> dict[str, Any]:
        """Run the experiment to its end; returns the results body.

        A session closed under the running loop (its owner shutting down without waiting for
        :meth:`close`) ends the run there, quietly: the results so far are returned."""
        self._idle.clear()
        try:
            return self._run()
        except zenoh.ZError as e:
            if not (self._stop.is_set() or self.session.is_closed()):
                raise
            log.info("world loop ended at tick %d: its bus was closed (%s)", self.world.tick, e)
            return self.world.results()
        finally:
            self._idle.set()

    def _run(self) -> dict[str, Any]:
        self._declare()
        frames = self.world.reset()
        self._publish_run()
        self._wait_for_agents()
        self._status = "running"
        self._publish_run()
        self._event("run_started", 0, f"{self.config.scenario} seed {self.config.seed}")
        lockstep = self.config.clock == "lockstep"
        with self._cond:
            self._waiting_tick = 0
        peers_expected: list[int] = []
        t_wall0 = time.monotonic()
        while not self.world.done and not self._stop.is_set():
            if self._pending_reset is not None:
                frames, peers_expected = self._reset(), []
            if self._paused:
                self._hold()
                continue  # (the frames of this tick are not sent yet: they go out once)
            if self._rebase:
                t_wall0 = time.monotonic() - self.world.tick * P.DT / self.config.speed
                self._rebase = False
            tick = self.world.tick
            self._publish_frames(frames, peers_expected)
            if lockstep:
                acts = self._collect(tick)
                if self._pending_reset is not None:
                    continue
                peers_expected = sorted(acts) if tick % P.PEER_EVERY == 0 else []
            else:
                delay = t_wall0 + (tick + 1) * P.DT / self.config.speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                self._sync_liveliness()
                with self._cond:
                    acts = {r: a for r, a in self._latest.items() if a.tick >= tick - STALE_TICKS}
            frames = self.world.step(acts)
            self._after_step()
        if self._interrupted:
            return self.world.results()
        self._status = "ended"
        self._publish_run()
        self._event("run_ended", 0, f"t={self.world.t:.2f}")
        result = self.world.results()
        result["rejected_messages"] = self.rejects.snapshot()["total"]
        # on the bus too, so that a recording of the run holds its final metrics
        self.session.put(
            self.keys.world_results,
            RunResults(results=result).to_msgpack(),
            encoding=encoding(RunResults),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        return result

    def close(self) -> None:
        """Stop the run (if any), wait for its loop to leave zenoh alone, then undeclare."""
        self.stop()
        self._idle.wait(timeout=10.0)
        undeclare_all(self._entities)
        if self._config_thread is not None:
            self._config_thread.join(timeout=2.0)
