"""Traffic rules between robots, judged on what the robots share over the radio.

Pure functions of this robot's estimate (a :class:`~robot_agent.localisation.ChainLocaliser`)
and its neighbours' latest :class:`~twin.protocol.wire.Peer` messages (their self-estimated
positions and controller states, which the 50 m radio delivers whether or not their ultrasound still
reaches this robot). The controller (robot_agent.controller) applies them; docs/model.md, "Traffic",
says why they cannot deadlock:

* the comm chain rule (:func:`chain_gap_m`): "each robot stays within 2m of its nearest
  neighbour with an unbroken communication link to the tunnel reference";
* right of way (:func:`homeward_ahead`): a robot heading home goes first; a robot heading out
  that meets one in its path yields by reversing (:func:`rear_clear` says whether it may);
* dead robots are obstacles the others pass where there is room (:func:`passing_y`); where
  there is none (:func:`barred_x`) the tunnel is barred and the robots wait for a person. So are
  living robots whose wheels no longer move them (``OBSTACLES``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from robot_agent.localisation import POTENTIAL_MARGIN_M
from twin.protocol import params as P
from twin.protocol.wire import Peer

DEAD = "dead"
#: Robots that will not get out of anyone's way: dead ones, living ones whose wheels no longer
#: move them (state ``immobile``, robot_agent.drive_watch), and those standing where they are
#: for a person (``wait_operator``: before a barred way, say). "Dead robots" below means all.
IMMOBILE = "immobile"
OBSTACLES = frozenset((DEAD, IMMOBILE, "wait_operator"))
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
#: An outgoing robot this near ahead in one's line that must give way makes this one give way too.
QUEUE_M = REAR_CLEAR_M + 0.1
#: A way back to the slot this near another robot's centre runs into it: two bodies.
RETREAT_BODY_M = 2.0 * P.ROBOT_RADIUS
#: A dead robot this far ahead (or nearer) and nearer a line than two bodies (plus 2 cm) bars it.
DEAD_AHEAD_M = 1.0
PASS_CLEAR_M = 2.0 * P.ROBOT_RADIUS + 0.02
#: Dead robots nearer each other than this along the corridor are abreast: passed together.
ABREAST_M = 2.0 * P.ROBOT_RADIUS + 0.02

_BX, _BY = P.BEACON_XY


#: the links ``chain_links = "staying"`` counts: robots on their way out or held on it (those
#: digging or heading home are about to leave, and a robot that came out to them loses its fix)
STAYING_LINKS = frozenset(("to_face",))


def peers_key(peers) -> tuple:
    """What a step's peer messages are, to tell whether they changed since the last step (they
    change at peer ticks only): equal messages compare equal, the same ones at once."""
    return tuple(peers), tuple(peers.values())


def chain_gap_m(loc, peers: Mapping[int, Peer], staying: bool = False) -> float:
    """Distance from this robot's estimate to its nearest neighbour with an unbroken link to the
    reference, judged on the positions robots share (their peer messages), not on what this
    robot still hears: the beacon, or a localised, living neighbour nearer the beacon than this
    robot (the links the localiser may use: no loop through robots further out). A robot whose
    neighbours' ultrasound no longer reaches it can thus drift out of what it hears and lose its
    fix, the failure the paper describes. ``staying``: only the beacon and robots in
    ``STAYING_LINKS`` are links (``RunConfig.chain_links``)."""
    x, y = loc.x, loc.y
    best2 = (x - _BX) ** 2 + (y - _BY) ** 2
    lim = math.sqrt(best2) - POTENTIAL_MARGIN_M
    lim2 = lim * lim if lim > 0.0 else -1.0
    for p in peers.values():
        if not p.localised or p.state == DEAD or (staying and p.state not in STAYING_LINKS):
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
    ``within_m``, or else the one an outgoing robot close ahead in this robot's line must give
    way to (and so on along a queue): that one cannot back away while this one stands behind
    it. None if there is none."""
    return _homeward_ahead(loc.x, loc.y, peers, within_m, set())


def _homeward_ahead(x, y, peers, within_m, seen: set) -> Peer | None:
    best, best_dx = None, within_m
    queue = []
    for p in peers.values():
        dx = p.x - x
        if not 0.0 < dx or abs(p.y - y) >= YIELD_DY_M:
            continue
        if p.state in HOMEWARD:
            if dx <= best_dx:
                best, best_dx = p, dx
        elif dx <= QUEUE_M and p.state not in OBSTACLES and p.robot not in seen:
            queue.append(p)
    if best is not None:
        return best
    for p in sorted(queue, key=lambda q: (q.x, q.robot)):
        seen.add(p.robot)
        other = _homeward_ahead(p.x, p.y, peers, within_m, seen)
        if other is not None:
            return other
    return None


