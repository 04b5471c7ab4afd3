"""Traffic rules between robots, judged on what the robots share over the radio.

Pure functions of this robot's estimate (a :class:`~robot_agent.localisation.ChainLocaliser`)
and its neighbours' latest :class:`~twin.wire.Peer` messages (their self-estimated positions and
controller states, which the 50 m radio delivers whether or not their ultrasound still reaches
this robot). The controller (robot_agent.controller) applies them; docs/model.md, "Traffic",
says why they cannot deadlock:

* the comm chain rule (:func:`chain_gap_m`): "each robot stays within 2m of its nearest
  neighbour with an unbroken communication link to the tunnel reference";
* right of way (:func:`homeward_ahead`): a robot heading home goes first; a robot heading out
  that meets one in its path yields by reversing (:func:`rear_clear` says whether it may);
* dead robots are obstacles the others pass where there is room (:func:`passing_y`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from robot_agent.localisation import POTENTIAL_MARGIN_M
from twin import params as P
from twin.wire import Peer

DEAD = "dead"
HOMEWARD = ("return", "lost")  # states of a robot on its way back to the zone
#: A robot heading home this far ahead (or nearer) and within ``YIELD_DY_M`` of this robot's
#: line is in its path: two bodies (0.21 m) plus a little room to turn.
YIELD_M = 0.45
YIELD_RELEASE_M = 0.6
YIELD_DY_M = 0.3
#: An outgoing robot this close ahead in one's line is far inside the spacing rule's 1 m.
CLOSE_AHEAD_M = 0.45
#: Reversing stops when a robot is this close behind (no rear proximity sensors: shared positions).
REAR_CLEAR_M = 0.35
#: A dead robot this far ahead (or nearer) and nearer a line than two bodies (plus 2 cm) bars it.
DEAD_AHEAD_M = 1.0
PASS_CLEAR_M = 2.0 * P.ROBOT_RADIUS + 0.02

_BX, _BY = P.BEACON_XY


def chain_gap_m(loc, peers: Mapping[int, Peer]) -> float:
    """Distance from this robot's estimate to its nearest neighbour with an unbroken link to the
    reference, judged on the positions robots share (their peer messages), not on what this
    robot still hears: the beacon, or a localised, living neighbour nearer the beacon than this
    robot (the links the localiser may use: no loop through robots further out). A robot whose
    neighbours' ultrasound no longer reaches it can thus drift out of what it hears and lose its
    fix, the failure the paper describes."""
    x, y = loc.x, loc.y
    best2 = (x - _BX) ** 2 + (y - _BY) ** 2
    lim = math.sqrt(best2) - POTENTIAL_MARGIN_M
    lim2 = lim * lim if lim > 0.0 else -1.0
    for p in peers.values():
        if not p.localised or p.state == DEAD:
            continue
        px, py = p.x, p.y
        if (px - _BX) ** 2 + (py - _BY) ** 2 >= lim2:
            continue
        d2 = (px - x) ** 2 + (py - y) ** 2
        if d2 < best2:
            best2 = d2
    return math.sqrt(best2)


def homeward_ahead(loc, peers: Mapping[int, Peer], within_m: float = YIELD_M) -> Peer | None:
    """The nearest robot heading home ahead of this (outgoing) robot and in its path, within
    ``within_m``; None if there is none."""
    x, y = loc.x, loc.y
    best, best_dx = None, within_m
    for p in peers.values():
        if p.state not in HOMEWARD:
            continue
        dx = p.x - x
        if 0.0 < dx <= best_dx and abs(p.y - y) < YIELD_DY_M:
            best, best_dx = p, dx
    return best


def outgoing_close_ahead(loc, peers: Mapping[int, Peer],
                         within_m: float = CLOSE_AHEAD_M) -> Peer | None:
    """A living robot that is not heading home within ``within_m`` ahead, in this robot's line
    (closer than the spacing rule allows by far); None if there is none."""
    x, y = loc.x, loc.y
    for p in peers.values():
        if p.state in HOMEWARD or p.state == DEAD:
            continue
        dx = p.x - x
        if 0.0 < dx <= within_m and abs(p.y - y) < YIELD_DY_M:
            return p
    return None


def rear_clear(loc, peers: Mapping[int, Peer]) -> bool:
    """No robot (alive or dead) within ``REAR_CLEAR_M`` behind this robot: it may reverse."""
    x, y = loc.x, loc.y
    for p in peers.values():
        dx = x - p.x
        if 0.0 < dx < REAR_CLEAR_M and abs(p.y - y) < 2.0 * P.ROBOT_RADIUS:
            return False
    return True


def passing_y(x: float, y_t: float, direction: float, half_m: float,
              peers: Mapping[int, Peer]) -> float:
    """The lateral line to drive along instead of ``y_t`` to pass the dead robots within
    ``DEAD_AHEAD_M`` ahead of ``x`` in ``direction`` (+1 towards the face, -1 towards the zone):
    ``y_t`` itself when no dead robot is on it, else the corridor's edge (``+-half_m``, the
    centre line nearest a wall) on the side of the dead robot with more room."""
    for p in peers.values():
        if p.state != DEAD:
            continue
        ahead = (p.x - x) * direction
        if -P.ROBOT_RADIUS < ahead <= DEAD_AHEAD_M and abs(p.y - y_t) < PASS_CLEAR_M:
            y_t = -half_m if p.y > 0.0 else half_m
            if abs(p.y - y_t) < PASS_CLEAR_M:  # no room that side: the other, or none
                y_t = -y_t
    return y_t
