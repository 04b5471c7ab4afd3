"""The sensors' compiled kernels: proximity rays and range-and-bearing over all robots at once.

The world's hot path (every control step, every robot), compiled with numba (issue 14, item 1):
scalar loops with no temporaries, where numpy spent most of its time in per-call overhead and in
arrays of every ray against every obstacle. Each kernel repeats, operation for operation, the
floating-point arithmetic of the numpy and Python code it replaced, so a run gives the same
results bit for bit (``math.sin``, ``math.atan2`` and ``math.sqrt`` compile to the C library's,
as numpy's and Python's are here; ``tests/twin/world/test_kernels.py`` compares them against
the uncompiled reference on random scenes). The compiled code is cached beside this file
(numba's ``cache=True``), so only the first process after a change pays the compilation.

Two orders of range-and-bearing arithmetic are kept (``squared``): up to
:data:`RB_SQUARED_MAX` robots the world used to compare squared distances and add the bearing's
noise last (its pure-Python path); beyond, it compared distances and added the noise first (its
numpy path). They differ only in the last bit of a few readings, but a run is chaotic enough for
one bit to change it, and the stored runs of either size stay valid only this way.
"""

from __future__ import annotations

import math

import numba
import numpy as np

TINY = 1e-300  # added to ray directions so 1/d is finite; 0 * 1e300 stays 0, never NaN
_PI = math.pi
_TAU = 2.0 * math.pi
RB_SQUARED_MAX = 8  # up to this many robots: the squared-distance order (see the docstring)


def _compiled(kernel):
    """``kernel`` compiled, its machine code cached beside this file (or, if that is read-only,
    in the user's cache); with nowhere writable to cache it (a read-only install and home),
    compiled afresh by each process rather than not at all."""
    try:
        return numba.njit(cache=True, nogil=True)(kernel)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return numba.njit(nogil=True)(kernel)


@_compiled
def proximity_rays(xs, ys, th, angles, boxes, radius, max_range, out):  # pragma: no cover
    """Each robot's rays (directions ``th + angles``, from its body surface) against every box
    (``boxes``: (2, 2M), lower corners then upper, x row then y row) and every other robot's
    body (circles of ``radius``); ``out[i, a]`` = the distance to the first hit, capped at
    ``max_range``. A body whose centre lies farther than ``max_range`` plus both radii from the
    ray's robot cannot come nearer than ``max_range`` and is skipped (the reading is the same)."""
    n = xs.shape[0]
    m = boxes.shape[1] // 2
    half = 0.5 * _PI
    rr = -radius * radius
    reach = max_range + 2.0 * radius + 1e-6
    reach2 = reach * reach
    for i in range(n):
        cx = xs[i]
        cy = ys[i]
        for a in range(angles.shape[0]):
            u0 = math.sin(th[i] + (angles[a] + half))  # cos(th + a), as one sin did both
            u1 = math.sin(th[i] + angles[a])
            o0 = radius * u0 + cx
            o1 = radius * u1 + cy
            i0 = 1.0 / (u0 + TINY)
            i1 = 1.0 / (u1 + TINY)
            best = np.inf
            for k in range(m):  # slab test: entering both slabs before leaving either
                ta = (boxes[0, k] - o0) * i0
                tb = (boxes[0, m + k] - o0) * i0
                tc = (boxes[1, k] - o1) * i1
                td = (boxes[1, m + k] - o1) * i1
                t = max(max(min(ta, tb), min(tc, td)), 0.0)
                if min(max(ta, tb), max(tc, td)) < t:
                    t = np.inf
                if t < best:
                    best = t
            for j in range(n):
                if j == i:
                    continue
                d0 = xs[j] - cx
                d1 = ys[j] - cy
                kk = d0 * d0 + d1 * d1
                if kk > reach2:
                    continue
                # the ray leaves its robot's centre radially: with p = D.u the ray-circle
                # quadratic reduces to disc = p^2 - (|D|^2 - r^2), t = p - r - sqrt(disc)
                p = d0 * u0 + d1 * u1
                kk += rr
                disc = p * abs(p) - kk
                t = max(p - math.sqrt(abs(disc)) - radius, 0.0)
                if disc < 0.0:  # the centre is behind the ray, or the ray passes it by
                    t = np.inf
                if t < best:
                    best = t
            out[i, a] = min(best, max_range)


@_compiled
def range_and_bearing(
    ex, ey, th, emit, z, receiving, range_error, bearing_error, squared, emitter, rng, bearing
):  # pragma: no cover
    """Receipts of every robot ``i`` (at ``ex[i + 1], ey[i + 1]``; emitter 0 is the beacon):
    ``emitter[i, :c], rng[i, :c], bearing[i, :c]`` for the ``c`` emitters it hears, in id
    order; returns the counts. Emitter ``j`` is heard within ``emit[j]`` (negative: silent)."""
    n = ex.shape[0] - 1
    count = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if not receiving[i]:
            continue
        xi = ex[i + 1]
        yi = ey[i + 1]
        c = 0
        for j in range(n + 1):
            if j == i + 1:
                continue
            dx = ex[j] - xi
            dy = ey[j] - yi
            d2 = dx * dx + dy * dy
            if squared:
                e = emit[j]
                if not d2 < (e * e if e > 0.0 else -1.0):
                    continue
                d = math.sqrt(d2) * (1.0 + range_error * z[0, i, j])
                d = d if d > 0.0 else 0.0
                b = math.atan2(dy, dx) - th[i] + bearing_error * z[1, i, j]
            else:
                dist = math.sqrt(d2)
                if not dist < emit[j]:
                    continue
                d = (range_error * z[0, i, j] + 1.0) * dist
                d = d if d >= 0.0 else 0.0
                b = bearing_error * z[1, i, j] + math.atan2(dy, dx) - th[i]
            emitter[i, c] = j
            rng[i, c] = d
            bearing[i, c] = (b + _PI) % _TAU - _PI
            c += 1
        count[i] = c
    return count