def outgoing_close_ahead(
    loc, peers: Mapping[int, Peer], within_m: float = CLOSE_AHEAD_M
) -> Peer | None:
    """A living robot that is not heading home within ``within_m`` ahead, in this robot's line
    (closer than the spacing rule allows by far); None if there is none."""
    x, y = loc.x, loc.y
    for p in peers.values():
        if p.state in HOMEWARD or p.state in OBSTACLES:
            continue
        dx = p.x - x
        if 0.0 < dx <= within_m and abs(p.y - y) < YIELD_DY_M:
            return p
    return None


def retreat_clear(path, p: Peer, bodies) -> bool:
    """Does the way back to the slot (``path``, from where this robot stands) lead away from
    ``p``, coming home (never nearer it than this robot is now), and past none of ``bodies``
    (other robots' centres)? A way back past ``p`` would only meet it again; one through another
    robot's body waits for that robot, which may wait for this one: the wait-for cycle of model
    version 9's one deadlock (docs/model.md, "Traffic")."""
    x0, y0 = path[0]
    near = math.hypot(p.x - x0, p.y - y0) - 0.02
    clear2 = RETREAT_BODY_M * RETREAT_BODY_M
    for (ax, ay), (bx, by) in zip(path, path[1:], strict=False):
        n = max(1, int(math.hypot(bx - ax, by - ay) / 0.05))
        for k in range(1, n + 1):
            px, py = ax + (bx - ax) * k / n, ay + (by - ay) * k / n
            if math.hypot(px - p.x, py - p.y) < near:
                return False
            for qx, qy in bodies:
                if (px - qx) ** 2 + (py - qy) ** 2 < clear2:
                    return False
    return True


def rear_clear(loc, peers: Mapping[int, Peer]) -> bool:
    """No robot (alive or dead) within ``REAR_CLEAR_M`` behind this robot: it may reverse."""
    x, y = loc.x, loc.y
    for p in peers.values():
        dx = x - p.x
        if 0.0 < dx < REAR_CLEAR_M and abs(p.y - y) < 2.0 * P.ROBOT_RADIUS:
            return False
    return True


def _cluster(dead: list[Peer], first: Peer) -> list[Peer]:
    """The dead robots abreast of ``first`` (their bodies overlap it along the corridor)."""
    return [p for p in dead if abs(p.x - first.x) < ABREAST_M]


def _clears(y: float, cluster: list[Peer]) -> bool:
    return all(abs(p.y - y) >= PASS_CLEAR_M for p in cluster)


def _gap_lines(cluster: list[Peer], half_m: float) -> list[float]:
    """Lines between and beside the bodies of ``cluster`` within ``+-half_m``, nearest the
    axis first, that clear them all."""
    ys = sorted(q.y for q in cluster)
    cands = [0.5 * (a + b) for a, b in zip(ys, ys[1:], strict=False)]
    cands += [q.y + PASS_CLEAR_M for q in cluster] + [q.y - PASS_CLEAR_M for q in cluster]
    return sorted(
        (y for y in cands if -half_m <= y <= half_m and _clears(y, cluster)),
        key=lambda y: (abs(y), y),
    )


def passing_y(
    x: float, y_t: float, direction: float, half_m: float, peers: Mapping[int, Peer]
) -> float | None:
    """The lateral line to drive along instead of ``y_t`` to pass the dead robots within
    ``DEAD_AHEAD_M`` ahead of ``x`` in ``direction`` (+1 towards the face, -1 towards the zone):
    ``y_t`` itself when no dead robot is on it, else the corridor's edge (``+-half_m``, the
    centre line nearest a wall) on ``y_t``'s side (on the axis: the side of the nearest such
    robot with more room), or else the other, clear of every dead robot abreast of it. None
    when there is no such line: the corridor is barred there (:func:`barred_x`)."""
    dead = [p for p in peers.values() if p.state in OBSTACLES]
    ahead = sorted(
        (p for p in dead if -P.ROBOT_RADIUS < (p.x - x) * direction <= DEAD_AHEAD_M),
        key=lambda p: ((p.x - x) * direction, p.robot),
    )
    for p in ahead:
        if abs(p.y - y_t) >= PASS_CLEAR_M:
            continue
        cluster = _cluster(dead, p)
        if _clears(y_t, cluster):
            continue
        # its own lane's side first, so that two robots pass a dead one in the middle on
        # either side of it; on the axis, the side with more room
        if abs(y_t) > 0.01:
            first = math.copysign(half_m, y_t)
        else:
            first = -half_m if p.y > 0.0 else half_m
        for y in (first, -first):
            if _clears(y, cluster):
                return y
        lines = _gap_lines(cluster, half_m)
        return lines[0] if lines else None
    return y_t


