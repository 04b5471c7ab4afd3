"""The tunnelling controller: the paper's state machine (Fig. 1B) and its priority rules.

"Each robot begins in a demarcated charging and maintenance zone [...] It will then move into a
defined tunnel corridor [...] and head along the tunnel axis [...] into the excavation zone [...]
until it encounters a soil face, at which point it will enter an excavation state and remove a
single block of soil [...] The robot will then carry the soil back to the recharging and
maintenance area, where it is assumed to be deposited."

States: ``leave_zone -> to_face -> excavate -> return -> deposit -> (recharge) -> (maintenance |
wait_operator) -> leave_zone``, plus ``lost`` (no comm chain) and ``dead``. "Avoiding
collisions, maintaining an unbroken communication chain, and returning to the recharging/
maintenance area when needed will take priority over the basic excavation algorithm":

1. dead frame: all zero; the world servicing the robot: stand still;
2. return when the battery is at or below 30 %, when PFDDR has flagged a subsystem, or on an
   operator recall (then charge to 100 %, get serviced, wait at the home slot);
3. collision avoidance, always: the ray hits ahead within the robot's swept width limit the
   forward speed (stop ``STOP_GAP`` short), hits ahead or brushing a side add a repulsive
   heading offset. Walls parallel to the corridor (always within 0.5 m of the +-90 rays in a
   0.8 m corridor) are neither in the swept width nor close enough to repel;
4. comm chain rule (``to_face``): the robot holds when its nearest neighbour with an unbroken
   link to the reference (the beacon, or a localised neighbour nearer the beacon), judged on the
   positions robots share, is ``CHAIN_DISTANCE - CHAIN_MARGIN_M`` away (:func:`chain_gap_m`);
5. spacing rule (``leave_zone``, ``to_face``): the robot waits while it detects a robot further
   along the tunnel (world-frame dx > 0 from heading and bearing) within ``SPACING_DISTANCE``
   (plus a margin for the 10 % range error, with hysteresis);
6. an unlocalised robot in the corridor is ``lost``: it stops advancing and heads back towards
   the zone on odometry until it re-acquires the chain.

Navigation (our choices): lanes keep outgoing robots at y = -0.2 and returning ones at y = +0.2
so they pass; in the zone the route runs along an aisle in front of the home slots (``AISLE_X``)
to the slot. From ``FACE_LEAD_M`` before the excavation zone a ``to_face`` robot with nobody
ahead within ``CLEAR_AHEAD_M`` steers to the tunnel axis ("head along the tunnel axis [...] until
it encounters a soil face"), or to an outer row when a dead robot bars the axis. The traffic
rules between robots (right of way, yielding, dead robots, the chain rule on shared positions)
are ``robot_agent.traffic``'s; docs/model.md, "Traffic", says why they avoid deadlock. Heading
errors above ``SPIN_RAD`` are turned in place (both wheels), moderate ones by a pivot on one
wheel, small ones while driving both wheels. A robot
that makes no progress for a few seconds switches lanes for ``BYPASS_M`` (or back; at the face
it draws a new lateral target).
"""

from __future__ import annotations

import math

from robot_agent import zone_route
from robot_agent.diagnostics import ToolCheck
from robot_agent.motion import (  # noqa: F401  (wheels_from is part of this API)
    _R,
    BLOCKED_S,
    K_HEADING,
    TRAP_TRIES,
    ZONE_STOP_GAP,
    Motion,
    wheels_from,
)
from robot_agent.traffic import (
    IMMOBILE,
    OBSTACLES,
    PASSAGE_PAD_M,
    PASSAGE_WAIT_M,
    YIELD_M,
    YIELD_RELEASE_M,
    barred_x,
    chain_gap_m,
    homeward_ahead,
    outgoing_close_ahead,
    passage_wait,
    passing_y,
    rear_clear,
)
from twin.protocol import params as P
from twin.protocol import site
from twin.protocol.config import RunConfig
from twin.protocol.wire import Peer

