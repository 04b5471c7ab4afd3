"""Running totals of one run and the results body built from them.

"We assess tunneling performance simply by the amount of material excavated and the power
expended in doing so" (blocks, power as % of one battery), plus what the paper's figures report:
robots depleted ("the total number of robots that deplete their entire power supply"), and the
dc at each detection ("the values of each type of degradation severity coefficient at the moment
our PFDDR system detects a fault").

Everything here is plain Python numbers so the results are JSON as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import twin
from twin.protocol import params as P
from twin.protocol.config import RunConfig


class Metrics:
    """Counters the world updates in place (lists indexed by robot index 0..n-1)."""

    def __init__(self, n: int):
        self.n = n
        self.blocks = [0] * n
        self.energy = [0.0] * n  # P0 drawn (battery fractions)
        self.maintenance_visits = [0] * n
        self.recharges = [0] * n
        self.time_unlocalised = [0] * n  # in ticks; converted to seconds by the results
        self.depleted = [False] * n
        self.detections: list[dict[str, Any]] = []
        self.mass_deposited = 0.0
        # Beyond the paper (scaling): how often a robot loses its fix, or its comm chain to the
        # beacon breaks, and when each detection was repaired.
        self.localisation_losses = [0] * n
        self.chain_breaks = [0] * n
        self._unrepaired: dict[tuple[int, str], list[dict[str, Any]]] = {}

    @property
    def blocks_excavated(self) -> int:
        return sum(self.blocks)

    @property
    def robots_depleted(self) -> int:
        return sum(self.depleted)

    @property
    def power_consumed_pct(self) -> float:
        return 100.0 * sum(self.energy)

    def detection(self, robot: int, subsystem: str, t: float, dc: float) -> dict[str, Any]:
        """Record that ``robot`` newly flagged ``subsystem`` at ``t``, its true dc then ``dc``."""
        rec = {
            "robot": robot,
            "subsystem": subsystem,
            "t": round(t, 6),
            "dc": round(dc, 12),
            "false_alarm": dc < P.FALSE_ALARM_DC,
            "repaired_t": None,  # set by :meth:`repaired`; time to repair = repaired_t - t
        }
        self.detections.append(rec)
        self._unrepaired.setdefault((robot, subsystem), []).append(rec)
        return rec

    def repaired(self, robot: int, subsystem: str, t: float) -> None:
        """Maintenance of ``subsystem`` on ``robot`` completed at ``t``: every detection of it
        not yet repaired is repaired now."""
        for rec in self._unrepaired.pop((robot, subsystem), ()):
            rec["repaired_t"] = round(t, 6)

    def running(self, tunnel_depth_m: float) -> dict[str, Any]:
        """Totals so far, for ``WorldState.metrics``."""
        return {
            "blocks_excavated": self.blocks_excavated,
            "power_consumed_pct": self.power_consumed_pct,
            "robots_depleted": self.robots_depleted,
            "detections": len(self.detections),
            "tunnel_depth_m": tunnel_depth_m,
            "mass_deposited": self.mass_deposited,
        }

    def results(
        self,
        config: RunConfig,
        seed: int,
        ticks: int,
        final_dc: list[dict[str, float]],
        tunnel_depth_m: float,
    ) -> dict[str, Any]:
        """The results body of a run (see the README's results section)."""
        robots = []
        for i in range(self.n):
            robots.append(
                {
                    "id": i + 1,
                    "blocks": self.blocks[i],
                    "energy_pct": 100.0 * self.energy[i],
                    "maintenance_visits": self.maintenance_visits[i],
                    "depleted": self.depleted[i],
                    "final_dc": {k: float(v) for k, v in final_dc[i].items()},
                    "time_unlocalised_s": round(self.time_unlocalised[i] * P.DT, 9),
                    "recharges": self.recharges[i],
                    "localisation_losses": self.localisation_losses[i],
                    "chain_breaks": self.chain_breaks[i],
                }
            )
        return {
            "version": twin.__version__,
            "config": config.to_dict(),
            "seed": int(seed),
            "sim_time_s": round(ticks * P.DT, 9),
            "ticks": int(ticks),
            "blocks_excavated": self.blocks_excavated,
            "power_consumed_pct": self.power_consumed_pct,
            "robots_depleted": self.robots_depleted,
            "detections": [dict(d) for d in self.detections],
            "robots": robots,
            "tunnel_depth_m": float(tunnel_depth_m),
            "mass_deposited": float(self.mass_deposited),
            "localisation_losses": sum(self.localisation_losses),
            "comm_chain_breaks": sum(self.chain_breaks),
        }


def chain_connected(
    xs: Sequence[float], ys: Sequence[float], ranges: Sequence[float]
) -> list[bool]:
    """Which robots have a comm chain beacon -> ... -> robot in the world's sensing model.

    Two nodes are linked when each is within the other's ultrasonic range (the world hears an
    emitter within *its* range, so a link both ways needs the distance below both ranges); the
    beacon emits at ``D_MAX``. ``ranges[i] < 0``: robot ``i`` emits nothing (dead, unresponsive)
    and is no node. Breadth-first from the beacon, pure Python: it runs at peer ticks only.
    """
    n = len(xs)
    bx, by = P.BEACON_XY
    connected = [False] * n
    frontier = []
    for i in range(n):
        r = min(ranges[i], P.D_MAX)
        dx, dy = xs[i] - bx, ys[i] - by
        if r > 0.0 and dx * dx + dy * dy < r * r:
            connected[i] = True
            frontier.append(i)
    while frontier:
        j = frontier.pop()
        xj, yj, rj = xs[j], ys[j], ranges[j]
        for i in range(n):
            if connected[i]:
                continue
            r = min(rj, ranges[i])
            dx, dy = xs[i] - xj, ys[i] - yj
            if r > 0.0 and dx * dx + dy * dy < r * r:
                connected[i] = True
                frontier.append(i)
    return connected