def barred_x(peers: Mapping[int, Peer], half_m: float, x_from: float, x_to: float) -> float | None:
    """The nearest ``x`` between ``x_from`` and ``x_to`` (either order) at which dead robots
    abreast leave the corridor no line a living robot fits along (centre lines within
    ``+-half_m``), or None. Beyond it the tunnel cannot be reached: only a person can clear it."""
    dead = [p for p in peers.values() if p.state in OBSTACLES and p.x > 0.0]
    lo, hi = min(x_from, x_to), max(x_from, x_to)
    found = []
    for p in dead:
        if not lo <= p.x <= hi:
            continue
        cluster = _cluster(dead, p)
        if not (
            _clears(-half_m, cluster) or _clears(half_m, cluster) or _gap_lines(cluster, half_m)
        ):
            found.append(p.x)
    if not found:
        return None
    return min(found, key=lambda v: abs(v - x_from))


#: A passage beside dead robots: this far before and after their bodies a passing robot is on
#: its one line ...
PASSAGE_PAD_M = 0.35
#: ... and a robot waits its turn this far before the passage, on its own lane, so that one
#: coming out has room to get back to its lane before they meet (lanes 0.4 m apart).
PASSAGE_WAIT_M = 0.7
PASSAGE_LOOK_M = 1.5
OUTWARD = ("to_face", "leave_zone")


def narrow_passages(
    peers: Mapping[int, Peer], half_m: float, x_min: float
) -> list[tuple[float, float]]:
    """``(x_lo, x_hi)`` of each stretch of corridor beyond ``x_min`` where dead robots leave
    room for one line of traffic only (passable, :func:`passing_y`, but not two abreast),
    padded by ``PASSAGE_PAD_M``; stretches merged where a robot waiting for one would stand
    in the other (``PASSAGE_WAIT_M``): waits in a ring would be a cycle."""
    dead = [p for p in peers.values() if p.state in OBSTACLES and p.x > x_min]
    spans = []
    for p in dead:
        cluster = _cluster(dead, p)
        lines = [y for y in (-half_m, half_m) if _clears(y, cluster)] + _gap_lines(cluster, half_m)
        if not lines:
            continue  # barred, not narrow
        if max(lines) - min(lines) >= 2.0 * P.ROBOT_RADIUS + 0.02:
            continue  # two lines a body apart: room for two-way traffic
        xs = [q.x for q in cluster]
        spans.append((min(xs) - PASSAGE_PAD_M, max(xs) + PASSAGE_PAD_M))
    spans.sort()
    merged: list[tuple[float, float]] = []
    for lo, hi in spans:
        if merged and lo <= merged[-1][1] + PASSAGE_WAIT_M + 0.1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def passage_wait(
    x: float, direction: float, half_m: float, x_min: float, peers: Mapping[int, Peer]
) -> bool:
    """Must this robot, heading ``direction`` (+1 out, -1 home) at ``x``, wait before the next
    one-line passage (:func:`narrow_passages`)? One direction at a time through it, robots
    heading home first: a robot heading out waits while one heading home is inside or waiting
    at the far end; one heading home waits only while one heading out is inside. Waiting
    robots stand ``PASSAGE_WAIT_M`` short of it, so the one coming out passes them."""
    for lo, hi in narrow_passages(peers, half_m, x_min):
        start = lo if direction > 0.0 else hi
        d = (start - x) * direction
        if d < 0.0:
            if lo <= x <= hi:
                return False  # inside: carry on through
            continue  # behind this robot
        if d > PASSAGE_WAIT_M + 0.05:
            return False  # not there yet
        for p in peers.values():
            if p.state in OBSTACLES:
                continue
            inside = lo <= p.x <= hi
            if direction > 0.0:
                if p.state in HOMEWARD and (inside or hi < p.x <= hi + PASSAGE_LOOK_M):
                    return True
            elif p.state in OUTWARD and (inside or hi < p.x < x):
                # (one that has just come out, between the passage and this robot, is still
                # coming this way: waiting for it only while it is inside would let it step
                # out, meet this robot, back into the passage to give way, and so on)
                return True
        return False
    return False