LEAVE_ZONE = "leave_zone"
TO_FACE = "to_face"
EXCAVATE = "excavate"
RETURN = "return"
DEPOSIT = "deposit"
RECHARGE = "recharge"
MAINTENANCE = "maintenance"
WAIT_OPERATOR = "wait_operator"
LOST = "lost"
DEAD = "dead"
#: IMMOBILE (robot_agent.traffic) is reported instead of a travelling state by a robot whose
#: wheels no longer move it (robot_agent.drive_watch): the others pass it as an obstacle
MOVING = (LEAVE_ZONE, TO_FACE, RETURN, LOST)  # the states in which a robot drives somewhere
STATES = (
    LEAVE_ZONE,
    TO_FACE,
    EXCAVATE,
    RETURN,
    DEPOSIT,
    RECHARGE,
    MAINTENANCE,
    WAIT_OPERATOR,
    LOST,
    DEAD,
    IMMOBILE,
)
HOMEWARD = (RETURN, LOST)  # states of a robot on its way back to the zone
#: robots the spacing rule does not follow: those coming towards it, and obstacles it passes
PASSED = (RETURN, LOST, DEAD, IMMOBILE, WAIT_OPERATOR)
#: robots that will not come and extend the comm chain of a robot held by it
STANDING = (DEAD, IMMOBILE, WAIT_OPERATOR)
AISLE_USERS = (RETURN, LOST, LEAVE_ZONE)  # robots on their way through the zone's aisle

# --- navigation ---------------------------------------------------------------------------------
LANE_Y = 0.2  # lanes at -LANE_Y (out) and +LANE_Y (return); nearer the axis in narrow corridors
AISLE_X = -0.15  # in front of the home slots, clear of parked robots and of the zone's front wall
MOUTH_X = 0.15  # past this a leaving robot is in the corridor
#: A dead robot this near (centres) leaves a robot that cannot get anywhere trapped, not queued.
TRAP_NEAR_M = 0.45
PARKED_X = -0.3  # a robot behind this line (x < -0.3) in the zone is at its slot, out of the way
MOUTH_CLEAR_X = 0.6  # robots nearer the mouth than this in the corridor block a departure
ZONE_ENTRY_X = 0.05  # below this a returning robot follows the zone route
ENTRY_WAIT_X = 0.4  # a returning robot waits here while the aisle is taken
#: A returning robot plans its way in from here when a dead robot lies in the mouth or the aisle
AT_SLOT_M = 0.06  # a dead robot this near its own home slot is parked, out of everyone's way
QUEUE_TIE_M = 0.05  # two robots waiting at the mouth this close in x go by id
MEET_M = 0.5  # a robot leaving this near one coming home in the aisle goes back to its slot
LOOKAHEAD_M = 0.35
AXIS_Y = 0.0  # the tunnel axis: a robot heading to the face approaches along it
NOTCH_DY_M = 0.1  # in the dug area a robot heading home steers across no steeper than this
FACE_LEAD_M = 0.6
CLEAR_AHEAD_M = 2.0
V_CRUISE = P.CRUISE_MPS  # calibrated (twin.protocol.params)
V_ZONE = P.CRUISE_MPS
V_LOST = 0.5 * P.CRUISE_MPS
V_APPROACH_MIN = 0.03
WAYPOINT_TOL_M = 0.08
HOME_TOL_M = 0.04
# --- rules ---------------------------------------------------------------------------------------
CHAIN_MARGIN_M = 0.15
YIELD_MIN_X = -0.1  # a yielding robot backs no deeper into the zone's mouth than this
ASIDE_Y = 0.6  # and then steps aside along the aisle to here, clear of the mouth
V_REVERSE = 0.3 * P.V_MAX
REVERSE_TURN_RAD = 0.6
REVERSE_K = 3.0  # rad per m of lateral offset while reversing
SPACING_MARGIN_M = 0.10
SPACING_RELEASE_M = 0.15
AHEAD_DX = 0.05
NEIGHBOUR_MAX_AGE = 2  # steps a range-and-bearing receipt stays a current neighbour
FULL = 1.0 - 1e-6  # the world removes a block only once all its mass is dug
EMPTY = 0.01
CHARGED = 0.999
DEPOSIT_RETRY = 50

