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
and robots are circles; both are tested against every ray with a handful of numpy operations
on preallocated arrays.

The generic functions :func:`ray_boxes` and :func:`ray_circles` are the reference the fast
:class:`Sensors` is tested against.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twin.protocol import params as P
from twin.protocol.wire import SenseFrame

N_RAYS = len(P.PROXIMITY_ANGLES)
_TINY = 1e-300  # added to ray directions so 1/d is finite; 0 * 1e300 stays 0, never NaN
_TAU = 2.0 * math.pi
_PI = math.pi
FAR_BOX = (1e6, 1e6, 1e6, 1e6)  # where an obstacle that no longer exists is parked
_NOTHING = [P.PROXIMITY_RANGE] * N_RAYS
_RB_PYTHON_MAX = 8  # range and bearing pair by pair in Python up to this many robots

#: SenseFrame's fields in the order the world passes them positionally (checked at import).
FRAME_FIELDS = (
    "tick", "t", "robot", "alive", "proximity_m", "heading_rad", "wheel_mps", "battery",
    "payload", "tool_contact", "excavating", "power", "rb", "charging", "maintenance", "serviced",
    "waiting_operator", "recall", "peers_expected",
)  # fmt: skip
if SenseFrame.__struct_fields__ != FRAME_FIELDS:
    raise ImportError(
        "twin.protocol.wire.SenseFrame changed its fields: update twin.world.sensing.FRAME_FIELDS"
    )


