"""The controller's trips: driving out to the face and home again along the corridor's lanes.

A mixin of :class:`robot_agent.controller.Controller`, on the zone's rules and the motion
primitives (its bases :class:`~robot_agent.zone_traffic.ZoneTraffic` and
:class:`~robot_agent.motion.Motion`): the lane or the axis to follow, the spacing rule and the
comm chain rule on the way out, giving way to robots coming home, the lost robot's way back on
odometry, and the entry into the zone on the way home.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from robot_agent.home_reserve import ReturnMeter
from robot_agent.motion import ZONE_STOP_GAP
from robot_agent.states import LEAVE_ZONE, PASSED, RETURN, TO_FACE
from robot_agent.traffic import (
    PASSAGE_WAIT_M,
    YIELD_M,
    YIELD_RELEASE_M,
    chain_gap_m,
    homeward_ahead,
    outgoing_close_ahead,
    passage_wait,
    passing_y,
    rear_clear,
)
from robot_agent.zone_traffic import (
    AISLE_X,
    ENTRY_WAIT_X,
    MOUTH_X,
    WAYPOINT_TOL_M,
    ZONE_ENTRY_X,
    ZoneTraffic,
)
from twin.protocol import params as P

LOOKAHEAD_M = 0.35
NOTCH_DY_M = 0.1  # in the dug area a robot heading home steers across no steeper than this
FACE_LEAD_M = 0.6
CLEAR_AHEAD_M = 2.0
V_CRUISE = P.CRUISE_MPS  # calibrated (twin.protocol.params)
V_LOST = 0.5 * P.CRUISE_MPS
HOME_TOL_M = 0.04
CHAIN_MARGIN_M = 0.15
YIELD_MIN_X = -0.1  # a yielding robot backs no deeper into the zone's mouth than this
SPACING_MARGIN_M = 0.10
SPACING_RELEASE_M = 0.15
AHEAD_DX = 0.05
NEIGHBOUR_MAX_AGE = 2  # steps a range-and-bearing receipt stays a current neighbour

_OUT, _HOME = 1, 2
_atan2 = math.atan2


class Trips(ZoneTraffic):
    """The drive out and the drive home; mixed into the controller, which holds the state.

    What of the controller's state this mixin uses (beyond :class:`ZoneTraffic`'s):
    """

    hold: str  # why forward motion was held this step ("" if it was not)
    at_home: bool
    barred: bool  # dead robots bar the corridor: the robot waits at its slot
    _stranded: bool  # it cannot even get home: it waits where it is
    _spacing_hold: bool
    staying_links: bool  # the chain rule counts only robots that stay (RunConfig.chain_links)
    _yielding: bool  # backing out of a homeward robot's path
    _departed: bool  # has set off from its slot
    _retreat: bool  # back to the slot: one coming home met in the aisle goes first
    _waited: int  # steps waited at the slot to leave
    need_charge: bool
    _meter: ReturnMeter  # the draw on the way home (robot_agent.home_reserve)
    _short_stop: bool  # its slot out of reach: it charges in the aisle first

    if TYPE_CHECKING:  # the controller's

        def _begin(self, task: str) -> str: ...

    def _drive_out(self, f, loc, task: str, peers) -> tuple[float, float]:
        x, y = loc.x, loc.y
        if self._goal != _OUT:
            self._goal = _OUT
            self._wp_i = 0
            self._wps = self._route_out(x, y, peers)
            self.at_home = False
        ahead2 = ahead2_out = math.inf  # nearest robot further along; of those, not homeward
        for j, (dx, dy, seen) in loc.neighbours.items():
            if f.tick - seen > NEIGHBOUR_MAX_AGE:
                continue
            if dx > AHEAD_DX and x + dx > 0.0:  # in the zone, collision avoidance suffices
                d2 = dx * dx + dy * dy
                if d2 < ahead2:
                    ahead2 = d2
                p = peers.get(j)
                if d2 < ahead2_out and (p is None or p.state not in PASSED):
                    ahead2_out = d2
        limit = P.SPACING_DISTANCE + (SPACING_RELEASE_M if self._spacing_hold else SPACING_MARGIN_M)
        # A robot heading home is not one this robot follows: it comes towards it and passes,
        # and the right of way decides their meeting (below). Holding for it too is what made a
        # wait-for cycle at the zone's mouth: it waits for the aisle, which robots leaving behind
        # this one block.
        near = ahead2_out < limit * limit and x >= MOUTH_X
        spacing = self._spacing_hold = near
        chain = (
            task == TO_FACE
            and chain_gap_m(loc, peers, self.staying_links) >= P.CHAIN_DISTANCE - CHAIN_MARGIN_M
        )
        if chain and self._all_standing(peers):
            # held by the chain rule with no robot left that could come and extend the chain
            # (all dead, immobile or waiting for a person): nothing more to dig from here
            return self._give_up_trip()
        self.hold = "spacing" if spacing else ("chain" if chain else "")
        # one direction at a time beside dead robots (robot_agent.traffic.passage_wait)
        passage = x > MOUTH_X and passage_wait(x, 1.0, self.face_half, self._mouth_hi, peers)
        if passage:
            self.hold = "passage"
        cmd = self._give_way_out(f, loc, x, task, peers)
        if cmd is not None:
            return cmd
        cmd = self._retreat_or_leave(f, loc, x, y, task, peers)
        if cmd is not None:
            return cmd
        return self._route_lane_face(f, loc, x, y, task, peers, ahead2, passage)

    def _give_way_out(self, f, loc, x: float, task: str, peers) -> tuple[float, float] | None:
        """Right of way and spacing on the way out: a command to back off or step aside, or
        None to drive on."""
        if not (task == TO_FACE or (self._departed and x > ZONE_ENTRY_X)):
            return None
        # right of way: a robot heading home goes first; this one backs out of its path
        other = homeward_ahead(loc, peers, YIELD_RELEASE_M if self._yielding else YIELD_M)
        if other is not None and self._mouth_dead and self._waits_at_mouth(loc, other, peers):
            other = None  # it waits outside the one-way mouth for this robot to come out
        if other is not None and self._waits_for_aisle(other, peers):
            other = None  # it waits at the mouth for the aisle, which this robot frees
        if other is not None and self._waits_at_passage(loc, other, peers):
            other = None  # it waits at a one-line passage for this robot to come out
        self._yielding = other is not None
        if other is not None:
            self.hold = "yield"
            self._update_blocked(f, loc, 0.0, True, False)
            # the homeward lane is +y: give way towards -y unless it comes the other way
            y_t = -self.lane if other.y > -0.5 * self.lane else self.lane
            if x > YIELD_MIN_X and rear_clear(loc, peers):
                return self._reverse(loc, y_t)
            if x < MOUTH_X:
                return self._step_aside(f, loc, other)
            return 0.0, 0.0
        ahead = outgoing_close_ahead(loc, peers)
        if ahead is not None and rear_clear(loc, peers):
            # "maintain a distance greater than 1m": a robot that has come this close (one it
            # could not hear, a degraded emitter) backs off, making room if the one ahead
            # must give way
            self.hold = "spacing"
            self._update_blocked(f, loc, 0.0, True, False)
            if x > YIELD_MIN_X:
                return self._reverse(loc, -self.lane)
            return self._step_aside(f, loc, ahead)
        return None

    def _retreat_or_leave(
        self, f, loc, x: float, y: float, task: str, peers
    ) -> tuple[float, float] | None:
        """Back to the slot when one coming home has the aisle, and the wait to leave the zone:
        a command while retreating, or None to go on out."""
        met = (
            not self._retreat
            and (task == TO_FACE or self._departed)
            and x < ZONE_ENTRY_X
            and self._homeward_in_aisle(x, y, peers)
        )
        if met:
            # set off as one coming home entered the aisle (each before seeing the other's
            # message), or stepped aside into it: the one coming home has the right of way;
            # back to the slot, out of the aisle, and leave again from there, unless the way
            # back runs past it or through another robot's body (then on out: the one coming
            # home waits at its slot's turn-in for this one)
            wps = self._route_in(x, y, peers)
            if wps and self._retreat_clear([(x, y), *wps], met, peers):
                if task == LEAVE_ZONE:  # (it keeps its place in the queue to leave)
                    self._departed, self._waited = False, 0
                else:
                    self._begin(LEAVE_ZONE)
                self._retreat, self._goal = True, _OUT
                self._wps, self._wp_i = wps, 0
        if self._retreat:
            desired, v_goal, done = self._follow(x, y, HOME_TOL_M)
            if not done:
                self.hold = "zone"
                return self._move(f, loc, desired, v_goal, False, False, ZONE_STOP_GAP)
            self._retreat, self._goal, self._waited = False, 0, 0  # a new route out, later
            return 0.0, 0.0
        if task == LEAVE_ZONE and not self._departed:
            self._waited += 1
            # wait at the slot, turned towards the aisle, with fresh peer messages in hand
            # (wherever it parked: its slot, or a place in the aisle when dead robots took it)
            if x < 0.0 and (self._waited <= P.PEER_EVERY or not self._zone_clear(x, y, peers)):
                self.hold = "zone"
            else:
                self._departed = True
        return None

    def _route_lane_face(
        self, f, loc, x: float, y: float, task: str, peers, ahead2: float, passage: bool
    ) -> tuple[float, float]:
        """The route out of the zone, then the outgoing lane (round dead robots) and the face."""
        if self._wps and x > MOUTH_X:  # already in the corridor (e.g. pushed there)
            self._wps = None
        if (self._wps or x < 0.0) and self._mouth_dead != self._route_dead:
            self._wps, self._wp_i = self._route_out(x, y, peers), 0  # one died on the way
        elif self._replan and self._wps:
            # pushed off the route (round a parked robot), its straight line to the next
            # waypoint may cut a wall's corner: plan again from where it is
            self._wps, self._wp_i = self._route_out(x, y, peers), 0
        self._replan = False
        if self._mouth_dead and (x < 0.0 and not self._wps or x > 0.0 and self._mouth_barred()):
            self._stranded = True  # dead robots bar the mouth: wait for a person
            self.hold = "barred"
            return 0.0, 0.0
        if self._wps:
            desired, v_goal, done = self._follow(x, y, WAYPOINT_TOL_M)
            if done:
                self._wps = None
            return self._move(f, loc, desired, v_goal, bool(self.hold), False, ZONE_STOP_GAP)
        x_soil = self.layout.x_soil
        y_t: float | None  # None: dead robots leave no way past them
        if x >= x_soil - FACE_LEAD_M and ahead2 > CLEAR_AHEAD_M * CLEAR_AHEAD_M:
            # a dead robot barring the way along the axis: dig an outer row instead
            face_y = passing_y(x, self.face_y, 1.0, self.face_half, peers)
            if face_y is None:
                return self._give_up_trip()
            y_t = self.face_y = face_y
        else:
            y_t = self.lane if self._bypass_m > 0.0 else -self.lane
            if not passage:  # waiting for a passage: on the lane, out of the way
                y_t = passing_y(x, y_t, 1.0, self.face_half, peers)  # pass a dead robot
            if y_t is None:
                return self._give_up_trip()
        face_mode = task == TO_FACE and x >= x_soil - FACE_LEAD_M
        desired = _atan2(y_t - y, LOOKAHEAD_M)
        return self._move(f, loc, desired, V_CRUISE, bool(self.hold), face_mode)

    def _short_of_slot(self, f, x: float, y: float) -> bool:
        """Stop short of the slot (robot_agent.home_reserve)? Once decided, until charged."""
        assert self._wps is not None
        if not self._short_stop and self._meter.out_of_reach(f.battery, [(x, y), *self._wps]):
            self._short_stop = self.need_charge = True
        return self._short_stop

    def _give_up_trip(self) -> tuple[float, float]:
        """Dead robots abreast leave no way to the face: go home and wait for a person."""
        self.barred = True
        self.hold = "barred"
        self._begin(RETURN)
        return 0.0, 0.0

    def _drive_home(self, f, loc, lost: bool, peers) -> tuple[float, float]:
        x, y = loc.x, loc.y
        if self._goal != _HOME:
            self._goal = _HOME
            self._wps = None
        dead, wait_x = self._mouth_dead, self._mouth_hi + PASSAGE_WAIT_M
        # A dead robot in the mouth or the aisle leaves one way through: wait on the lane,
        # out of the way of those coming out, until the mouth is free, then take it.
        waiting = (
            bool(dead)
            and self._wps is None
            and self._mouth_hi < x <= wait_x + 0.1
            and self._mouth_taken(loc, peers)
        )  # (inside it already, it goes on)
        entry_x = ZONE_ENTRY_X if not dead or x > wait_x + 0.1 else wait_x
        if self._wps is None and (x > entry_x or waiting):
            # right of way: a robot heading home keeps its lane (others yield), except to pass
            # a dead robot
            y_t = passing_y(x, self.lane, -1.0, self.face_half, peers)
            if y_t is None:  # dead robots abreast bar the way home: wait here for a person
                self._stranded = True  # (whatever a passage before them would have it do)
                self.hold = "barred"
                return 0.0, 0.0
            passage = passage_wait(x, -1.0, self.face_half, self._mouth_hi, peers)
            if passage:
                y_t = self.lane
            dy = y_t - y
            if x > self.layout.x_soil - P.BLOCK_SIZE:  # out of the dug notch first, then across
                dy = max(-NOTCH_DY_M, min(NOTCH_DY_M, dy))
            desired = _atan2(dy, -LOOKAHEAD_M)
            # one robot at a time in the zone's aisle: wait at the mouth while it is taken
            hold = x < wait_x if waiting else x < ENTRY_WAIT_X and self._aisle_taken(loc, peers)
            self.hold = "zone" if hold else "passage" if passage else ""
            hold = hold or passage
            return self._move(f, loc, desired, V_LOST if lost else V_CRUISE, hold, False)
        if self._wps is None or dead != self._route_dead or self._replan:
            self._wps = self._route_in(x, y, peers)
            self._wp_i = 0
            if not dead and self._wps and self._short_of_slot(f, x, y):
                # its own draw says the slot is out of reach: charge at the aisle's nearest place
                self._wps = [(min(x, AISLE_X), max(-self._zone_y, min(self._zone_y, y)))]
        self._replan = False
        if not self._wps:
            self._stranded = True  # dead robots bar the mouth: wait here for a person
            self.hold = "barred"
            return 0.0, 0.0
        desired, v_goal, done = self._follow(x, y, HOME_TOL_M)
        if done:
            self.at_home = True
            self._blocked = 0
            return 0.0, 0.0
        self.hold = ""
        return self._move(f, loc, desired, v_goal, False, False, ZONE_STOP_GAP)
