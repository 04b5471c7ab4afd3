"""What the robots' sensors read, computed arithmetically over all robots at once.

Two sensors (paper, "Swarm Robot Model"):

* proximity: "directional proximity sensors at ±0, 30, 60, and 90°": seven rays from the body
  surface, each reading the distance to the first wall, soil box or robot body, capped at
  ``PROXIMITY_RANGE``;
* range and bearing: "localise other robots within 2.5 metres relative to themselves with a 10%
  margin of error", where 2.5 m is the *emitter's* ultrasonic range ``d = d_max - D_s``.

This is the world's hot path (every control step, every robot), so nothing here calls pymunk:
pymunk's ``segment_query_first`` costs about 7 µs a ray (pymunk 7, measured on the project's
2-core machine). Static obstacles are axis-aligned boxes (walls are boxes of zero thickness)
and robots are circles; both are tested against every ray by the compiled kernels of
:mod:`twin.world.kernels`.

The generic functions :func:`ray_boxes` and :func:`ray_circles` are the reference the fast
:class:`Sensors` is tested against.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin.protocol import params as P
from twin.protocol.wire import SenseFrame
from twin.world import kernels

N_RAYS = len(P.PROXIMITY_ANGLES)
FAR_BOX = (1e6, 1e6, 1e6, 1e6)  # where an obstacle that no longer exists is parked
_NOTHING = [P.PROXIMITY_RANGE] * N_RAYS

#: SenseFrame's fields in the order the world passes them positionally (checked at import).
FRAME_FIELDS = (
    "tick", "t", "robot", "alive", "proximity_m", "heading_rad", "wheel_mps", "battery",
    "payload", "tool_contact", "excavating", "power", "rb", "charging", "maintenance", "serviced",
    "waiting_operator", "recall", "peers_expected", "beacon_heard",
)  # fmt: skip
if SenseFrame.__struct_fields__ != FRAME_FIELDS:
    raise ImportError(
        "twin.protocol.wire.SenseFrame changed its fields: update twin.world.sensing.FRAME_FIELDS"
    )


def dead_frame(tick: int, t: float, robot: int, payload: float) -> SenseFrame:
    """The frame of a depleted robot: it senses and emits nothing, but its frame still goes out."""
    return SenseFrame(
        tick, t, robot, False, list(_NOTHING), 0.0, [0.0, 0.0], 0.0, payload, False, False,
        [0.0, 0.0, 0.0, 0.0], [], False, [], [], False, False, [], False,
    )  # fmt: skip


def segments_to_boxes(
    segments: Sequence[tuple[tuple[float, float], tuple[float, float]]],
) -> np.ndarray:
    """Wall segments as zero-thickness boxes ``[x0, y0, x1, y1]``.

    Raises:
        ValueError: a segment is not axis-aligned (the fast ray test only handles boxes).
    """
    out = np.empty((len(segments), 4))
    for k, ((ax, ay), (bx, by)) in enumerate(segments):
        if ax != bx and ay != by:
            raise ValueError(f"wall segment {k} {(ax, ay)}-{(bx, by)} is not axis-aligned")
        out[k] = (min(ax, bx), min(ay, by), max(ax, bx), max(ay, by))
    return out


def ray_boxes(ox, oy, ux, uy, boxes) -> np.ndarray:
    """Distance along each ray to the first axis-aligned box it meets (slab test).

    Args:
        ox, oy, ux, uy: ray origins and unit directions, arrays of shape (R,).
        boxes: (M, 4) array of ``[x0, y0, x1, y1]``; a zero-thickness box is a wall segment.

    Returns:
        (R,) distances; 0 for an origin inside a box, ``inf`` for a ray that hits nothing.
    """
    ox, oy, ux, uy = (np.asarray(a, dtype=float)[:, None] for a in (ox, oy, ux, uy))
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if b.shape[0] == 0:
        return np.full(ox.shape[0], np.inf)
    ix, iy = 1.0 / (ux + kernels.TINY), 1.0 / (uy + kernels.TINY)
    tx0, tx1 = (b[:, 0] - ox) * ix, (b[:, 2] - ox) * ix
    ty0, ty1 = (b[:, 1] - oy) * iy, (b[:, 3] - oy) * iy
    t_near = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
    t_far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
    t_near = np.maximum(t_near, 0.0)
    t = np.where(t_far >= t_near, t_near, np.inf)
    return t.min(axis=1)


def ray_circles(ox, oy, ux, uy, cx, cy, radius) -> np.ndarray:
    """Distance along each ray to the first circle it meets.

    Args:
        ox, oy, ux, uy: ray origins and unit directions, arrays of shape (R,).
        cx, cy: circle centres, shape (C,); ``radius``: scalar or shape (C,).

    Returns:
        (R,) distances; 0 for an origin inside a circle, ``inf`` for a ray that hits nothing.
    """
    ox, oy, ux, uy = (np.asarray(a, dtype=float)[:, None] for a in (ox, oy, ux, uy))
    cx, cy = np.asarray(cx, dtype=float), np.asarray(cy, dtype=float)
    if cx.shape[0] == 0:
        return np.full(ox.shape[0], np.inf)
    r = np.broadcast_to(np.asarray(radius, dtype=float), cx.shape)
    qx, qy = cx - ox, cy - oy  # origin -> centre
    b = qx * ux + qy * uy  # projection of the centre on the ray
    c = qx * qx + qy * qy - r * r  # < 0: origin inside
    disc = b * b - c
    s = np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0.0) & (b + s >= 0.0)
    t = np.where(hit, np.maximum(b - s, 0.0), np.inf)
    return t.min(axis=1)


def tool_contact(
    x: float, y: float, c: float, s: float, faces: Sequence[tuple[int, int, float, float, float]]
) -> tuple[int, int]:
    """The soil block the excavation tool touches, as ``(row, face index)``, or ``(-1, -1)``.

    A face block touches when it lies within ``TOOL_REACH`` of the robot's front point (centre
    plus ``ROBOT_RADIUS`` along the heading ``(c, s)``) and its centre is ahead of the robot;
    the nearest wins, ties to the lower row.

    Args:
        x, y, c, s: robot centre and heading as cos, sin.
        faces: per row still holding soil, ``(row, face index, face x, row y0, row y1)``.
    """
    fx, fy = x + P.ROBOT_RADIUS * c, y + P.ROBOT_RADIUS * s
    best, best_d2 = (-1, -1), P.TOOL_REACH * P.TOOL_REACH
    for row, face, x0, y0, y1 in faces:
        ddx = max(x0 - fx, 0.0, fx - x0 - P.BLOCK_SIZE)
        ddy = max(y0 - fy, 0.0, fy - y1)
        d2 = ddx * ddx + ddy * ddy
        if d2 <= best_d2 and (x0 + 0.5 * P.BLOCK_SIZE - x) * c + (0.5 * (y0 + y1) - y) * s > 0.0:
            if d2 < best_d2 or best[0] < 0:
                best, best_d2 = (row, face), d2
    return best


class Sensors:
    """Proximity and range-and-bearing readings of ``n`` robots, computed by the compiled
    kernels of :mod:`twin.world.kernels` into preallocated arrays.

    Args:
        n: number of robots (all circles of radius ``ROBOT_RADIUS``).
        boxes: (M, 4) static boxes ``[x0, y0, x1, y1]``: walls first, then one box per soil row.
            Update a soil row with :meth:`set_box` when its face advances.
    """

    def __init__(self, n: int, boxes: np.ndarray):
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        self.n, self.m, self.r = n, b.shape[0], P.ROBOT_RADIUS
        self._angles = np.asarray(P.PROXIMITY_ANGLES, dtype=float)
        self._boxes = np.empty((2, 2 * self.m))  # (x / y, lower corners then upper)
        for k in range(self.m):
            self.set_box(k, b[k])
        self._prox = np.empty((n, N_RAYS))
        # range and bearing: emitter 0 is the beacon, emitter j + 1 robot j
        self._emitter = np.empty((n, n + 1), dtype=np.int64)
        self._range = np.empty((n, n + 1))
        self._bearing = np.empty((n, n + 1))
        self._beacon = [float(P.BEACON_XY[0])], [float(P.BEACON_XY[1])]
        self._squared = n <= kernels.RB_SQUARED_MAX

    def set_box(self, k: int, box: Sequence[float]) -> None:
        """Replace static box ``k`` (``[x0, y0, x1, y1]``; :data:`FAR_BOX` removes it)."""
        x0, y0, x1, y1 = box
        b, m = self._boxes, self.m
        b[0, k], b[0, m + k], b[1, k], b[1, m + k] = x0, x1, y0, y1

    def proximity(
        self, xs: Sequence[float], ys: Sequence[float], th: np.ndarray
    ) -> list[list[float]]:
        """Ray readings in [0, PROXIMITY_RANGE], one list of 7 per robot at ``xs, ys, th``.

        Rays start on the body surface in directions ``th + PROXIMITY_ANGLES``; every robot body
        other than the ray's own is an obstacle.
        """
        kernels.proximity_rays(
            np.array(xs, dtype=float),
            np.array(ys, dtype=float),
            np.asarray(th, dtype=float),
            self._angles,
            self._boxes,
            self.r,
            P.PROXIMITY_RANGE,
            self._prox,
        )
        return self._prox.tolist()

    def range_and_bearing(
        self,
        xs: Sequence[float],
        ys: Sequence[float],
        th: np.ndarray,
        emit_range: Sequence[float],
        z: np.ndarray,
        receiving: Sequence[bool],
    ) -> list[list[tuple]]:
        """Range-and-bearing receipts of every robot, ``[[emitter, range_m, bearing_rad], ...]``.

        Args:
            xs, ys, th: true poses of the robots, length n.
            emit_range: n + 1 ranges of the emitters this step: beacon first (``D_MAX``), then
                the robots; a negative range means the emitter is silent (dead or unresponsive).
            z: (2, n, n + 1) standard normal draws: range, then bearing noise of each pair.
            receiving: per robot, whether it receives at all (alive).

        Returns:
            One list per robot, entries sorted by emitter id.
        """
        counts = kernels.range_and_bearing(
            np.array(self._beacon[0] + list(xs)),
            np.array(self._beacon[1] + list(ys)),
            np.asarray(th, dtype=float),
            np.array(emit_range, dtype=float),
            np.asarray(z, dtype=float),
            np.array(receiving, dtype=np.bool_),
            P.RB_RANGE_ERROR,
            P.RB_BEARING_ERROR_RAD,
            self._squared,
            self._emitter,
            self._range,
            self._bearing,
        ).tolist()
        es, rs, bs = self._emitter.tolist(), self._range.tolist(), self._bearing.tolist()
        return [
            list(zip(es[i][:c], rs[i][:c], bs[i][:c], strict=True)) if c else []
            for i, c in enumerate(counts)
        ]