def dead_frame(tick: int, t: float, robot: int, payload: float) -> SenseFrame:
    """The frame of a depleted robot: it senses and emits nothing, but its frame still goes out."""
    return SenseFrame(
        tick, t, robot, False, list(_NOTHING), 0.0, [0.0, 0.0], 0.0, payload, False, False,
        [0.0, 0.0, 0.0, 0.0], [], False, [], [], False, False, [],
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
    ix, iy = 1.0 / (ux + _TINY), 1.0 / (uy + _TINY)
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


def _any_pair_within(xs: Sequence[float], ys: Sequence[float], reach: float) -> bool:
    """Whether any two of the points are closer than ``reach`` (cheap early exit, pure Python)."""
    r2, n = reach * reach, len(xs)
    for i in range(n - 1):
        xi, yi = xs[i], ys[i]
        for j in range(i + 1, n):
            dx, dy = xs[j] - xi, ys[j] - yi
            if dx * dx + dy * dy < r2:
                return True
    return False


class Sensors:
    """Proximity and range-and-bearing readings of ``n`` robots, with preallocated constants.

    The layout is chosen for numpy's per-call overhead, which dominates at these sizes: every
    per-ray quantity is expanded once with ``take``/``repeat`` so that the bulk of the work is
    same-shape operations (broadcasting and in-place broadcasting cost 3-10x more per call).

    Args:
        n: number of robots (all circles of radius ``ROBOT_RADIUS``).
        boxes: (M, 4) static boxes ``[x0, y0, x1, y1]``: walls first, then one box per soil row.
            Update a soil row with :meth:`set_box` when its face advances.
    """

    def __init__(self, n: int, boxes: np.ndarray):
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        self.n, self.m, self.r = n, b.shape[0], P.ROBOT_RADIUS
        n_rays = n * N_RAYS
        self._robot_of_ray = np.repeat(np.arange(n), N_RAYS)  # ray k: robot k // 7, angle k % 7
        self._ray_angle = np.tile(np.asarray(P.PROXIMITY_ANGLES), n)
        # One np.sin gives both direction components: sin(a + pi/2) = cos(a).
        self._robot_of_ray2 = np.tile(self._robot_of_ray, (2, 1))
        self._ray_angle2 = np.array([self._ray_angle + 0.5 * math.pi, self._ray_angle])
        # Arrays are (obstacle, ray): per-ray vectors broadcast along contiguous rows and the
        # closest obstacle is a reduction over axis 0, both the cheap directions for numpy.
        self._b = np.empty((2, 2 * self.m, n_rays))  # (axis x/y, lo boxes + hi boxes, ray)
        self._t = np.empty((self.m + n, n_rays))  # distance of each ray to each obstacle
        for k in range(self.m):
            self.set_box(k, b[k])
        # A ray never hits its own body: inf where robot j owns ray k, else -r^2 (see below).
        self._k_add = np.full((n, n_rays), -self.r * self.r)
        self._k_add[self._robot_of_ray, np.arange(n_rays)] = np.inf
        # Range and bearing: emitter j+1 is robot j; a receiver never hears itself.
        self._self_rb = np.zeros((n, n + 1))
        self._self_rb[np.arange(n), np.arange(n) + 1] = np.inf
        self._beacon = [float(P.BEACON_XY[0])], [float(P.BEACON_XY[1])]

    def set_box(self, k: int, box: Sequence[float]) -> None:
        """Replace static box ``k`` (``[x0, y0, x1, y1]``; :data:`FAR_BOX` removes it)."""
        x0, y0, x1, y1 = box
        b, m = self._b, self.m
        b[0, k], b[0, m + k], b[1, k], b[1, m + k] = x0, x1, y0, y1

    def proximity(
        self, xs: Sequence[float], ys: Sequence[float], th: np.ndarray
    ) -> list[list[float]]:
        """Ray readings in [0, PROXIMITY_RANGE], one list of 7 per robot at ``xs, ys, th``.

        Rays start on the body surface in directions ``th + PROXIMITY_ANGLES``; every robot body
        other than the ray's own is an obstacle.
        """
        n, r, m = self.n, self.r, self.m
        c = np.array([xs, ys])  # (2, n)
        u = np.sin(th.take(self._robot_of_ray2) + self._ray_angle2)  # (2, rays): cos, sin
        cr = c.take(self._robot_of_ray, axis=1)  # centre of each ray's robot
        o = r * u
        o += cr  # ray origins on the body surface
        inv = u + _TINY
        np.divide(1.0, inv, out=inv)
        tt = self._b - o[:, None, :]
        tt *= inv[:, None, :]  # slab parameters (axis, side and box, ray)
        near = np.minimum(tt[:, :m], tt[:, m:])  # (axis, box, ray): entering each slab
        far = np.maximum(tt[:, :m], tt[:, m:])  # and leaving it
        t_all = self._t  # rows: boxes, then robot bodies; columns: rays
        t_box = t_all[:m]
        np.maximum(near[0], near[1], out=t_box)
        t_far = np.minimum(far[0], far[1])
        np.maximum(t_box, 0.0, out=t_box)
        np.putmask(t_box, t_far < t_box, np.inf)
        if not _any_pair_within(xs, ys, P.PROXIMITY_RANGE + 2.0 * r):
            # no body is within any ray's reach: walls and soil only
            res = np.minimum.reduce(t_box, axis=0)
            np.minimum(res, P.PROXIMITY_RANGE, out=res)
            return res.reshape(n, N_RAYS).tolist()
        # Robot circles. A ray leaves its robot's centre radially, so with D = c_j - c_ray and
        # p = D.u the ray-circle quadratic reduces to disc = p^2 - (|D|^2 - r^2), t = p - r - sqrt.
        d = c[:, :, None] - cr[:, None, :]  # (2, n, rays)
        du = d * u[:, None, :]
        p = du[0] + du[1]
        d *= d
        k = d[0] + d[1]
        k += self._k_add
        disc = p * np.abs(p)
        disc -= k  # negative when the centre is behind the ray or the ray passes it by
        t_bot = t_all[m:]
        np.abs(disc, out=t_bot)
        np.sqrt(t_bot, out=t_bot)
        np.subtract(p, t_bot, out=t_bot)
        t_bot -= r
        np.maximum(t_bot, 0.0, out=t_bot)
        np.putmask(t_bot, disc < 0.0, np.inf)
        res = np.minimum.reduce(t_all, axis=0)
        np.minimum(res, P.PROXIMITY_RANGE, out=res)
        return res.reshape(n, N_RAYS).tolist()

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
        if self.n <= _RB_PYTHON_MAX:
            return self._rb_python(xs, ys, th.tolist(), emit_range, z.tolist(), receiving)
        return self._rb_numpy(xs, ys, th, emit_range, z, receiving)

    def _rb_numpy(self, xs, ys, th, emit_range, z, receiving) -> list[list[tuple]]:
        """Vectorised over all pairs: cheaper than Python loops from about ten robots up."""
        ex = np.array(self._beacon[0] + list(xs))
        ey = np.array(self._beacon[1] + list(ys))
        dx = ex - ex[1:, None]
        dy = ey - ey[1:, None]
        dist = np.sqrt(dx * dx + dy * dy + self._self_rb)
        heard = dist < np.array(emit_range)
        rng_m = P.RB_RANGE_ERROR * z[0]
        rng_m += 1.0
        rng_m *= dist
        np.maximum(rng_m, 0.0, out=rng_m)  # a range is never negative, whatever the draw
        bearing = P.RB_BEARING_ERROR_RAD * z[1]
        bearing += np.arctan2(dy, dx)
        bearing -= th[:, None]
        js = range(self.n + 1)
        return [
            [(j, rr[j], (bb[j] + _PI) % _TAU - _PI) for j in js if h[j]] if receiving[i] else []
            for i, (h, rr, bb) in enumerate(
                zip(heard.tolist(), rng_m.tolist(), bearing.tolist(), strict=True)
            )
        ]

    def _rb_python(self, xs, ys, th, emit_range, z, receiving) -> list[list[tuple]]:
        """Pair by pair: for a handful of robots, numpy's per-call overhead costs more."""
        ex, ey = self._beacon[0] + list(xs), self._beacon[1] + list(ys)
        r2 = [d * d if d > 0.0 else -1.0 for d in emit_range]
        e_r, e_b, js = P.RB_RANGE_ERROR, P.RB_BEARING_ERROR_RAD, range(self.n + 1)
        out = []
        for i in range(self.n):
            entries: list[tuple] = []
            out.append(entries)
            if not receiving[i]:
                continue
            xi, yi, ti, zr, zb = xs[i], ys[i], th[i], z[0][i], z[1][i]
            for j in js:
                if j == i + 1:
                    continue
                dx, dy = ex[j] - xi, ey[j] - yi
                d2 = dx * dx + dy * dy
                if d2 < r2[j]:
                    d = math.sqrt(d2) * (1.0 + e_r * zr[j])
                    b = math.atan2(dy, dx) - ti + e_b * zb[j]
                    entries.append((j, d if d > 0.0 else 0.0, (b + _PI) % _TAU - _PI))
        return out
