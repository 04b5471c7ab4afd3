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

from robot_agent.diagnostics import ToolCheck
from robot_agent.home_reserve import ReturnMeter
from robot_agent.motion import (  # noqa: F401  (wheels_from is part of this API)
    _R,
    BLOCKED_S,
    wheels_from,
)
from robot_agent.states import (  # noqa: F401  (the state names are part of this API)
    DEAD,
    DEPOSIT,
    EXCAVATE,
    LEAVE_ZONE,
    LOST,
    MAINTENANCE,
    MOVING,
    RECHARGE,
    RETURN,
    STATES,
    TO_FACE,
    WAIT_OPERATOR,
)
from robot_agent.traffic import (  # noqa: F401  (IMMOBILE: a state of this API)
    IMMOBILE,
    barred_x,
    peers_key,
)
from robot_agent.trips import Trips
from robot_agent.zone_traffic import MOUTH_CLEAR_X, MOUTH_X
from twin.protocol import params as P
from twin.protocol import site
from twin.protocol.config import RunConfig

# --- navigation ---------------------------------------------------------------------------------
LANE_Y = 0.2  # lanes at -LANE_Y (out) and +LANE_Y (return); nearer the axis in narrow corridors
AXIS_Y = 0.0  # the tunnel axis: a robot heading to the face approaches along it
# --- rules ---------------------------------------------------------------------------------------
FULL = 1.0 - 1e-6  # the world removes a block only once all its mass is dug
EMPTY = 0.01
CHARGED = 0.999
DEPOSIT_RETRY = 50


class Controller(Trips):
    """State machine and motion of one robot.

    Its mixins are a chain, each the base of the next: :class:`~robot_agent.motion.Motion`,
    :class:`~robot_agent.zone_traffic.ZoneTraffic` (which drives by ``Motion``'s primitives) and
    :class:`~robot_agent.trips.Trips` (which applies both). This class holds the state; each
    mixin declares the part of it that it uses.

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
        # robot_agent.home_reserve: the draw on the way home, and a stop short of the slot
        self._meter = ReturnMeter()
        self._short_stop = False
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
        self._mouth_seen: tuple = ()  # the peer messages ``_mouth_dead`` was judged on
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
        self.staying_links = config.chain_links == "staying"  # robot_agent.traffic.chain_gap_m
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
        if self.task == RETURN:
            self._meter.add(f.power, f.wheel_mps)
        self._peers = peers
        key = peers_key(peers)
        if key != self._mouth_seen:  # (the messages change at peer ticks only)
            self._mouth_seen = key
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
        self._meter.reset()
        # a new task begins a new row of attempts: those of the last trip (on loaded wheels
        # failing, say) say nothing of the way out of where this one starts
        self._trap_tries, self._trapped_by = 0, None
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
        if self._short_stop:  # charged in the aisle (robot_agent.home_reserve): on to the slot
            self._short_stop, self._wps = False, None
            return self._begin(RETURN)  # (or, with nothing to be serviced for, back to work)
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
