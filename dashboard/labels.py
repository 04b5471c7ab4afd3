"""Where the scene's robot labels go, so that none hides another (issue 17, item 3).

The labels keep viser's screen size (labels sized on the floor, ``font_size_mode="scene"``,
cost the browser a third of its frame rate at 20 robots), so a label's box on the floor is
known at the dashboard's first view, the camera above the whole site
(:func:`label_height_m`): :data:`LABEL_PX` tall in a window :data:`VIEW_PX` high, and about
:data:`CHAR_WIDTH` of that wide per character; zoomed in, labels only grow apart. Each
robot's label takes the first of a few places around the robot (above it, below, right, left,
then the same up to three lines further out) whose box meets no box already placed (the
beacon's label, the labels placed before it) and covers no robot's body; robots are placed
in id order, so the same scene always gets the same labels. Where every place is taken
(robots packed tighter than their labels), the label goes where it overlaps least.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twin.protocol import params as P
from twin.protocol.wire import AgentState

LABEL_PX = 16.0  # a label's line, in pixels (viser's screen-sized labels)
VIEW_PX = 800.0  # the smallest window height the dashboard is laid out for (1280 x 800)
FOV_RAD = math.radians(75.0)  # viser's initial camera
VIEW_HEIGHT = 0.9  # the first view's camera height, times the site's span (dashboard.scene)
LABEL_HEIGHT_M = 0.21  # label_height_m() of the paper's 5-robot site (7.7 m: zone to end)
CHAR_WIDTH = 0.62  # average glyph width, as a share of the height (a sans-serif font)
GAP_M = 0.02  # between a robot's body and its label
#: A box on the floor: (x0, y0, x1, y1)
Box = tuple[float, float, float, float]


def label_height_m(span_m: float) -> float:
    """A label's height on the floor (m) at the first view of a site ``span_m`` long."""
    px_per_m = 0.5 * VIEW_PX / (VIEW_HEIGHT * span_m * math.tan(0.5 * FOV_RAD))
    return LABEL_PX / px_per_m


def label_size(text: str, height: float = LABEL_HEIGHT_M) -> tuple[float, float]:
    """Width and height (m) of ``text``'s box on the floor, ``height`` a line."""
    return max(1, len(text)) * CHAR_WIDTH * height, height


def _candidates(x: float, y: float, w: float, h: float) -> list[Box]:
    """The places tried around a robot at (x, y), nearest first."""
    r = P.ROBOT_RADIUS + GAP_M
    out: list[Box] = []
    for far in (0.0, h + GAP_M, 2 * (h + GAP_M), 3 * (h + GAP_M)):
        d = r + far
        out += [
            (x - w / 2, y + d, x + w / 2, y + d + h),  # above (+y is up the screen)
            (x - w / 2, y - d - h, x + w / 2, y - d),  # below
            (x + d, y - h / 2, x + d + w, y + h / 2),  # right
            (x - d - w, y - h / 2, x - d, y + h / 2),  # left
        ]
    return out


def _overlap(a: Box, b: Box) -> float:  # (one pair: tests, and overlaps())
    dx = min(a[2], b[2]) - max(a[0], b[0])
    dy = min(a[3], b[3]) - max(a[1], b[1])
    return dx * dy if dx > 0.0 and dy > 0.0 else 0.0


def _body(x: float, y: float) -> Box:
    r = P.ROBOT_RADIUS
    return (x - r, y - r, x + r, y + r)


def place_labels(
    xy: Sequence[tuple[float, float]],
    texts: Sequence[str],
    fixed: Sequence[Box] = (),
    height: float = LABEL_HEIGHT_M,
) -> list[Box]:
    """A box for each robot's label (robots at ``xy``, in order), meeting none of ``fixed``,
    of the labels before it, nor any robot's body, where there is such a place."""
    n = len(xy)
    bodies = np.array([_body(x, y) for x, y in xy], dtype=np.float64).reshape(n, 4)
    taken = np.array(list(fixed), dtype=np.float64).reshape(len(fixed), 4)
    placed: list[Box] = []
    for i, ((x, y), text) in enumerate(zip(xy, texts, strict=True)):
        w, h = label_size(text, height)
        cands = np.array(_candidates(x, y, w, h))  # (k, 4)
        others = np.concatenate([taken, np.delete(bodies, i, axis=0)])  # (m, 4)
        # the area each candidate shares with each other box, summed: the first at 0 wins,
        # else the least (argmin: the first of equals, the order of _candidates)
        dx = np.minimum(cands[:, None, 2], others[None, :, 2]) - np.maximum(
            cands[:, None, 0], others[None, :, 0]
        )
        dy = np.minimum(cands[:, None, 3], others[None, :, 3]) - np.maximum(
            cands[:, None, 1], others[None, :, 1]
        )
        cost = (np.clip(dx, 0.0, None) * np.clip(dy, 0.0, None)).sum(axis=1)
        free = np.flatnonzero(cost == 0.0)
        k = int(free[0]) if len(free) else int(np.argmin(cost))
        c = cands[k]
        placed.append((float(c[0]), float(c[1]), float(c[2]), float(c[3])))
        taken = np.vstack([taken, cands[k]])
    return placed


def overlaps(boxes: Sequence[Box]) -> list[tuple[int, int]]:
    """The pairs of boxes that overlap (for tests and for the dashboard's own check)."""
    return [
        (i, j)
        for i in range(len(boxes))
        for j in range(i + 1, len(boxes))
        if _overlap(boxes[i], boxes[j]) > 0.0
    ]


def label_text(
    robot: int, truth: dict, agent: AgentState | None, alive: bool, responsive: bool
) -> str:
    """A robot's label: its id, and dead, lost, its flags, waiting for the operator."""
    text = f"R{robot}"
    if not alive:
        text += " ✝ dead"
    elif not responsive:
        text += " ? agent lost"
    elif agent is not None and agent.flags:
        text += " ⚑ " + ",".join(agent.flags)
    if truth.get("waiting_operator"):
        text += " (waiting)"
    return text
