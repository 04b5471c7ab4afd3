"""The agent process shell: a pure :class:`robot_agent.agent.RobotAgent` wired to zenoh.

The agent learns the run it joined from the world's ``world/config`` queryable, subscribes to its
own SenseFrames and to every robot's Peer messages, publishes only under its own robot's keys, and
declares its liveliness token last (so the world never sends a first frame it could miss).

A world that restarts (a new process) or is reset by an operator starts again from tick 0: the
agent notices its frames' tick going backwards, asks the world for the (possibly new) run
configuration, and starts afresh with a new controller, localiser and PFDDR.

Lockstep determinism: at tick k the agent uses the peer messages of the last peer tick
``pt = ((k-1) // PEER_EVERY) * PEER_EVERY``, frozen once the robots listed in
``SenseFrame.peers_expected`` have all been heard; later arrivals never change that snapshot.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

import zenoh

from robot_agent.agent import RobotAgent
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.transport import (
    PublisherQoS,
    encoding,
    resend_delay,
    subscriber_callback,
    undeclare_all,
)
from twin.protocol.wire import (
    Act,
    AgentState,
    Keys,
    Peer,
    RejectCounter,
    RunInfo,
    SenseFrame,
    WireError,
    decode,
)

log = logging.getLogger("robot_agent")

RESTART_TICKS = 10 * P.PEER_EVERY  # a peer's tick this far back: its world started again
PEER_TICKS_KEPT = 16  # peer ticks whose messages are kept (lockstep needs the last one or two)
PEER_WAIT_S = 5.0  # lockstep: how long to wait for an expected peer message before going on


def fetch_run_info(session: zenoh.Session, keys: Keys, timeout_s: float | None = None) -> RunInfo:
    """Ask the world for the run's configuration; retries until it answers (or ``timeout_s``)."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    note = 0.0
    while True:
        for reply in session.get(keys.world_config, timeout=1.0):
            if reply.ok is None:
                continue
            try:
                return decode(RunInfo, reply.ok.payload.to_bytes())
            except WireError as e:
                log.warning("ignoring invalid world config reply: %s", e)
        now = time.monotonic()
        if deadline is not None and now > deadline:
            raise TimeoutError(f"no world answered on {keys.world_config}")
        if now - note > 5.0:
            log.info("waiting for the world on %s", keys.world_config)
            note = now
        time.sleep(0.2)


