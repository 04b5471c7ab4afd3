"""The controller's zone traffic: the mouth, the aisle, the zone routes and the queue to leave.

A mixin of :class:`robot_agent.controller.Controller`, on the motion primitives (its base
:class:`~robot_agent.motion.Motion`): who may leave the zone and when (the mouth taken, a robot
coming home in the aisle, the passage beside a dead robot), where a returning robot waits,
stepping aside and reversing out of the way, and the routes planned around dead robots in the
zone (:mod:`robot_agent.zone_route`) and their following. docs/model.md, "Traffic", says why
these rules avoid deadlock.
"""

from __future__ import annotations

import math

from robot_agent import zone_route
from robot_agent.motion import TRAP_TRIES, ZONE_STOP_GAP, Motion
from robot_agent.states import AISLE_USERS, HOMEWARD, LEAVE_ZONE, STANDING, TO_FACE, ZONE_PARKED
from robot_agent.traffic import (
    OBSTACLES,
    PASSAGE_PAD_M,
    PASSAGE_WAIT_M,
    passage_wait,
    retreat_clear,
)
from twin.protocol import params as P
from twin.protocol.site import Layout
from twin.protocol.wire import Peer

AISLE_X = -0.15  # in front of the home slots, clear of parked robots and of the zone's front wall
MOUTH_X = 0.15  # past this a leaving robot is in the corridor
#: A dead robot this near (centres) leaves a robot that cannot get anywhere trapped, not queued.
TRAP_NEAR_M = 0.45
PARKED_X = -0.3  # a robot behind this line (x < -0.3) in the zone is at its slot, out of the way
MOUTH_CLEAR_X = 0.6  # robots nearer the mouth than this in the corridor block a departure
ZONE_ENTRY_X = 0.05  # below this a returning robot follows the zone route
ENTRY_WAIT_X = 0.4  # a returning robot waits here while the aisle is taken
AT_SLOT_M = 0.06  # a dead robot this near its own home slot is parked, out of everyone's way
QUEUE_TIE_M = 0.05  # two robots waiting at the mouth this close in x go by id
MEET_M = 0.5  # a robot leaving this near one coming home in the aisle goes back to its slot
V_ZONE = P.CRUISE_MPS
V_APPROACH_MIN = 0.03
WAYPOINT_TOL_M = 0.08
#: a yielding robot (backing no deeper than the controller's YIELD_MIN_X) then steps aside
#: along the aisle to here, clear of the mouth
ASIDE_Y = 0.6

_atan2 = math.atan2