_OUT, _HOME = 1, 2
_atan2 = math.atan2


class Controller(Motion):
    """State machine and motion of one robot.

    Args:
        robot_id: the robot (1-based; picks its home slot).
        config: the run (site dimensions).
        rng: the agent's generator (per-trip lateral targets, bypass delays).
    """

    def __init__(self, robot_id: int, config: RunConfig, rng):
        self.robot_id = robot_id
        self.layout = site.layout(config.robots, config.tunnel_width_m, config.soil_length_m)
        self.home = self.layout.home_slot(robot_id)
        self.face_half = max(0.0, self.layout.half_width - _R - 0.02)
        self.lane = min(LANE_Y, self.face_half)
        self._zone_y = self.layout.zone_half_width - 0.2
        self.rng = rng
        self.task = LEAVE_ZONE
        self.need_charge = False
        self.hold = ""  # why forward motion was held this step: "spacing", "chain" or ""
        self.at_home = False
        self.face_y = AXIS_Y
        self._goal = 0
        self._wps: list[tuple[float, float]] | None = None
        self._wp_i = 0
        self._spacing_hold = False
        self._yielding = False  # backing out of a homeward robot's path (robot_agent.traffic)
        self._blocked = 0
        self._anchor = (0.0, 0.0)
        self._block_limit = self._draw_block_limit()
        self._bypass_m = 0.0
        self._backoff_m = 0.0  # robot_agent.motion: backing off when blocked
        self._replan = False  # robot_agent.motion: blocked on a zone route, plan it again
        # robot_agent.motion counts blocked attempts in a row that got nowhere; with dead robots
        # around, the robot is trapped among them (``_trapped_by``: which, as it last saw them)
        self._trap_tries = 0
        self._trap_anchor = (0.0, 0.0)
        self._trapped_by: frozenset | None = None
        self.immobile = False  # robot_agent.drive_watch's verdict on its own wheels (the agent's)
        self._deposit_tick = -(10**9)
        self._departed = False
        self._retreat = False  # back to the slot: one coming home met in the aisle goes first
        self._spin_dir = 0
        self._waited = 0
        self._leave_key: int | None = None
        self._leaving_since: dict[int, int] = {}
        self._route_dead: frozenset[int] = frozenset()  # dead robots the zone route avoids
        # Dead robots bar the corridor (robot_agent.traffic.barred_x): the trip is given up and
        # the robot waits at its slot for a person to clear the tunnel; ``_stranded``: it
        # cannot even get home, and waits where it is.
        self.barred = False
        self._stranded = False
        self._peers: dict = {}
        # dead robots in the zone's mouth or aisle (and those in the corridor next to them),
        # and the end of the one-way passage they leave: one robot at a time through it
        self._mouth_dead: frozenset[int] = frozenset()
        self._mouth_hi = MOUTH_CLEAR_X
        self._barred_key: frozenset[int] | None = None
        self._barred_val = False
        # periodic self-diagnosis: a dig-tool check at the slot (robot_agent.diagnostics)
        self.check = ToolCheck() if config.diagnostics == "periodic" else None
        self.checking = False  # this step's excavate command is a tool check

    def _draw_face_y(self) -> float:
        return float(self.rng.uniform(-self.face_half, self.face_half))

    def _draw_block_limit(self) -> int:
        return round((BLOCKED_S + float(self.rng.uniform(0.0, 1.0))) / P.DT)

    # --- state machine ----------------------------------------------------------------------

    def step(self, f, loc, flags, peers) -> tuple[float, float, bool, bool, bool, str]:
        """One control step: ``(wheel_l, wheel_r, excavate, deposit, charge, state)``.

        Args:
            f: this step's sensor frame.
            loc: the localiser, already updated with ``f``.
            flags: subsystems PFDDR has flagged.
            peers: latest peer message of each other robot.
        """
        if not f.alive:
            self.task = DEAD
            return 0.0, 0.0, False, False, False, DEAD
        if self.task == DEAD:  # revived (never in the paper's runs): go home first
            self._begin(RETURN)
        if f.battery <= P.LOW_BATTERY:
            self.need_charge = True
        self._peers = peers
        self._mouth_dead, self._mouth_hi = self._mouth_passage(peers)
        must_return = self.need_charge or bool(flags) or f.recall or self.barred
        task = self.task = self._transition(f, loc, flags, must_return)
        self.hold = ""
        self.checking = False
        charge = self.need_charge and f.battery < CHARGED
        if f.maintenance:  # the world is servicing this robot: it cannot move or dig
            if self.check is not None:
                self.check.abort()
            return 0.0, 0.0, False, False, charge, MAINTENANCE
        if task == EXCAVATE:
            return 0.0, 0.0, True, False, False, EXCAVATE
        if task == DEPOSIT:
            self._deposit_tick = f.tick
            return 0.0, 0.0, False, True, False, DEPOSIT
        if task == RECHARGE:
            if self.check is not None:
                self.checking = self.check.dig(f.tick)
                return 0.0, 0.0, self.checking, False, True, RECHARGE
            return 0.0, 0.0, False, False, True, RECHARGE
        if task == MAINTENANCE or task == WAIT_OPERATOR:
            return 0.0, 0.0, False, False, charge, task
        self._track_leavers(peers)
        if task == LEAVE_ZONE and self._leave_key is None:  # tick of my first such peer message
            self._leave_key = -(-f.tick // P.PEER_EVERY) * P.PEER_EVERY
        lost = not loc.localised and loc.x > 0.0
        self._stranded = False
        if self._trapped(loc, peers):
            self.hold = "trapped"
            return 0.0, 0.0, False, False, False, WAIT_OPERATOR
        if task == RETURN or lost:
            left, right = self._drive_home(f, loc, lost, peers)
        else:
            left, right = self._drive_out(f, loc, task, peers)
        if self._stranded:
            return 0.0, 0.0, False, False, False, WAIT_OPERATOR
        return left, right, False, False, False, LOST if lost else task

    def _begin(self, task: str) -> str:
        if task == LEAVE_ZONE:
            self.face_y = AXIS_Y  # "head along the tunnel axis [...] until it encounters a soil
            # face"
            self._departed = False
            self._waited = 0
            self._leave_key = None
        self.at_home = False
        self._retreat = False
        self.task = task
        return task

    def _transition(self, f, loc, flags, must_return: bool) -> str:
        task = self.task
        if task == LEAVE_ZONE or task == TO_FACE:
            if must_return:
                return self._begin(RETURN)
            if task == LEAVE_ZONE:
                return TO_FACE if loc.x > MOUTH_X else task
            if f.payload >= FULL:  # the last dig of a block filled it as the block went
                return self._begin(RETURN)
            if f.tool_contact:
                return EXCAVATE
            return task
        if task == EXCAVATE:
            if f.payload >= FULL or must_return:
                return self._begin(RETURN)
            if not f.tool_contact and not f.excavating:
                return TO_FACE  # the block is gone (or the robot was pushed): find the face
            return task
        if task == RETURN:
            if self.at_home:
                return self._after_home(f, flags)
            if not must_return and f.payload < EMPTY:  # e.g. a recall was withdrawn
                return self._begin(LEAVE_ZONE if loc.x < MOUTH_X else TO_FACE)
            return task
        if task == DEPOSIT:
            return self._after_home(f, flags)
        if task == RECHARGE:
            check = self.check
            if check is not None and check.running:
                return task
            if check is not None and not self.need_charge:  # parked for a check only: done
                return self._after_home(f, flags)
            return self._after_home(f, flags) if f.battery >= CHARGED else task
        # MAINTENANCE, WAIT_OPERATOR: parked until serviced and released
        if flags or f.waiting_operator or f.recall:
            return WAIT_OPERATOR if f.waiting_operator or not flags else MAINTENANCE
        return self._after_home(f, flags)

    def _after_home(self, f, flags) -> str:
        """What a robot parked at its home slot does next."""
        if f.payload >= EMPTY and f.tick - self._deposit_tick >= DEPOSIT_RETRY:
            return DEPOSIT
        if self.need_charge:
            if f.battery < CHARGED:
                return RECHARGE
            self.need_charge = False
        if flags:
            return WAIT_OPERATOR if f.waiting_operator else MAINTENANCE
        if f.recall:
            return WAIT_OPERATOR
        if self.barred:
            if barred_x(self._peers, self.face_half, 0.0, self.layout.x_end) is not None:
                return WAIT_OPERATOR
            self.barred = False  # cleared (a robot revived, say): back to work
        if self.check is not None and self.check.due(f.tick):
            return RECHARGE  # a tool check is due: run it at the slot, charging meanwhile
        return self._begin(LEAVE_ZONE)

    # --- routes -------------------------------------------------------------------------------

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
        parked in the aisle (dead robots put its slot out of reach) stands in everyone's way:
        it goes before the robots waiting to leave and before those waiting outside the one-way
        mouth (they wait for it), after only those already on their way through."""
        mine = (self._leave_key, self.robot_id)
        since = self._leaving_since
        in_aisle = x0 > PARKED_X
        # a dead robot in the mouth or the aisle leaves one way through: one robot at a time
        # in it, and those coming home that wait at its end go first
        degraded, hi = bool(self._mouth_dead), self._mouth_hi
        clear_x = hi if degraded else MOUTH_CLEAR_X
        wait_x = hi + PASSAGE_WAIT_M
        mouth_d = math.hypot(x0 - ZONE_ENTRY_X, y0)
        for j, p in peers.items():
            if p.state in OBSTACLES or (in_aisle and j in since):
                continue
            x = p.x
            if in_aisle and x < 0.0 and p.state not in HOMEWARD and (
                math.hypot(x - ZONE_ENTRY_X, p.y) > mouth_d
            ):
                continue  # behind it in the aisle, on its way out: it waits for this one
            if PARKED_X < x < clear_x and abs(p.y) <= self._zone_y + 0.2 and not (
                degraded and x >= MOUTH_CLEAR_X and p.state == TO_FACE
            ):
                # (one heading out beyond the mouth goes this robot's way: following it does not
                # meet it in the one-way stretch, and one held there by the chain rule waits for
                # this robot to come and extend the chain)
                return False
            if degraded and p.state in HOMEWARD and hi <= x < wait_x + 0.15 and (
                not in_aisle or x < wait_x - 0.1
            ):
                return False
            if x <= PARKED_X and j in since and (since[j], j) < mine:
                return False
        return True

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
        chain = task == TO_FACE and chain_gap_m(loc, peers) >= P.CHAIN_DISTANCE - CHAIN_MARGIN_M
        if chain and self._all_standing(peers):
            # held by the chain rule with no robot left that could come and extend the chain
            # (all dead, immobile or waiting for a person): nothing more to dig from here
            return self._give_up_trip()
        self.hold = "spacing" if spacing else ("chain" if chain else "")
        # one direction at a time beside dead robots (robot_agent.traffic.passage_wait)
        passage = x > MOUTH_X and passage_wait(x, 1.0, self.face_half, self._mouth_hi, peers)
        if passage:
            self.hold = "passage"
        if task == TO_FACE or (self._departed and x > ZONE_ENTRY_X):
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
        met = (not self._retreat and (task == TO_FACE or self._departed) and x < ZONE_ENTRY_X
               and self._homeward_in_aisle(x, y, peers))
        if met:
            # set off as one coming home entered the aisle (each before seeing the other's
            # message), or stepped aside into it: the one coming home has the right of way;
            # back to the slot, out of the aisle, and leave again from there, unless the way
            # back runs past it (then on out: it waits at its slot's turn-in for this one)
            wps = self._route_in(x, y, peers)
            if wps and self._retreat_clear([(x, y), *wps], met):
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

    def _trapped(self, loc, peers) -> bool:
        """Trapped among dead robots: ``TRAP_TRIES`` blocked attempts in a row got it nowhere
        (robot_agent.motion) with one within ``TRAP_NEAR_M``. Their bodies leave it no way out
        that it can find (a slalom between them too tight for its turns, a notch in the face
        beside one): only a person can free it, so it stands, out of the others' reckoning
        (they pass it as an obstacle or give up their trip), and waits for one. It tries again
        once the dead robots near it change (a person moved one, or another died there)."""
        if self.immobile:
            return False  # its own wheels hold it: it keeps trying, as the paper's robots do
        x, y = loc.x, loc.y
        # which bodies, not in which of those states: one that flips between immobile and
        # standing for a person has not moved
        near = frozenset(
            j for j, p in peers.items()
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

    def _give_up_trip(self) -> tuple[float, float]:
        """Dead robots abreast leave no way to the face: go home and wait for a person."""
        self.barred = True
        self.hold = "barred"
        self._begin(RETURN)
        return 0.0, 0.0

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

    def _reverse(self, loc, y_t: float) -> tuple[float, float]:
        """Back away along the corridor, drifting towards the lane at ``y_t`` (a robot facing
        the face that backs up with its nose turned to +y moves towards -y)."""
        want = max(-REVERSE_TURN_RAD, min(REVERSE_TURN_RAD, REVERSE_K * (loc.y - y_t)))
        e = (want - loc.heading + math.pi) % (2.0 * math.pi) - math.pi
        if abs(e) > 0.5 * math.pi:  # facing the zone: driving forward backs away from the face
            return wheels_from(V_REVERSE, K_HEADING * ((math.pi - loc.heading + math.pi)
                                                      % (2.0 * math.pi) - math.pi))
        return wheels_from(-V_REVERSE, K_HEADING * e)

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
            if p.state in HOMEWARD and hi <= p.x < hi + PASSAGE_WAIT_M + 0.15 and (
                p.x < x - QUEUE_TIE_M or (abs(p.x - x) <= QUEUE_TIE_M and j < me)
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
            if q.state in HOMEWARD and hi <= q.x < hi + PASSAGE_WAIT_M + 0.15 and (
                q.x < p.x - QUEUE_TIE_M or (abs(q.x - p.x) <= QUEUE_TIE_M and j < p.robot)
            ):
                return True
        return False

    def _waits_at_passage(self, loc, p, peers) -> bool:
        """Does ``p``, coming home, wait at a one-line passage (``passage_wait`` as ``p`` sees
        it, with this robot in it)?"""
        view = {j: q for j, q in peers.items() if j != p.robot}
        view[self.robot_id] = Peer(0, self.robot_id, loc.x, loc.y, loc.heading, True, 1, [],
                                   TO_FACE, [], 1.0)
        return passage_wait(p.x, -1.0, self.face_half, self._mouth_hi, view)

    def _waits_for_aisle(self, p, peers) -> bool:
        """Does ``p``, coming home, wait at the mouth for the aisle (``_aisle_taken`` as ``p``
        sees it)? This robot does not count: heading out, it is no aisle user."""
        if not ZONE_ENTRY_X - QUEUE_TIE_M <= p.x < ENTRY_WAIT_X + QUEUE_TIE_M:
            return False
        for j, q in peers.items():
            if j == p.robot:
                continue
            if PARKED_X < q.x < ZONE_ENTRY_X and q.state in AISLE_USERS:
                return True
            if q.state in HOMEWARD and ZONE_ENTRY_X <= q.x < p.x - QUEUE_TIE_M:
                return True
        return False

    def _retreat_clear(self, path, p) -> bool:
        """Does the way back to the slot lead away from ``p``, coming home (never nearer it
        than this robot is now)? A way back past it would only meet it again."""
        x0, y0 = path[0]
        near = math.hypot(p.x - x0, p.y - y0) - 0.02
        for (ax, ay), (bx, by) in zip(path, path[1:], strict=False):
            n = max(1, int(math.hypot(bx - ax, by - ay) / 0.05))
            for k in range(1, n + 1):
                if math.hypot(ax + (bx - ax) * k / n - p.x, ay + (by - ay) * k / n - p.y) < near:
                    return False
        return True

    def _homeward_in_aisle(self, x: float, y: float, peers):
        """A robot coming home in the zone's aisle or mouth, off its slot, near this one and
        between it and the mouth (they meet); None if none is."""
        mine = math.hypot(x - ZONE_ENTRY_X, y)
        for p in peers.values():
            if (p.state in HOMEWARD and PARKED_X < p.x < ZONE_ENTRY_X
                    and math.hypot(p.x - x, p.y - y) < MEET_M
                    and math.hypot(p.x - ZONE_ENTRY_X, p.y) <= mine + QUEUE_TIE_M):
                return p
        return None

    def _aisle_taken(self, loc, peers) -> bool:
        """Another robot is in the zone off its slot (in the aisle or the mouth) on its way
        through, or another robot coming home is ahead of this one at the mouth (nearer the zone
        by ``QUEUE_TIE_M``; within it, the lower id): one robot at a time in the aisle."""
        x, me = loc.x, self.robot_id
        for j, p in peers.items():  # an outgoing robot there is giving way, not taking the aisle
            if PARKED_X < p.x < ZONE_ENTRY_X and p.state in AISLE_USERS:
                return True
            if p.state in HOMEWARD and ZONE_ENTRY_X <= p.x < ENTRY_WAIT_X and (
                p.x < x - QUEUE_TIE_M or (abs(p.x - x) <= QUEUE_TIE_M and j < me)
            ):
                return True
        return False

    def _drive_home(self, f, loc, lost: bool, peers) -> tuple[float, float]:
        x, y = loc.x, loc.y
        if self._goal != _HOME:
            self._goal = _HOME
            self._wps = None
        dead, wait_x = self._mouth_dead, self._mouth_hi + PASSAGE_WAIT_M
        # A dead robot in the mouth or the aisle leaves one way through: wait on the lane,
        # out of the way of those coming out, until the mouth is free, then take it.
        waiting = bool(dead) and self._wps is None and self._mouth_hi < x <= wait_x + 0.1 \
            and self._mouth_taken(loc, peers)  # (inside it already, it goes on)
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
            hold = (x < wait_x if waiting
                    else x < ENTRY_WAIT_X and self._aisle_taken(loc, peers))
            self.hold = "zone" if hold else "passage" if passage else ""
            hold = hold or passage
            return self._move(f, loc, desired, V_LOST if lost else V_CRUISE, hold, False)
        if self._wps is None or dead != self._route_dead or self._replan:
            self._wps = self._route_in(x, y, peers)
            self._wp_i = 0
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
        bodies = [(p.x, p.y, zone_route.BODY_CLEAR_M) for _, p in sorted(peers.items())
                  if p.state in OBSTACLES and p.x < zone_route.CORRIDOR_REACH_M]
        slots = [lay.home_slot(j) for j in range(1, n + 1) if j != self.robot_id]
        for goal in goals:
            obstacles = bodies + [(sx, sy, zone_route.PARKED_CLEAR_M) for sx, sy in slots
                                  if (sx, sy) != goal]
            wps = zone_route.plan(lay, (x, y), goal, obstacles, side)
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
        # home, or else the slot of a robot that died away from it, or a place in the aisle
        # nearest home (charging works anywhere in the zone; parked in the aisle, a robot
        # blocks it only until it is charged and leaves)
        goals = [self.home] + [self.layout.home_slot(j) for j in sorted(self._mouth_dead)
                               if j not in peers or peers[j].x > PARKED_X]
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