class AgentNode:
    """One robot's agent on a zenoh session.

    Args:
        session: an open zenoh session.
        robot_id: this robot (1-based).
        config: the run's configuration (fetched from the world if None).
        prefix: key-expression prefix; ``run_id`` picks the run.
        inline: its subscribers' callbacks run in the thread that delivers the message, and in
            lockstep a frame whose step has all it needs is stepped there and then. On one
            in-memory session (``twin.launch.runner.run_in_process``) that thread is the
            world's own: a tick then takes no thread hand-over (about 0.1 ms each) at all.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: int,
        config: RunConfig | None = None,
        *,
        run_id: str = "default",
        prefix: str | None = None,
        config_timeout_s: float | None = None,
        inline: bool = False,
    ):
        self.session = session
        self.robot_id = robot_id
        run = config.run_id if config is not None else run_id
        self.keys = Keys(run, prefix) if prefix else Keys(run)
        if config is None:
            info = fetch_run_info(session, self.keys, config_timeout_s)
            config = RunConfig.from_dict(info.config)
        self.config = config
        self.agent = RobotAgent(robot_id, config)
        self.rejects = RejectCounter(log)
        self._cond = threading.Condition()
        self._frames: deque[SenseFrame] = deque(maxlen=64)
        self._peers: dict[int, dict[int, Peer]] = {}  # peer tick -> robot -> message
        self._latest_peers: dict[int, Peer] = {}
        self._ended = False
        self._stop = threading.Event()
        self._entities: list = []
        self._last_tick = -1
        self._last_act: bytes | None = None  # the newest Act sent (answered again if asked)
        self._last_peer: tuple[int, bytes] | None = None  # the newest peer message, its tick
        self.restarts = 0  # how often the world restarted or was reset under this agent
        self.inline = inline
        self._step_lock = threading.Lock()  # one step at a time: the thread's or a callback's
        self._frozen: dict[int, Peer] = {}  # lockstep: the peer messages steps use now
        self.steps_inline = 0  # lockstep steps taken in their frame's callback (``inline``)

    # --- zenoh callbacks (decode and queue only) ---------------------------------------------

    def _on_sense(self, sample: zenoh.Sample) -> None:
        try:
            frame = decode(SenseFrame, sample.payload.to_bytes(), robot=self.robot_id)
        except WireError as e:
            self.rejects.reject(str(sample.key_expr), "world", e)
            return
        with self._cond:
            now = self.inline and self._steps_now(frame)
            if not now:
                self._frames.append(frame)
                self._cond.notify_all()
        if now:
            if self._step_lock.acquire(blocking=False):
                try:
                    self._lockstep_step(frame)
                    self.steps_inline += 1
                finally:
                    self._step_lock.release()
                return
            with self._cond:  # its thread is in a step: the frame waits its turn there
                self._frames.append(frame)
                self._cond.notify_all()

    def _steps_now(self, frame: SenseFrame) -> bool:
        """Inline lockstep (under ``_cond``): may ``frame`` be stepped in its callback? Only the
        next frame of the same world, none queued before it, and every peer message its step
        needs already in (the snapshot would not wait); anything else goes to the thread."""
        if self.config.clock != "lockstep" or self._frames or frame.tick <= self._last_tick:
            return False
        if frame.tick == 0 or not frame.peers_expected:
            return True
        got = self._peers.get(((frame.tick - 1) // P.PEER_EVERY) * P.PEER_EVERY, {})
        return all(r in got for r in frame.peers_expected if r != self.robot_id)

    def _on_peer(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        sender = self.keys.robot_id(key)
        if sender is None or sender == self.robot_id:
            return
        try:
            peer = decode(Peer, sample.payload.to_bytes(), robot=sender)
        except WireError as e:
            self.rejects.reject(key, key, e)
            return
        with self._cond:
            self._peers.setdefault(peer.tick, {})[sender] = peer
            while len(self._peers) > PEER_TICKS_KEPT:
                # realtime never takes snapshots, which prune them in lockstep; bounded either way
                del self._peers[min(self._peers)]
            prev = self._latest_peers.get(sender)
            # newer wins; a tick far behind is a restarted or reset world, not a late message
            if prev is None or peer.tick >= prev.tick or prev.tick - peer.tick > RESTART_TICKS:
                self._latest_peers[sender] = peer
            self._cond.notify_all()

    def _on_run(self, sample: zenoh.Sample) -> None:
        try:
            info = decode(RunInfo, sample.payload.to_bytes())
        except WireError as e:
            self.rejects.reject(str(sample.key_expr), "world", e)
            return
        if info.status == "ended":
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    # --- run -------------------------------------------------------------------------------

    def _declare(self) -> None:
        s, k, r = self.session, self.keys, self.robot_id
        # Acts and peer messages are commands (BLOCK + RELIABLE); the state is telemetry (DROP).
        block: PublisherQoS = dict(
            congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
        )
        self._pub_act = s.declare_publisher(k.act(r), encoding=encoding(Act), express=True, **block)
        self._pub_peer = s.declare_publisher(
            k.peer(r), encoding=encoding(Peer), express=True, **block
        )
        self._pub_state = s.declare_publisher(
            k.state(r),
            encoding=encoding(AgentState),
            congestion_control=zenoh.CongestionControl.DROP,
        )
        inline = self.inline
        self._entities += [
            s.declare_subscriber(k.sense(r), subscriber_callback(self._on_sense, inline)),
            s.declare_subscriber(k.all_robots("peer"), subscriber_callback(self._on_peer, inline)),
            s.declare_subscriber(k.world_run, subscriber_callback(self._on_run, inline)),
        ]
        self._token = s.liveliness().declare_token(k.alive_robot(r))

    def _publish(self, out) -> None:
        peer = out.peer.to_msgpack() if out.peer is not None else None
        if peer is not None:
            self._pub_peer.put(peer)
            self._last_peer = (out.peer.tick, peer)
        if out.state is not None:
            self._pub_state.put(out.state.to_msgpack())
        self._last_act = act = out.act.to_msgpack()
        self._pub_act.put(act)

    def _answer_again(self, frame: SenseFrame) -> bool:
        """Lockstep: a frame this agent already answered (the world sent it again: the Act, or
        the frame, may have been lost to a broken link) gets the same Act again, and its peer
        message; the agent does not step twice."""
        if frame.tick != self._last_tick or self._last_act is None:
            return False
        if self._last_peer is not None and self._last_peer[0] == frame.tick:
            self._pub_peer.put(self._last_peer[1])
        self._pub_act.put(self._last_act)
        return True

    def _next_frame(self) -> SenseFrame | None:
        delay = resend_delay()
        while True:
            with self._cond:
                if self._frames or self._ended or self._stop.is_set():
                    return self._frames.popleft() if self._frames else None
                again = None if self._cond.wait(delay) else self._last_peer
            if again is not None:
                # the world waits for someone: perhaps for a peer who waits for our message,
                # lost on a lossy link (nobody else would send it again). Sent with ``_cond``
                # released: an inline peer's callback takes its own, and may be sending to us
                self._resend_peer(again)
                delay = resend_delay(delay)

    def _resend_peer(self, again: tuple[int, bytes]) -> None:
        """Send our last peer message again, unless a step has been taken since it was read or
        is being taken: an inline step (in a frame's delivery, another thread) publishes a newer
        one, and this copy, sent after it, would take the peer channel back in time."""
        if not self._step_lock.acquire(blocking=False):
            return
        try:
            if self._last_peer is again:
                self._pub_peer.put(again[1])
        finally:
            self._step_lock.release()

    def _peer_snapshot(self, frame: SenseFrame, frozen: dict[int, Peer]) -> dict[int, Peer]:
        """The peer messages this tick may use (lockstep): those of the last peer tick."""
        if frame.tick == 0:
            return {}
        pt = ((frame.tick - 1) // P.PEER_EVERY) * P.PEER_EVERY
        if not frame.peers_expected:
            return frozen
        expected = [r for r in frame.peers_expected if r != self.robot_id]
        deadline = time.monotonic() + PEER_WAIT_S
        delay = resend_delay()
        again = time.monotonic() + delay
        while True:
            resend = None
            with self._cond:
                got = self._peers.get(pt, {})
                missing = [r for r in expected if r not in got]
                now = time.monotonic()
                if not missing or self._ended or self._stop.is_set() or now > deadline:
                    if missing and now > deadline:
                        log.warning("tick %d: peers %s never came; going on", frame.tick, missing)
                    snap = {r: got[r] for r in expected if r in got}
                    for old in [t for t in self._peers if t < pt]:
                        del self._peers[old]
                    break
                if now > again and self._last_peer is not None and self._last_peer[0] == pt:
                    # they wait for ours as we wait for theirs: after a broken link, send it
                    # again (with ``_cond`` released, as in ``_next_frame``)
                    resend = self._last_peer[1]
                    delay = resend_delay(delay)
                    again = now + delay
                else:
                    self._cond.wait(0.05)
            if resend is not None:
                self._pub_peer.put(resend)
        return snap

    def run(self) -> None:
        """Serve the run until the world says it ended (or :meth:`stop`)."""
        self._declare()
        if self.config.clock == "lockstep":
            self._run_lockstep()
        else:
            self._run_realtime()

    def _new_world(self, frame: SenseFrame) -> bool:
        """True (after starting afresh) if ``frame`` comes from a restarted or reset world."""
        if frame.tick > self._last_tick:
            self._last_tick = frame.tick
            return False
        log.warning(
            "robot %d: the world restarted (tick %d after %d); starting afresh",
            self.robot_id,
            frame.tick,
            self._last_tick,
        )
        try:
            info = fetch_run_info(self.session, self.keys, timeout_s=5.0)
            self.config = RunConfig.from_dict(info.config)
        except Exception as e:  # keep the old config rather than stop working
            log.warning("robot %d: could not fetch the new run config (%s)", self.robot_id, e)
        self.agent = RobotAgent(self.robot_id, self.config)
        self._last_act = self._last_peer = None
        with self._cond:
            # peer messages of the old world's later ticks would shadow the new world's
            for t in [t for t in self._peers if t > frame.tick]:
                del self._peers[t]
            self._latest_peers = {
                r: p for r, p in self._latest_peers.items() if p.tick <= frame.tick
            }
        self._last_tick = frame.tick
        self.restarts += 1
        return True

    def _run_lockstep(self) -> None:
        while not self._stop.is_set():
            frame = self._next_frame()
            if frame is None:
                if self._ended:
                    return
                continue
            with self._step_lock:
                self._lockstep_step(frame)

    def _lockstep_step(self, frame: SenseFrame) -> None:
        if self._answer_again(frame):
            return
        if self._new_world(frame):
            self._frozen = {}
        if frame.peers_expected or frame.tick == 0:
            self._frozen = self._peer_snapshot(frame, self._frozen)
        self._publish(self.agent.step(frame, self._frozen))

    def _run_realtime(self) -> None:
        # Act on each newest frame as it arrives: the world's clock (its speed, a pause) sets the
        # pace, and a frame that waited behind a newer one is stale and skipped.
        while not self._stop.is_set():
            with self._cond:
                while not self._frames and not self._ended and not self._stop.is_set():
                    self._cond.wait(0.5)
                if self._ended:
                    return
                frame = self._frames[-1] if self._frames else None
                self._frames.clear()
                peers = dict(self._latest_peers)
            if frame is None:
                continue
            self._new_world(frame)
            self._publish(self.agent.step(frame, peers))

    def stop(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def close(self) -> None:
        self.stop()
        undeclare_all(self._entities)
        try:
            self._token.undeclare()
        except Exception:
            pass
