"""The world node's lockstep waits: for its agents to join, and for every agent's Act of a tick.

A lost agent (its liveliness gone: killed, frozen, or cut off by the network) holds the lockstep
clock for up to ``LOST_HOLD_S``: if it comes back in that time (a partition that healed), it is
sent the tick's frame again and the run goes on exactly as if nothing happened, so results stay
identical to a clean run. Only a loss longer than that makes the world go on without it (its
robot holds still), as for a dead agent. While waiting, the tick's frame is sent again
(``transport.resend_delay``: after 0.1 s, then up to every 0.4 s) to those that have not
answered: a frame or an Act that a broken link swallowed is not waited for forever (agents
answer a frame they already answered with the same Act, robot_agent.node).

A mixin of :class:`twin.world.node.WorldNode`, which holds the session and the state (what of
it this mixin uses is declared in the class).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING

from twin.protocol.transport import resend_delay
from twin.protocol.wire import Act

if TYPE_CHECKING:
    import threading

    import zenoh

log = logging.getLogger("twin.world")

LOST_HOLD_S = 5.0


class LockstepWait:
    """Waiting for agents, in lockstep; mixed into the world node."""

    # the world node's state (set in its __init__ and _declare)
    robot_ids: list[int]
    agent_wait_s: float
    _cond: threading.Condition  # guards what the zenoh callbacks and the stepping thread share
    _live: set[int]  # robots whose agent's liveliness token is up
    _abandoned: set[int]  # agents whose process ended before they joined
    _lost_at: dict[int, float]  # when each agent's liveliness last went
    _acts: dict[int, Act]  # acts for the tick being collected
    _waiting_tick: int
    _sent: frozenset[int]  # robots sent the frame of the waiting tick
    _frame_bytes: dict[int, bytes]  # this tick's frames, for a re-send
    _pub_sense: dict[int, zenoh.Publisher]
    _responsive: dict[int, bool]  # in the world: acts or holds
    _announced: dict[int, bool]  # what the bus was last told of each agent
    _stop: threading.Event
    _pending_reset: int | None

    if TYPE_CHECKING:

        def _sync_liveliness(self, held: frozenset[int] = frozenset()) -> None: ...  # the node's

        def _serve_commands(self) -> None: ...  # node_commands'

    def _wait_for_agents(self) -> None:
        deadline = time.monotonic() + self.agent_wait_s
        last_note = 0.0
        with self._cond:
            while (
                len(self._live | self._abandoned) < len(self.robot_ids) and not self._stop.is_set()
            ):
                now = time.monotonic()
                if now >= deadline:
                    break
                if now - last_note > 5.0:
                    log.info("waiting for agents: %d of %d", len(self._live), len(self.robot_ids))
                    last_note = now
                self._cond.wait(0.05)
        missing = sorted(set(self.robot_ids) - self._live)
        if missing:
            log.warning("starting without agents %s", missing)
        self._sync_liveliness()

    def _collect(self, tick: int) -> dict[int, Act]:
        """Lockstep: wait for tick's Act from every live agent, and from every agent lost
        less than ``LOST_HOLD_S`` ago (whose robot keeps its state in the world meanwhile)."""
        stall_note = time.monotonic() + 5.0
        delay = resend_delay()
        resend = time.monotonic() + delay
        while True:
            now = time.monotonic()
            with self._cond:
                unanswered = [r for r in self._sent if r not in self._acts]
                waiting = [r for r in unanswered if r in self._live]
                # held: lost less than LOST_HOLD_S ago, whether or not it answered this tick
                # (a lease that ran out just after its Act came): its robot keeps its state in
                # the world, and the next tick waits for it as for one that did not answer
                held = frozenset(
                    r
                    for r in self._sent
                    if r not in self._live and now - self._lost_at.get(r, 0.0) < LOST_HOLD_S
                )
                done = (
                    (not waiting and held.isdisjoint(unanswered))
                    or self._stop.is_set()
                    or self._pending_reset is not None
                )
                if done:
                    acts, self._acts = self._acts, {}
                    self._waiting_tick = tick + 1
                else:
                    self._cond.wait(0.05)
                changed = any(
                    self._announced[r] != (r in self._live)
                    or (r not in held and self._responsive[r] != (r in self._live))
                    for r in self.robot_ids
                )
            if changed:  # (a hold that ran out: its robot holds still from this step on)
                self._sync_liveliness(held)
            if done:
                return acts
            if now >= resend:
                for r in waiting:  # (a held one is sent it again once it is back)
                    self._pub_sense[r].put(self._frame_bytes[r])
                delay = resend_delay(delay)
                resend = now + delay
            self._serve_commands()
            if now > stall_note:
                log.warning("tick %d: still waiting for robots %s", tick, waiting or sorted(held))
                stall_note = now + 5.0