class ZoneTraffic(Motion):
    """The zone's traffic rules and routes; mixed into the controller, which holds the state.

    What of the controller's state this mixin uses (beyond :class:`Motion`'s):
    """

    robot_id: int
    layout: Layout
    home: tuple[float, float]  # this robot's slot
    lane: float  # |y| of the lanes
    face_half: float  # |y| a robot's centre can reach at the face
    _zone_y: float  # |y| a route in the zone's aisle keeps within
    _goal: int  # where the current route leads (0: nowhere yet)
    _wp_i: int  # the waypoint of ``_wps`` being approached
    _leave_key: int | None  # since which peer tick this robot has waited to leave
    _leaving_since: dict[int, int]  # since which peer tick each other robot has
    _mouth_dead: frozenset[int]  # dead robots in the mouth or the aisle (``_mouth_passage``)
    _mouth_hi: float  # the end of the one-way passage they leave
    _route_dead: frozenset[int]  # the dead robots the zone route avoids
    _barred_key: frozenset[int] | None  # ``_mouth_barred``'s cache: for which dead robots
    _barred_val: bool  # and its answer
    _trapped_by: frozenset[int] | None  # the dead robots it is trapped among

    def _track_leavers(self, peers) -> None:
        """Since which peer tick each peer has been in ``leave_zone`` (first come, first out)."""
        since = self._leaving_since
        for j, p in peers.items():
            if p.state == LEAVE_ZONE:
                if j not in since:
                    since[j] = p.tick
            elif j in since:
                del since[j]

    def _zone_clear(self, x0: float, y0: float, peers) -> bool:
        """May a robot parked at ``(x0, y0)`` set off? Not while another robot moves in the zone's
        aisle or mouth, or is within ``MOUTH_CLEAR_X`` of the mouth in the corridor, or while
        a robot that has waited longer (ties: lower id) is also parked waiting to leave. A robot
        parked in the aisle (its slot out of reach: dead robots, or too little charge) stands in
        everyone's way: it goes before the robots waiting to leave and before those waiting at
        the mouth (they wait for it), after only those already on their way through."""
        mine, since, in_aisle = (self._leave_key, self.robot_id), self._leaving_since, x0 > PARKED_X
        short = in_aisle and not self._mouth_dead  # short of its slot (robot_agent.home_reserve)
        # a dead robot in the mouth or the aisle leaves one way through: one robot at a time
        # in it, and those coming home that wait at its end go first
        degraded, hi = bool(self._mouth_dead), self._mouth_hi
        clear_x, wait_x = (hi if degraded else MOUTH_CLEAR_X), hi + PASSAGE_WAIT_M
        mouth_d = math.hypot(x0 - ZONE_ENTRY_X, y0)
        for j, p in peers.items():
            if p.state in OBSTACLES or (in_aisle and j in since):
                continue
            x = p.x
            if short and p.state in HOMEWARD and x >= ZONE_ENTRY_X - QUEUE_TIE_M:
                continue  # it waits at the mouth for this one (``_aisle_taken``)
            if (
                in_aisle
                and x < 0.0
                and p.state not in HOMEWARD
                and (math.hypot(x - ZONE_ENTRY_X, p.y) > mouth_d)
            ):
                continue  # behind it in the aisle, on its way out: it waits for this one
            if (
                PARKED_X < x < clear_x
                and abs(p.y) <= self._zone_y + 0.2
                and not (degraded and x >= MOUTH_CLEAR_X and p.state == TO_FACE)
            ):
                # (one heading out beyond the mouth goes this robot's way: following it does not
                # meet it in the one-way stretch, and one held there by the chain rule waits for
                # this robot to come and extend the chain)
                return False
            if degraded and not in_aisle and p.state in HOMEWARD and hi <= x < wait_x + 0.15:
                # (one parked in the aisle is inside the one-way stretch as those coming home
                # see it: they wait outside for it, ``_waits_at_mouth``, so it goes first)
                return False
            if x <= PARKED_X and j in since and (since[j], j) < mine:
                return False
        return True

    def _trapped(self, loc, peers) -> bool:
        """Trapped among dead robots: ``TRAP_TRIES`` blocked attempts in a row got it nowhere
        (robot_agent.motion) with one within ``TRAP_NEAR_M``. Their bodies leave it no way out
        that it can find (a slalom between them too tight for its turns, a notch in the face
        beside one): only a person can free it, so it stands, out of the others' reckoning
        (they pass it as an obstacle or give up their trip), and waits for one. It tries again
        once the dead robots near it change (a person moved one, or another died there)."""
        if self.immobile or self._trapped_by is None and self._trap_tries < TRAP_TRIES:
            return False  # immobile, its wheels hold it (it keeps trying); or too few attempts
        x, y = loc.x, loc.y
        # which bodies, not in which of those states: one that flips between immobile and
        # standing for a person has not moved
        near = frozenset(
            j
            for j, p in peers.items()
            if p.state in OBSTACLES and (p.x - x) ** 2 + (p.y - y) ** 2 < TRAP_NEAR_M**2
        )
        if self._trapped_by is not None:
            if near == self._trapped_by:
                return True
            self._trapped_by, self._trap_tries = None, 0
        if self._trap_tries >= TRAP_TRIES and near:
            self._trapped_by = near
            return True
        return False

    def _all_standing(self, peers) -> bool:
        """Is every other robot of the swarm known (by its last peer message) to be dead,
        immobile or waiting for a person?"""
        others = [j for j in range(1, self.layout.n_robots + 1) if j != self.robot_id]
        return all(j in peers and peers[j].state in STANDING for j in others)

    def _step_aside(self, f, loc, other) -> tuple[float, float]:
        """Backed into the mouth and still in the way of ``other``: step aside along the aisle,
        away from its line, then leave again by the zone's route."""
        x, y = loc.x, loc.y
        self._goal = 0
        # away from the line it takes to its slot along the aisle
        hy = self.layout.home_slot(other.robot)[1]
        ty = (-ASIDE_Y if other.y >= y else ASIDE_Y) if hy == 0.0 else math.copysign(ASIDE_Y, -hy)
        desired = _atan2(ty - y, AISLE_X - x)
        return self._move(f, loc, desired, V_ZONE, False, False, ZONE_STOP_GAP)

    def _mouth_taken(self, loc, peers) -> bool:
        """With a dead robot in the mouth or the aisle: another living robot is between the
        slots and ``MOUTH_CLEAR_X`` (off its slot), or another robot coming home waits nearer
        the mouth (ties by id): one robot at a time through the one-way mouth."""
        x, me, hi = loc.x, self.robot_id, self._mouth_hi
        for j, p in peers.items():
            if p.state in OBSTACLES:
                continue
            if PARKED_X < p.x < hi:
                return True
            if (
                p.state in HOMEWARD
                and hi <= p.x < hi + PASSAGE_WAIT_M + 0.15
                and (p.x < x - QUEUE_TIE_M or (abs(p.x - x) <= QUEUE_TIE_M and j < me))
            ):
                return True
        return False

    def _waits_at_mouth(self, loc, p, peers) -> bool:
        """Does ``p``, coming home, wait outside the one-way mouth (``_mouth_taken`` as ``p``
        sees it, this robot included)? One that does not has taken the mouth: it has the way."""
        hi = self._mouth_hi
        wait_x = hi + PASSAGE_WAIT_M
        if not hi < p.x <= wait_x + 0.15:
            # (nearer the mouth it is on its way through: it has taken the mouth). It waits
            # wherever it stands in front of the mouth when it finds it taken: a robot that
            # turned for home there (at a face just beyond the mouth) waits short of wait_x.
            return False
        if PARKED_X < loc.x < hi:
            return True
        for j, q in peers.items():
            if j == p.robot or q.state in OBSTACLES:
                continue
            if PARKED_X < q.x < hi:
                return True
            if (
                q.state in HOMEWARD
                and hi <= q.x < hi + PASSAGE_WAIT_M + 0.15
                and (q.x < p.x - QUEUE_TIE_M or (abs(q.x - p.x) <= QUEUE_TIE_M and j < p.robot))
            ):
                return True
        return False

    def _waits_at_passage(self, loc, p, peers) -> bool:
        """Does ``p``, coming home, wait at a one-line passage (``passage_wait`` as ``p`` sees
        it, with this robot in it)?"""
        view = {j: q for j, q in peers.items() if j != p.robot}
        view[self.robot_id] = Peer(
            0, self.robot_id, loc.x, loc.y, loc.heading, True, 1, [], TO_FACE, [], 1.0
        )
        return passage_wait(p.x, -1.0, self.face_half, self._mouth_hi, view)

    def _waits_for_aisle(self, p, peers) -> bool:
        """Does ``p``, coming home, wait at the mouth for the aisle (``_aisle_taken`` as ``p``
        sees it)? This robot does not count: heading out, it is no aisle user."""
        if not ZONE_ENTRY_X - QUEUE_TIE_M <= p.x < ENTRY_WAIT_X + QUEUE_TIE_M:
            return False
        for j, q in peers.items():
            if j == p.robot:
                continue
            if PARKED_X < q.x < ZONE_ENTRY_X and self._uses_aisle(q.state):
                return True
            if q.state in HOMEWARD and ZONE_ENTRY_X <= q.x < p.x - QUEUE_TIE_M:
                return True
        return False

    def _retreat_clear(self, path, p, peers) -> bool:
        """:func:`robot_agent.traffic.retreat_clear` past the robots standing off their slots."""
        bodies = [(q.x, q.y) for j, q in peers.items() if j != p.robot and q.x > PARKED_X]
        return retreat_clear(path, p, bodies)

    def _homeward_in_aisle(self, x: float, y: float, peers):
        """A robot coming home in the zone's aisle or mouth, off its slot, near this one and
        between it and the mouth (they meet); None if none is."""
        mine = math.hypot(x - ZONE_ENTRY_X, y)
        for p in peers.values():
            if (
                p.state in HOMEWARD
                and PARKED_X < p.x < ZONE_ENTRY_X
                and math.hypot(p.x - x, p.y - y) < MEET_M
                and math.hypot(p.x - ZONE_ENTRY_X, p.y) <= mine + QUEUE_TIE_M
            ):
                return p
        return None

    def _uses_aisle(self, state: str) -> bool:
        """A robot in the aisle in ``state`` holds it: on its way through, or (no dead robots
        about) parked short of its slot to charge (robot_agent.home_reserve)."""
        return state in AISLE_USERS or (not self._mouth_dead and state in ZONE_PARKED)

    def _aisle_taken(self, loc, peers) -> bool:
        """Another robot is in the zone off its slot (in the aisle or the mouth) on its way
        through, or another robot coming home is ahead of this one at the mouth (nearer the zone
        by ``QUEUE_TIE_M``; within it, the lower id): one robot at a time in the aisle."""
        x, me = loc.x, self.robot_id
        for j, p in peers.items():  # an outgoing robot there is giving way, not taking the aisle
            if PARKED_X < p.x < ZONE_ENTRY_X and self._uses_aisle(p.state):
                return True
            if (
                p.state in HOMEWARD
                and ZONE_ENTRY_X <= p.x < ENTRY_WAIT_X
                and (p.x < x - QUEUE_TIE_M or (abs(p.x - x) <= QUEUE_TIE_M and j < me))
            ):
                return True
        return False

    def _mouth_barred(self) -> bool:
        """No way into the zone past the dead robots in its mouth (cached per set of them): a
        robot outside is cut off from home, and none inside can come out."""
        key = self._mouth_dead
        if self._barred_key != key:
            self._barred_key = key
            saved = self._route_dead
            start = (self._mouth_hi + PASSAGE_WAIT_M, self.lane)
            self._barred_val = self._route_in(start[0], start[1], self._peers) == []
            self._route_dead = saved
        return self._barred_val

    def _mouth_passage(self, peers) -> tuple[frozenset[int], float]:
        """Dead robots in the zone or its mouth (up to ``MOUTH_CLEAR_X`` into the corridor),
        other than those parked at their own slot, with those in the corridor that continue
        the narrow way they leave (each near enough the last that a robot waiting for one would
        stand in the other: traffic.PASSAGE_WAIT_M); and the end of
        that one-way passage (``MOUTH_CLEAR_X`` when there is none)."""
        lay, out, hi = self.layout, [], MOUTH_CLEAR_X
        rest = []
        for j, p in peers.items():
            if p.state not in OBSTACLES:
                continue
            hx, hy = lay.home_slot(j)
            if (p.x - hx) ** 2 + (p.y - hy) ** 2 <= AT_SLOT_M * AT_SLOT_M:
                continue
            if p.x <= MOUTH_CLEAR_X:
                out.append(j)
            else:
                rest.append((p.x, j))
        if not out:
            return frozenset(), hi
        for px, j in sorted(rest):  # (a wait short of it inside the mouth's would be a cycle)
            if px - PASSAGE_PAD_M > hi + PASSAGE_WAIT_M + 0.1:
                break
            out.append(j)
            hi = max(hi, px + PASSAGE_PAD_M)
        return frozenset(out), hi

    def _planned(self, x, y, goals, peers, side) -> list[tuple[float, float]] | None:
        """A route to the first reachable of ``goals`` round the dead robots, keeping out of
        every other home slot (a robot parked there now or on its way back to it: the route is
        planned once) (robot_agent.zone_route); None when none is reachable."""
        self._route_dead = dead = self._mouth_dead
        if not dead:
            return None
        lay, n = self.layout, self.layout.n_robots
        bodies = [
            (p.x, p.y, zone_route.BODY_CLEAR_M)
            for _, p in sorted(peers.items())
            if p.state in OBSTACLES and p.x < zone_route.CORRIDOR_REACH_M
        ]
        slots = [lay.home_slot(j) for j in range(1, n + 1) if j != self.robot_id]
        grids: dict[tuple, zone_route.Grid] = {}  # one per set of obstacles (most goals share)
        for goal in goals:
            kept = tuple(s for s in slots if s != goal)
            grid = grids.get(kept)
            if grid is None:
                obstacles = bodies + [(sx, sy, zone_route.PARKED_CLEAR_M) for sx, sy in kept]
                grid = grids[kept] = zone_route.Grid(lay, obstacles)
            wps = zone_route.plan(lay, (x, y), goal, grid.obstacles, side, grid)
            if wps is not None:
                return wps
        return None

    def _route_out(self, x: float, y: float, peers) -> list[tuple[float, float]]:
        if x >= 0.0:
            return []
        lane = self.lane
        # out on its lane before those waiting to come in (robot_agent.zone_route)
        hi = self._mouth_hi
        goals = [(hi + 0.3, -lane), (hi + 0.3, 0.0), (hi + 0.3, lane)]
        wps = self._planned(x, y, goals, peers, -1.0)
        if wps is not None:
            return wps
        if self._mouth_dead:
            return []  # no way out round them: the mouth is barred (_drive_out waits)
        wps = []
        if x < AISLE_X - 0.05:
            wps.append((AISLE_X, min(self._zone_y, max(-self._zone_y, y))))
        if x < AISLE_X + 0.05:
            wps.append((AISLE_X, -self.lane))
        wps.append((MOUTH_X, -self.lane))
        return wps

    def _route_in(self, x: float, y: float, peers) -> list[tuple[float, float]]:
        hx, hy = self.home
        # home, or the slot of a robot that died away from it, or the aisle's place nearest home
        # (charging works anywhere in the zone; parked in the aisle, it blocks it until charged)
        goals = [self.home] + [
            self.layout.home_slot(j)
            for j in sorted(self._mouth_dead)
            if j not in peers or peers[j].x > PARKED_X
        ]
        aisle = [(AISLE_X, k * 0.1) for k in range(-8, 9) if abs(k * 0.1) <= self._zone_y]
        goals += sorted(aisle, key=lambda p: (abs(p[1] - hy), p[1]))
        wps = self._planned(x, y, goals, peers, 1.0)
        if wps is not None:
            return wps
        if self._mouth_dead:
            if self.layout.in_zone(x + 0.12, y):
                return [(x, y)]  # nowhere to go round them: park (and charge) where it is
            return []  # the mouth is barred: _drive_home waits
        if x < AISLE_X - 0.05 and abs(y - hy) < 0.15:
            return [(hx, hy)]
        return [(AISLE_X, min(self._zone_y, max(-self._zone_y, y))), (AISLE_X, hy), (hx, hy)]

    def _follow(self, x: float, y: float, final_tol: float) -> tuple[float, float, bool]:
        """Heading and speed towards the current waypoint; ``done`` once the last is reached."""
        wps = self._wps
        assert wps is not None  # (followed only while on a route)
        last = len(wps) - 1
        while True:
            wx, wy = wps[self._wp_i]
            dx, dy = wx - x, wy - y
            d = math.sqrt(dx * dx + dy * dy)
            if self._wp_i == last:
                if d < final_tol:
                    return 0.0, 0.0, True
                return _atan2(dy, dx), min(V_ZONE, max(V_APPROACH_MIN, d)), False
            if d >= WAYPOINT_TOL_M:
                return _atan2(dy, dx), V_ZONE, False
            self._wp_i += 1
