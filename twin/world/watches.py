"""The world's watches: breaks of the comm chain, and the deadlock and stall watches fed each step
(:mod:`twin.world.stalls`), robots stranded among dead ones.

A mixin of :class:`twin.world.world.World`, which holds the state (declared in
:class:`twin.world.host.WorldHost`).
"""

from __future__ import annotations

from twin.protocol import equations
from twin.protocol import params as P
from twin.world.degradation import (
    MOTOR_LEFT,
    MOTOR_RIGHT,
    SENSOR,
)
from twin.world.host import WorldHost
from twin.world.metrics import chain_connected
from twin.world.stalls import IMMOBILE, TRAVELLING, WAIT_OPERATOR

#: Stands in the corridor for a person less than this apart are one ``stranded`` episode.
STRANDED_GAP_S = 5.0
_STRANDED_GAP_TICKS = round(STRANDED_GAP_S / P.DT)
_speed_factor = equations.wheel_speed_factor


class Watches(WorldHost):
    """Chain breaks and stalls, watched each step; mixed into the world."""

    def _chain_state(self) -> list[bool]:
        """Ground-truth comm chain to the beacon per robot, on noiseless sensing ranges."""
        dcs, alive, resp = self.degradation.dc, self.alive, self.responsive
        ranges = [
            equations.sensing_range(dcs[i][SENSOR]) if alive[i] and resp[i] else -1.0
            for i in range(self.n)
        ]
        return chain_connected(self._x, self._y, ranges)

    def _count_chain_breaks(self) -> None:
        """A break: connected at the last peer tick, not now, and still emitting (the dead and
        unresponsive leave the chain without breaking it)."""
        new, old, alive, resp = self._chain_state(), self._chain, self.alive, self.responsive
        breaks = self.metrics.chain_breaks
        for i in range(self.n):
            if old[i] and not new[i] and alive[i] and resp[i]:
                breaks[i] += 1
        self._chain = new

    def _watch_stalls(self) -> None:
        """Feed the deadlock watches (twin.world.stalls): robots that want to move, localised or
        not, and those whose wheels can no longer move them."""
        moving, lost, stuck, queue = {}, {}, {}, self.maintenance.queue
        dcs, payload = self.degradation.dc, self.payload
        for i in range(self.n):
            state = self._state[i]
            if state == WAIT_OPERATOR and self.alive[i] and self._x[i] > 0.0:
                # one episode until it has moved on for STRANDED_GAP_S: a barrier judged on
                # jittering estimates of the bodies in it comes and goes from one message to
                # the next
                self.stranded += self.tick - self._stranded_tick[i] > _STRANDED_GAP_TICKS
                self._stranded_tick[i] = self.tick
                self.stranded_ticks += P.PEER_EVERY
            if not self.alive[i] or self._charging[i] or queue[i] or self._waiting[i]:
                continue
            wants = state in TRAVELLING or state == IMMOBILE
            if state == "lost" or (wants and not self._localised[i]):
                lost[i] = (self._x[i], self._y[i])
            elif wants:
                dc, load = dcs[i], payload[i]
                if (
                    min(_speed_factor(dc[MOTOR_LEFT], load), _speed_factor(dc[MOTOR_RIGHT], load))
                    < P.IMMOBILE_SHARE
                ):
                    stuck[i] = (self._x[i], self._y[i])
                else:
                    moving[i] = (self._x[i], self._y[i])
        self.deadlocks.observe(self.t, moving)
        self.unlocalised_stalls.observe(self.t, lost)
        self.immobile_stalls.observe(self.t, stuck)
