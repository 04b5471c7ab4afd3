"""The comm chain as the scene draws it: a link per robot towards the beacon, solid while the
robot is localised, dashed and red once it is not (issue 17, item 3: a broken link must read
as broken without its colour)."""

from __future__ import annotations

import math

import numpy as np

from twin.protocol import params as P
from twin.protocol.wire import AgentState

LINK_OK = (40, 200, 90)
LINK_BROKEN = (230, 40, 40)
DASHES = 7  # pieces a link is drawn in: a broken one shows every other (4 dashes, 3 gaps)


def comm_chain_segments(
    xy: np.ndarray, range_m: np.ndarray, alive: np.ndarray, agents: dict[int, AgentState]
) -> tuple[np.ndarray, np.ndarray]:
    """One link per robot towards the beacon: points (n, 2, 3) and colours (n, 2, 3).

    A robot with ``hops`` h links to the beacon (h = 1) or to the nearest live robot within
    sensing range whose ``hops`` is h - 1; a robot that is not localised links red to its
    nearest neighbour in range (if any). Robots with no link get a zero-length segment.
    """
    n = len(xy)
    beacon = np.array(P.BEACON_XY, dtype=np.float64)
    pts = np.zeros((n, 2, 3), dtype=np.float32)
    cols = np.tile(LINK_OK, (n, 2, 1)).astype(np.uint8)
    for i in range(n):
        pts[i, :, :2] = xy[i]
        a = agents.get(i + 1)
        if a is None or not alive[i]:
            continue
        reach = float(range_m[i])
        target = None
        if a.localised and a.hops == 1:
            target = beacon
        else:
            best = math.inf
            for j in range(n):
                b = agents.get(j + 1)
                if j == i or not alive[j] or b is None:
                    continue
                if a.localised and not (b.localised and b.hops == a.hops - 1):
                    continue
                d = float(np.hypot(*(xy[j] - xy[i])))
                if d <= min(reach, float(range_m[j])) and d < best:
                    best, target = d, xy[j]
            if not a.localised and np.hypot(*(beacon - xy[i])) <= reach:
                target = beacon
        if target is not None:
            pts[i, 1, :2] = target
        if not a.localised:
            cols[i] = LINK_BROKEN
    pts[:, :, 2] = 0.1
    return pts, cols


def dashed(pts: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each link (n, 2, 3) cut into :data:`DASHES` pieces (n * DASHES, 2, 3): all drawn for a
    link of :data:`LINK_OK`'s colour, every other one (the rest of zero length) for a broken
    link; the node keeps one shape whatever breaks."""
    n = len(pts)
    f = np.linspace(0.0, 1.0, DASHES + 1, dtype=np.float32)
    a, b = pts[:, 0, :], pts[:, 1, :]  # (n, 3)
    starts = a[:, None, :] + (b - a)[:, None, :] * f[None, :-1, None]  # (n, DASHES, 3)
    ends = a[:, None, :] + (b - a)[:, None, :] * f[None, 1:, None]
    broken = np.any(cols[:, 0, :] != np.asarray(LINK_OK, dtype=cols.dtype), axis=1)  # (n,)
    gap = broken[:, None] & (np.arange(DASHES)[None, :] % 2 == 1)  # (n, DASHES)
    ends = np.where(gap[:, :, None], starts, ends)
    out = np.stack([starts, ends], axis=2).reshape(n * DASHES, 2, 3).astype(np.float32)
    colours = np.repeat(cols, DASHES, axis=0)
    return out, colours
