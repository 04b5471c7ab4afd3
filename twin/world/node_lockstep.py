"""The world node's lockstep waits: for its agents to join, and for every agent's Act of a tick.

A lost agent (its liveliness gone: killed, frozen, or cut off by the network) holds the lockstep
clock for up to ``LOST_HOLD_S``: if it comes back in that time (a partition that healed), it is
sent the tick's frame again and the run goes on exactly as if nothing happened, so results stay
identical to a clean run. Only a loss longer than that makes the world go on without it (its
robot holds still), as for a dead agent. While waiting, the tick's frame is sent again
(``transport.resend_delay``: after 0.1 s, then up to every 0.4 s) to those that have not
answered: a frame or an Act that a broken link swallowed is not waited for forever (agents
answer a frame they already answered with the same Act, robot_agent.node).

A mixin of :class:`twin.world.node.WorldNode`, which holds the session and the state.
"""

from __future__ import annotations

import logging
import time

from twin.protocol.transport import resend_delay
from twin.protocol.wire import Act

log = logging.getLogger("twin.world")

LOST_HOLD_S = 5.0


class LockstepWait:
    """Waiting for agents, in lockstep; mixed into the world node."""

    def _wait_for_agents(self) -> None:
        deadline = time.monotonic() + self.agent_wait_s
        last_note = 0.0
        with self._cond:
            while (len(self._live | self._abandoned) < len(self.robot_ids)
                   and not self._stop.is_set()):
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
        less than ``LOST_HOLD_S`` ago."""
        stall_note = time.monotonic() + 5.0
        delay = resend_delay()
        resend = time.monotonic() + delay
        while True:
            now = time.monotonic()
            with self._cond:
                unanswered = [r for r in self._sent if r not in self._acts]
                waiting = [r for r in unanswered if r in self._live]
                held = frozenset(r for r in unanswered if r not in self._live
                                 and now - self._lost_at.get(r, 0.0) < LOST_HOLD_S)
                done = (not waiting and not held) or self._stop.is_set() \
                    or self._pending_reset is not None
                if done:
                    acts, self._acts = self._acts, {}
                    self._waiting_tick = tick + 1
                else:
                    self._cond.wait(0.05)
                changed = any(self._announced[r] != (r in self._live)
                              or (r not in held and self._responsive[r] != (r in self._live))
                              for r in self.robot_ids)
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
