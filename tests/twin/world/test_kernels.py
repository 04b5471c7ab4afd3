"""The compiled sensor kernels, bit for bit against plain-Python references of the arithmetic
the world did before them (a run must not change by one bit: docs/performance.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.world import kernels
from twin.world.sensing import N_RAYS
from twin.world.world import World

R = P.ROBOT_RADIUS
TINY = kernels.TINY


def proximity_reference(xs, ys, th, boxes):
    """The numpy code the kernel replaced, one ray at a time (every body tested whenever two
    robots are within a ray's reach of each other, none otherwise)."""
    n, reach = len(xs), P.PROXIMITY_RANGE + 2.0 * R
    bodies = any(
        (xs[j] - xs[i]) * (xs[j] - xs[i]) + (ys[j] - ys[i]) * (ys[j] - ys[i]) < reach * reach
        for i in range(n)
        for j in range(i + 1, n)
    )
    out = []
    for i in range(n):
        row = []
        for a in P.PROXIMITY_ANGLES:
            u0 = math.sin(th[i] + (a + 0.5 * math.pi))
            u1 = math.sin(th[i] + a)
            o0, o1 = R * u0 + xs[i], R * u1 + ys[i]
            i0, i1 = 1.0 / (u0 + TINY), 1.0 / (u1 + TINY)
            ts = []
            for x0, y0, x1, y1 in boxes:
                ta, tb = (x0 - o0) * i0, (x1 - o0) * i0
                tc, td = (y0 - o1) * i1, (y1 - o1) * i1
                t = max(max(min(ta, tb), min(tc, td)), 0.0)
                ts.append(math.inf if min(max(ta, tb), max(tc, td)) < t else t)
            for j in range(n) if bodies else ():
                if j == i:
                    continue
                d0, d1 = xs[j] - xs[i], ys[j] - ys[i]
                p = d0 * u0 + d1 * u1
                disc = p * abs(p) - (d0 * d0 + d1 * d1 + -R * R)
                t = max(p - math.sqrt(abs(disc)) - R, 0.0)
                ts.append(math.inf if disc < 0.0 else t)
            row.append(min(min(ts), P.PROXIMITY_RANGE))
        out.append(row)
    return out


def rb_reference(xs, ys, th, emit, z, receiving, squared):
    """The two orders of range-and-bearing arithmetic the world used (pure Python, numpy)."""
    ex, ey = [P.BEACON_XY[0], *xs], [P.BEACON_XY[1], *ys]
    e_r, e_b, out = P.RB_RANGE_ERROR, P.RB_BEARING_ERROR_RAD, []
    for i in range(len(xs)):
        got: list[tuple] = []
        out.append(got)
        for j in range(len(ex)) if receiving[i] else ():
            if j == i + 1:
                continue
            dx, dy = ex[j] - xs[i], ey[j] - ys[i]
            d2 = dx * dx + dy * dy
            if squared:
                if not d2 < (emit[j] * emit[j] if emit[j] > 0.0 else -1.0):
                    continue
                d = math.sqrt(d2) * (1.0 + e_r * z[0][i][j])
                d, b = max(d, 0.0), math.atan2(dy, dx) - th[i] + e_b * z[1][i][j]
            else:
                if not math.sqrt(d2) < emit[j]:
                    continue
                d = (e_r * z[0][i][j] + 1.0) * math.sqrt(d2)
                d, b = d if d >= 0.0 else 0.0, e_b * z[1][i][j] + math.atan2(dy, dx) - th[i]
            got.append((j, d, (b + math.pi) % (2.0 * math.pi) - math.pi))
    return out


def scene(rng, n, spread):
    """Robots in the paper's corridor and zone, ``spread`` m apart on average (some touching)."""
    xs = rng.uniform(-1.0, -1.0 + spread * n, n)
    ys = rng.uniform(-0.35, 0.35, n)
    return xs.tolist(), ys.tolist(), rng.uniform(-4.0, 4.0, n)


@pytest.mark.parametrize("n", [1, 2, 5, 12, 30])
def test_proximity_is_the_reference_bit_for_bit(n):
    world = World(RunConfig(robots=n, tunnel_width_m=1.6 if n > 5 else 0.8))
    world.reset()
    s = world.sensors
    b = s._boxes.tolist()
    boxes = [(b[0][k], b[1][k], b[0][s.m + k], b[1][s.m + k]) for k in range(s.m)]
    rng = np.random.default_rng(n)
    for spread in (0.05, 0.3, 2.0):
        for _ in range(40):
            xs, ys, th = scene(rng, n, spread)
            got = s.proximity(xs, ys, th)
            assert got == proximity_reference(xs, ys, th.tolist(), boxes)
            assert len(got) == n and all(len(r) == N_RAYS for r in got)


def test_a_ray_that_starts_inside_a_box_or_a_body_reads_zero():
    world = World(RunConfig(robots=2))
    world.reset()
    s = world.sensors
    # robot 1 overlapping robot 2, both across the corridor's right wall
    got = s.proximity([0.5, 0.55], [-0.4, -0.4], np.array([0.0, math.pi]))
    assert got[0][0] == 0.0 and got[1][0] == 0.0
    assert min(got[0]) == 0.0


@pytest.mark.parametrize("n", [1, 3, kernels.RB_SQUARED_MAX, kernels.RB_SQUARED_MAX + 1, 25])
def test_range_and_bearing_is_the_reference_bit_for_bit(n):
    world = World(RunConfig(robots=n, tunnel_width_m=1.6 if n > 5 else 0.8))
    world.reset()
    s = world.sensors
    rng = np.random.default_rng(100 + n)
    for spread in (0.1, 0.6, 3.0):
        for _ in range(40):
            xs, ys, th = scene(rng, n, spread)
            emit = [P.D_MAX, *rng.uniform(-1.0, 2.5, n).tolist()]
            z = rng.standard_normal((2, n, n + 1))
            recv = (rng.random(n) < 0.8).tolist()
            got = s.range_and_bearing(xs, ys, th, emit, z, recv)
            want = rb_reference(xs, ys, th.tolist(), emit, z.tolist(), recv, s._squared)
            assert got == want
            assert all(isinstance(e[0], int) for r in got for e in r)


def test_with_nowhere_to_cache_the_kernels_still_compile_and_read_the_same(monkeypatch):
    """A read-only install and home leave numba no cache: the world still starts."""
    import importlib

    import numba
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None:
        pytest.skip("this numba keeps its cache locators elsewhere")
    monkeypatch.setattr(impl, "_locator_classes", [])  # numba: "no locator available"
    with pytest.raises(RuntimeError, match="no locator"):
        numba.njit(cache=True)(lambda: 1)
    try:
        fresh = importlib.reload(kernels)
        xs, ys, th = np.array([0.5]), np.array([0.0]), np.array([0.0])
        out = np.empty((1, N_RAYS))
        boxes = np.array([[1.0, 1.0], [-1.0, 1.0]])  # one box: x in [1, 1], y in [-1, 1]
        fresh.proximity_rays(xs, ys, th, np.asarray(P.PROXIMITY_ANGLES), boxes, R, 2.0, out)
        ahead = list(P.PROXIMITY_ANGLES).index(0.0)
        assert out[0, ahead] == pytest.approx(0.5 - R)
    finally:
        monkeypatch.undo()
        importlib.reload(kernels)
