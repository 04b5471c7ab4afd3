"""Routes through the zone and its mouth around robots that block the usual ones.

The controller's zone routes are fixed lines (an aisle in front of the home slots, straight out
of the mouth): enough while every robot moves. A robot that dies in the aisle or the mouth stays
there for the rest of the run, a fixed obstacle, and the fixed lines then run through it. This
module plans the way around it on the site map the agents hold (``twin.protocol.site``) and the
positions the robots share, so "dead robots [are] obstacles the others pass where there is room"
(issue 11) in the zone as in the corridor.

A grid search (8-connected A* on ``CELL_M`` cells) over the zone and the corridor's first metres,
then string-pulled into a few waypoints. Pure: no transport, no ground truth.
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections import deque
from collections.abc import Callable, Sequence

from twin.protocol import params as P
from twin.protocol.site import Layout

CELL_M = 0.05
#: A route keeps this far from walls (a body plus a little for the estimate's error) ...
WALL_CLEAR_M = P.ROBOT_RADIUS + 0.015
#: ... and from other robots' centres (two bodies plus room for the estimate's error; less
#: beside a robot parked at its slot, which the zone's aisle passes 0.25 m from).
BODY_CLEAR_M = 2.0 * P.ROBOT_RADIUS + 0.045  # > the avoidance's stop gap in the zone (0.03)
PARKED_CLEAR_M = 2.0 * P.ROBOT_RADIUS + 0.005
#: The planned region runs from the zone's back wall to this far into the corridor.
CORRIDOR_REACH_M = 3.0
WRONG_SIDE_COST = 3.0
_SQRT2 = math.sqrt(2.0)


def _walls_free(lay: Layout, x: float, y: float) -> bool:
    c = WALL_CLEAR_M
    if x < 0.0 + c and x > 0.0 - c:  # at the zone's front wall: only through the mouth
        if abs(y) > lay.half_width - c:
            return False
    if x <= 0.0:
        if x < lay.zone_x_min + c or abs(y) > lay.zone_half_width - c:
            return False
    elif abs(y) > lay.half_width - c or x > CORRIDOR_REACH_M:
        return False
    return True


def _wrong_side(x: float, y: float, side: float) -> bool:
    return x > 0.5 * CELL_M and y * side < -CELL_M


def _line_free(
    free: Callable[[float, float], bool],
    a: tuple[float, float],
    b: tuple[float, float],
    side: float = 0.0,
) -> bool:
    """Clear all along (``free`` of each point: a :class:`Grid`'s ``point_free``), and (a
    shortcut of the grid's path) on ``side`` of the axis in the corridor unless an end is
    already off it."""
    keep_side = side != 0.0 and not (_wrong_side(*a, side) or _wrong_side(*b, side))
    n = max(1, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.4 * CELL_M)))
    for k in range(n + 1):
        t = k / n
        x, y = a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t
        if not free(x, y) or (keep_side and _wrong_side(x, y, side)):
            return False
    return True


#: A*'s moves (di, dj, cost in cells): the four neighbours, then the diagonals (the order breaks
#: ties between equal paths, so it is part of the route a robot takes)
_STEPS = (
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, _SQRT2),
    (1, -1, _SQRT2),
    (-1, 1, _SQRT2),
    (-1, -1, _SQRT2),
)


def _a_star(
    starts: list[tuple[int, int]],
    goal_cell: tuple[int, int],
    start: tuple[float, float],
    centre,
    is_free,
    nx: int,
    ny: int,
    side: float,
) -> list[tuple[int, int]] | None:
    """8-connected A* on the grid from ``starts`` (each at its distance from ``start``) to
    ``goal_cell``, no corner cutting, the wrong side of the corridor dearer; its cells."""
    gi, gj = goal_cell

    def h(c) -> float:
        dx, dy = abs(c[0] - gi), abs(c[1] - gj)
        return (dx + dy) + (_SQRT2 - 2.0) * min(dx, dy)

    came: dict[tuple[int, int], tuple[int, int] | None] = {}
    cost: dict[tuple[int, int], float] = {}
    heap: list[tuple[float, float, tuple[int, int]]] = []
    for c in starts:
        g0 = math.hypot(*(a - b for a, b in zip(centre(*c), start, strict=True))) / CELL_M
        cost[c], came[c] = g0, None
        heapq.heappush(heap, (g0 + h(c), g0, c))
    found = None
    while heap:
        _, g, c = heapq.heappop(heap)
        if g > cost[c]:
            continue
        if c == (gi, gj):
            found = c
            break
        for di, dj, w in _STEPS:
            n = (c[0] + di, c[1] + dj)
            if not (0 <= n[0] < nx and 0 <= n[1] < ny) or not is_free(n):
                continue
            if di and dj and not (is_free((c[0] + di, c[1])) and is_free((c[0], c[1] + dj))):
                continue  # no corner cutting
            nxc, nyc = centre(*n)
            g2 = g + (w * WRONG_SIDE_COST if _wrong_side(nxc, nyc, side) else w)
            if g2 < cost.get(n, math.inf):
                cost[n], came[n] = g2, c
                heapq.heappush(heap, (g2 + h(n), g2, n))
    return None if found is None else _walk_back(came, found)


def _walk_back(came: dict[tuple[int, int], tuple[int, int] | None], found: tuple[int, int]):
    """The cells from a start to ``found``, following ``came`` back."""
    cells = []
    cell: tuple[int, int] | None = found
    while cell is not None:
        cells.append(cell)
        cell = came[cell]
    cells.reverse()
    return cells


def _string_pull(
    free: Callable[[float, float], bool],
    start: tuple[float, float],
    pts: list[tuple[float, float]],
    side: float,
) -> list[tuple[float, float]]:
    """The grid path cut to a few waypoints: from each kept point, on to the furthest one in
    plain sight."""
    out: list[tuple[float, float]] = []
    here, k = start, -1
    while k < len(pts) - 1:
        nxt = k + 1
        for m in range(len(pts) - 1, k, -1):
            if _line_free(free, here, pts[m], side):
                nxt = m
                break
        out.append(pts[nxt])
        here, k = pts[nxt], nxt
    return out


class Grid:
    """The planning grid of one site and one set of obstacles: which cells are free (each
    judged once, on demand) and which a start can reach at all. Reuse one for several goals
    with the same obstacles: a goal it cannot reach costs one search for all of them, not a
    whole failed A* each (a robot cut off from home tries some twenty places to park)."""

    def __init__(self, lay: Layout, obstacles: Sequence[tuple[float, float, float]]):
        self.lay, self.obstacles = lay, obstacles
        self.x0, self.y0 = lay.zone_x_min, -lay.zone_half_width
        self.nx = int(math.ceil((CORRIDOR_REACH_M - self.x0) / CELL_M)) + 1
        self.ny = int(math.ceil(2.0 * lay.zone_half_width / CELL_M)) + 1
        self._free: dict[tuple[int, int], bool] = {}
        self._reach: dict[tuple[int, int], frozenset[tuple[int, int]]] = {}
        # The obstacles by x, so that a cell is checked only against those within reach of
        # it: a 50-robot zone is 20 m wide (some 30,000 cells) with 50 slots kept clear.
        self._by_x = sorted(obstacles)
        self._xs = [o[0] for o in self._by_x]
        self._reach_x = max((o[2] for o in obstacles), default=0.0)

    def centre(self, i: int, j: int) -> tuple[float, float]:
        return self.x0 + i * CELL_M, self.y0 + j * CELL_M

    def cell(self, p) -> tuple[int, int]:
        return (
            min(self.nx - 1, max(0, round((p[0] - self.x0) / CELL_M))),
            min(self.ny - 1, max(0, round((p[1] - self.y0) / CELL_M))),
        )

    def is_free(self, c) -> bool:
        v = self._free.get(c)
        if v is None:
            v = self._free[c] = self.point_free(*self.centre(*c))
        return v

    def point_free(self, x: float, y: float) -> bool:
        """Clear of the walls and of every obstacle's clearance. Only the obstacles less than
        the widest clearance away in x are looked at (one farther in x is farther than its
        clearance: the same answer)."""
        if not _walls_free(self.lay, x, y):
            return False
        r, by_x = self._reach_x, self._by_x
        for k in range(bisect.bisect_left(self._xs, x - r), bisect.bisect_right(self._xs, x + r)):
            ox, oy, clear = by_x[k]
            if (x - ox) ** 2 + (y - oy) ** 2 < clear * clear:
                return False
        return True

    def starts(self, start: tuple[float, float]) -> list[tuple[int, int]]:
        """The start's cell, or, when that is too near an obstacle, the free cells round it."""
        si, sj = self.cell(start)
        if self.is_free((si, sj)):
            return [(si, sj)]
        return [
            (si + di, sj + dj)
            for di in range(-4, 5)
            for dj in range(-4, 5)
            if 0 <= si + di < self.nx
            and 0 <= sj + dj < self.ny
            and self.is_free((si + di, sj + dj))
        ]

    def reaches(self, start: tuple[float, float], goal: tuple[float, float]) -> bool:
        """Whether A* from ``start`` can reach ``goal``'s cell: the goal is in the start's
        4-connected region of free cells (A*'s diagonal steps need both orthogonal cells free,
        so they reach nothing the orthogonal ones do not)."""
        key, target = self.cell(start), self.cell(goal)
        region = self._reach.get(key)
        if region is not None:
            return target in region
        # Breadth first, and done once the goal is seen: a goal a metre away is found in a
        # few thousand cells of a large swarm's zone, not all of them. Only a region searched
        # to its end (the goal not in it) is kept for the next goal.
        seen = set(self.starts(start))
        if target in seen:
            return True
        todo = deque(seen)
        while todo:
            i, j = todo.popleft()
            for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if (
                    n not in seen
                    and 0 <= n[0] < self.nx
                    and 0 <= n[1] < self.ny
                    and self.is_free(n)
                ):
                    if n == target:
                        return True
                    seen.add(n)
                    todo.append(n)
        self._reach[key] = frozenset(seen)
        return False


def plan(
    lay: Layout,
    start: tuple[float, float],
    goal: tuple[float, float],
    obstacles: Sequence[tuple[float, float, float]],
    side: float = 0.0,
    grid: Grid | None = None,
) -> list[tuple[float, float]] | None:
    """Waypoints from ``start`` to ``goal`` (the last one is ``goal``) keeping clear of the
    walls and of ``obstacles`` (robot centres, each with the clearance it needs: a
    ``BODY_CLEAR_M`` or ``PARKED_CLEAR_M``), or None when no such way exists. ``side`` (+1 or
    -1) keeps the route in the corridor on that side of the axis where it can (the lanes: +1
    coming home, -1 going out), at up to ``WRONG_SIDE_COST`` times the length. ``grid``: a
    :class:`Grid` of the same site and obstacles, shared between calls.

    The start may itself be too near an obstacle (a robot that stopped beside a dead one): the
    search then starts from the free cells around it."""
    g = grid if grid is not None else Grid(lay, obstacles)
    if not g.point_free(*goal):
        return None
    starts = g.starts(start)
    if not starts or not g.reaches(start, goal):
        return None
    cells = _a_star(starts, g.cell(goal), start, g.centre, g.is_free, g.nx, g.ny, side)
    if cells is None:
        return None
    pts = [g.centre(*c) for c in cells[:-1]] + [goal]
    return _string_pull(g.point_free, start, pts, side)
