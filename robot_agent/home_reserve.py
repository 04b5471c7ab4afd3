"""Whether a robot coming home can still reach its slot, judged on its own measured draw.

The paper's 30 % rule sends a robot home with a fixed reserve. A loaded robot with degraded
motors, flagged at the deepest face, needs about all of it for the corridor alone (Table I: at
dc 0.3 its wheels draw 1.78 times, and loaded they deliver 0.88 of the speed they are asked
for), and the zone's route to the farthest slot takes the rest: traced, such a robot entered the
zone with 11 % and died 0.4 m short of its slot (docs/model.md, section 6). The paper does not
say where in the zone a robot charges ("return to the charging and maintenance area"; charging
works anywhere in it). So a robot whose own draw on the way home says its slot is out of reach
stops at the nearest place in the zone's aisle, charges there, and then goes on to its slot
(or back to work); the others wait at the mouth while it stands in the aisle, as they do for
one on its way through.

The test is the robot's measurement, never the world's truth: the energy its wheels drew on the
way home (its power sensor) over the distance its encoders travelled, times the zone route's
length, times ``ZONE_ROUTE_MARGIN``. An ideal robot, which comes home with a fifth or more of
its charge, never uses it (tested: the ideal runs' results are unchanged), so the calibration
stands. Pure: no transport.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from twin.protocol import params as P

#: The zone's route costs more per metre than the trip home that measured the draw: it turns on
#: the spot two or three times, crawls up to its waypoints, and the wheels keep degrading (a
#: degraded loaded wheel's speed falls with dc, so its draw per metre rises faster than its
#: draw per second). Twice the measured rate covers the traced robot's zone route (0.105 P0 a
#: metre against 0.07 measured on its corridor) with room to spare.
ZONE_ROUTE_MARGIN = 2.0
#: Below this distance home the trip has measured too little to judge by: no short stop.
MIN_METERED_M = 0.5


class ReturnMeter:
    """The energy the wheels drew and the distance they travelled since the robot set off home."""

    def __init__(self) -> None:
        self.energy = 0.0  # P0
        self.metres = 0.0

    def reset(self) -> None:
        self.energy = self.metres = 0.0

    def add(self, power: Sequence[float], wheel_mps: Sequence[float]) -> None:
        """One control step of the frame's measured wheel draws and encoder speeds."""
        self.energy += (power[0] + power[1]) * P.DT
        self.metres += abs(wheel_mps[0] + wheel_mps[1]) * (0.5 * P.DT)

    def per_metre(self) -> float | None:
        """Measured P0 per metre on the way home; None before ``MIN_METERED_M``."""
        return self.energy / self.metres if self.metres >= MIN_METERED_M else None

    def out_of_reach(self, battery: float, route: Sequence[tuple[float, float]]) -> bool:
        """Would ``route`` (from where the robot stands) cost more than ``battery``, at the
        measured rate times ``ZONE_ROUTE_MARGIN``?"""
        rate = self.per_metre()
        if rate is None:
            return False
        length = sum(math.dist(a, b) for a, b in zip(route, route[1:], strict=False))
        return battery < ZONE_ROUTE_MARGIN * rate * length
