"""The site map: corridor, soil rows, charging/maintenance zone, beacon and parking slots.

This is what the site's designers know before the first robot moves (the paper's "known
reference point at the tunnel entrance", the demarcated zone, the corridor axis). World and
agents both use it; it holds no state of the run (where the soil face is now is ground truth and
lives in ``twin.world``).

Frame: x along the tunnel axis, 0 at the tunnel mouth, positive into the tunnel; y across it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from twin.protocol import params as P

SLOTS_PER_COLUMN = 5
SLOT_SPACING = 0.4
#: Beyond this many robots the slots make one long column across the zone. A slot behind
#: another has no way out: the agents' route runs straight from the slot to the aisle in front
#: of the slots (robot_agent.controller), and 0.4 m apart two parked robots leave a 0.19 m gap,
#: too narrow for a 0.21 m robot; in columns a swarm of 10 deadlocks in its zone.
_PAPER_SLOTS = SLOTS_PER_COLUMN


@dataclass(frozen=True)
class Layout:
    """Dimensions of one site. Build with :func:`layout`."""

    corridor_width: float
    x_soil: float  # soil starts here: the excavation zone start
    x_end: float  # far end wall of the corridor
    n_rows: int  # soil rows across the corridor
    n_cols: int  # soil blocks along each row
    zone_x_min: float  # zone spans [zone_x_min, 0] x [-zone_half_width, zone_half_width]
    zone_half_width: float
    n_robots: int

    @property
    def half_width(self) -> float:
        return self.corridor_width / 2.0

    def row_y(self, row: int) -> tuple[float, float]:
        """(y_min, y_max) of soil row ``row``."""
        y0 = -self.half_width + row * P.BLOCK_SIZE
        return y0, y0 + P.BLOCK_SIZE

    def row_centre(self, row: int) -> float:
        y0, y1 = self.row_y(row)
        return 0.5 * (y0 + y1)

    def home_slot(self, robot: int) -> tuple[float, float]:
        """Parking and charging slot of robot ``robot`` (1-based) inside the zone."""
        if 1 <= robot <= self.n_robots:
            return self._slots[robot - 1]
        return _slots(self.n_robots, robot)[robot - 1]

    @functools.cached_property
    def _slots(self) -> tuple[tuple[float, float], ...]:
        # the agents ask for slots every step (their routes keep out of every other slot): a
        # 50-robot zone's column is sorted once, not at each call
        return _slots(self.n_robots, self.n_robots)

    def in_zone(self, x: float, y: float) -> bool:
        return self.zone_x_min <= x <= 0.0 and abs(y) <= self.zone_half_width

    def in_corridor(self, x: float, y: float) -> bool:
        return 0.0 <= x <= self.x_end and abs(y) <= self.half_width

    def in_excavation_zone(self, x: float) -> bool:
        return x >= P.EXCAVATION_ZONE_START

    def walls(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """Wall segments: the zone's boundary (open at the corridor mouth) and the corridor's."""
        h, zx, zy, xe = self.half_width, self.zone_x_min, self.zone_half_width, self.x_end
        return [
            ((zx, -zy), (0.0, -zy)),  # zone, right side
            ((zx, zy), (0.0, zy)),  # zone, left side
            ((zx, -zy), (zx, zy)),  # zone, back
            ((0.0, -zy), (0.0, -h)),  # zone front, right of the mouth
            ((0.0, h), (0.0, zy)),  # zone front, left of the mouth
            ((0.0, -h), (xe, -h)),  # corridor, right wall
            ((0.0, h), (xe, h)),  # corridor, left wall
            ((xe, -h), (xe, h)),  # corridor end
        ]


def _slots(n: int, count: int) -> tuple[tuple[float, float], ...]:
    """The home slots of robots 1..``count`` on the site of ``n`` robots."""
    if n > _PAPER_SLOTS:
        # One column centred on the corridor axis, robot 1 nearest the mouth and the others
        # alternately either side: the agents let the lower id leave first on a tie, so the
        # first to go has the shortest way out of a long zone.
        ys = sorted(
            ((j - (n - 1) / 2.0) * SLOT_SPACING for j in range(n)),
            key=lambda y: (round(abs(y), 9), y),
        )
        return tuple((-0.4, ys[k]) for k in range(count))
    out = []
    for k in range(count):
        col, row = divmod(k, SLOTS_PER_COLUMN)
        out.append((-0.4 - SLOT_SPACING * col, (row - (SLOTS_PER_COLUMN - 1) / 2.0) * SLOT_SPACING))
    return tuple(out)


def soil_columns(soil_length_m: float) -> int:
    """Blocks along each row for ``soil_length_m`` metres of soil."""
    return max(1, int(round(soil_length_m / P.BLOCK_SIZE)))


def dug_columns(tunnel_dug_m: float) -> int:
    """Whole blocks of each row already dug for a tunnel found ``tunnel_dug_m`` long."""
    return int(tunnel_dug_m / P.BLOCK_SIZE + 1e-9)


def layout(
    n_robots: int = P.N_ROBOTS,
    corridor_width: float = P.CORRIDOR_WIDTH,
    soil_length: float = P.SOIL_LENGTH,
) -> Layout:
    """The site for ``n_robots`` robots: beyond five the zone grows sideways to give every robot
    a slot with its own way out (one column of slots, 0.4 m apart)."""
    n_rows = max(1, int(round(corridor_width / P.BLOCK_SIZE)))
    n_cols = soil_columns(soil_length)
    columns = 1 if n_robots > _PAPER_SLOTS else math.ceil(n_robots / SLOTS_PER_COLUMN)
    zone_depth = max(P.ZONE_DEPTH, 0.4 + SLOT_SPACING * columns)
    # The outermost slot stays 0.2 m inside the side walls, as the paper site's does (0.8 of 1).
    slots_half = SLOT_SPACING * (n_robots - 1) / 2.0 + 0.2 if n_robots > _PAPER_SLOTS else 0.0
    zone_half_width = max(P.ZONE_WIDTH / 2.0, corridor_width / 2.0 + 0.2, slots_half)
    return Layout(
        corridor_width=n_rows * P.BLOCK_SIZE,
        x_soil=P.EXCAVATION_ZONE_START,
        x_end=P.EXCAVATION_ZONE_START + n_cols * P.BLOCK_SIZE,
        n_rows=n_rows,
        n_cols=n_cols,
        zone_x_min=-zone_depth,
        zone_half_width=zone_half_width,
        n_robots=n_robots,
    )
