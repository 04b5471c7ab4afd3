"""The motion layer of the controller: collision avoidance and the drive primitives.

"Each robot performs collision avoidance for any object within 0.5m and ±90°": rays that hit
within the robot's swept width ahead limit its forward speed (it stops ``STOP_GAP`` short); hits
ahead or brushing a side add a repulsive heading offset. Heading errors above ``SPIN_RAD`` are
turned in place (both wheels), moderate ones by a pivot on one wheel, small ones while driving
both wheels, so PFDDR's one-wheel and two-wheel arrays both see data. A robot that wants to move
yet makes no progress for a few seconds is "blocked" and tries another lane or face target,
first backing off a little when something ahead leaves it no room to advance.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from twin.protocol import params as P

if TYPE_CHECKING:
    from twin.protocol.wire import Peer

SPIN_RAD = 1.0
SPIN_KEEP_RAD = 2.6  # above this heading error a turn in place keeps its direction
PIVOT_RAD = 0.35
SETTLE_RAD = 0.15  # below this a robot that may not advance stands still
K_HEADING = 3.0  # rad/s per rad
SPIN_WHEEL = 0.7 * P.V_MAX
PIVOT_WHEEL = 0.6 * P.V_MAX
HALF_BASE = 0.5 * P.WHEEL_BASE
# --- collision avoidance -----------------------------------------------------------------------
STOP_GAP = 0.10
ZONE_STOP_GAP = 0.03  # the aisle is 0.045 m from the zone's front wall
FACE_STOP_GAP = 0.04  # < TOOL_REACH: the soil face must be reachable
SWEEP_HALF = P.ROBOT_RADIUS + 0.01
SIDE_GAP = 0.06
AVOID_TURN_RAD = 0.6
CORNER_PY = 0.03  # a blocking hit further off the robot's axis than this is at a corner
SIDE_TURN_RAD = 0.3
BLOCKED_S = 3.0
BLOCKED_MOVE_M = 0.12  # more than the estimate's jitter far from the beacon
BYPASS_M = 1.0
BACKOFF_M = 0.15  # a blocked robot obstructed ahead backs off this far before it tries again
OBSTRUCTED_M = 0.03  # obstructed: something ahead within this of its stop distance
BACKOFF_MPS = 0.3 * P.V_MAX
REAR_FREE_M = 0.3  # and stops backing off with a robot this near behind it
V_REVERSE = 0.3 * P.V_MAX
REVERSE_TURN_RAD = 0.6
REVERSE_K = 3.0  # rad per m of lateral offset while reversing
#: Trapped: this many blocked attempts in a row (each ``BLOCKED_S`` and more, with a lane switch,
#: a new face row or a back-off between them) without getting ``TRAP_MOVE_M`` from where the
#: first began (more than the estimate's jitter and a back-off together).
TRAP_TRIES = 5
TRAP_MOVE_M = 0.25
_RAYS = tuple((math.cos(a), math.sin(a), abs(a) <= math.radians(60.0)) for a in P.PROXIMITY_ANGLES)
_R = P.ROBOT_RADIUS
_R2 = _R * _R
_PI = math.pi
_TAU = 2.0 * math.pi


def wheels_from(v: float, w: float) -> tuple[float, float]:
    """Differential drive: (v, omega) -> wheel speeds, scaled together into [-V_MAX, V_MAX]."""
    left = v - w * HALF_BASE
    right = v + w * HALF_BASE
    m = max(abs(left), abs(right))
    if m > P.V_MAX:
        k = P.V_MAX / m
        left *= k
        right *= k
    return left, right


class Motion:
    """Mixin of :class:`robot_agent.controller.Controller`: its motion primitives.

    The controller holds the state (set in its ``__init__``); what of it this mixin uses:
    """

    _peers: Mapping[int, Peer]  # this step's latest peer message of each other robot
    _wps: list[tuple[float, float]] | None  # the zone route being followed (zone_traffic)
    face_y: float  # the lateral target at the face
    _anchor: tuple[float, float]  # where the current blocked count began
    _blocked: int  # steps without progress
    _block_limit: int  # steps without progress that make the robot blocked
    _bypass_m: float  # distance left on the other lane
    _backoff_m: float  # distance left to back off
    _replan: bool  # blocked on a zone route: plan it again
    _spin_dir: int  # direction of a turn in place (0: none)
    _trap_tries: int  # blocked attempts in a row that got nowhere
    _trap_anchor: tuple[float, float]  # where the first of them began
    immobile: bool  # robot_agent.drive_watch's verdict on its own wheels

    if TYPE_CHECKING:  # the controller's

        def _draw_block_limit(self) -> int: ...

        def _draw_face_y(self) -> float: ...

    def _move(self, f, loc, desired, v_goal, hold, face_mode, gap=STOP_GAP):
        """Collision avoidance and the motion primitives; returns wheel speeds."""
        clear = math.inf
        block_py = 0.0
        side = 0.0
        prox = f.proximity_m
        for i in range(7):
            r = prox[i]
            if r >= P.AVOID_DISTANCE:
                continue
            c, s, front = _RAYS[i]
            px = (_R + r) * c
            py = (_R + r) * s
            apy = py if py >= 0.0 else -py
            if front and apy < SWEEP_HALF:
                cl = px - math.sqrt(_R2 - apy * apy) if apy < _R else px
                if cl < clear:
                    clear = cl
                    block_py = py
            elif apy - _R < SIDE_GAP:
                push = (SIDE_GAP - (apy - _R)) / SIDE_GAP
                side += -push if py > 0.0 else push
        offset = SIDE_TURN_RAD * max(-1.0, min(1.0, side))
        if face_mode:
            gap = FACE_STOP_GAP
        v_lim = P.V_MAX * max(0.0, min(1.0, (clear - gap) / (P.AVOID_DISTANCE - gap)))
        if v_lim > 0.0 and clear < P.AVOID_DISTANCE and not face_mode:
            # steer round while moving
            k = AVOID_TURN_RAD * (1.0 - clear / P.AVOID_DISTANCE)
            offset += k if block_py < -0.01 else -k  # keep right unless blocked on the right
        elif v_lim <= 0.0 and not hold and not face_mode and abs(block_py) > CORNER_PY:
            # cannot advance, the obstacle off to one side (a soil corner, a robot's flank):
            # turn away from it; one dead ahead is a robot the traffic rules move
            offset += AVOID_TURN_RAD if block_py < 0.0 else -AVOID_TURN_RAD
        if self._backoff_m > 0.0:
            wl, wr = f.wheel_mps
            self._backoff_m -= abs(0.5 * (wl + wr)) * P.DT
            if hold or not self._rear_free(loc):
                self._backoff_m = 0.0
            else:
                self._update_blocked(f, loc, 0.0, True, face_mode)
                return -BACKOFF_MPS, -BACKOFF_MPS
        v = 0.0 if hold else min(v_goal, v_lim)
        e = (desired + offset - loc.heading + _PI) % _TAU - _PI
        ae = e if e >= 0.0 else -e
        wheels = self._primitive(e, ae, v, v_lim, hold)
        self._update_blocked(f, loc, v_goal, hold, face_mode, clear - gap < OBSTRUCTED_M)
        return wheels

    def _rear_free(self, loc) -> bool:
        """No robot (shared positions: no rear rays) within ``REAR_FREE_M`` behind the body."""
        c, s = math.cos(loc.heading), math.sin(loc.heading)
        for p in self._peers.values():
            dx, dy = p.x - loc.x, p.y - loc.y
            along = dx * c + dy * s
            if -REAR_FREE_M < along < 0.0 and abs(dy * c - dx * s) < 2.0 * _R:
                return False
        return True

    def _primitive(self, e: float, ae: float, v: float, v_lim: float, hold: bool):
        if ae > SPIN_RAD:
            # near +-pi the sign of the error flickers with heading noise: keep turning one way
            if self._spin_dir == 0 or ae < SPIN_KEEP_RAD:
                self._spin_dir = 1 if e > 0.0 else -1
            w = SPIN_WHEEL * self._spin_dir
            return -w, w
        self._spin_dir = 0
        if ae > PIVOT_RAD:
            if not hold and v > 0.0 and v_lim >= 0.5 * PIVOT_WHEEL:
                return (0.0, PIVOT_WHEEL) if e > 0.0 else (PIVOT_WHEEL, 0.0)
            w = min(SPIN_WHEEL, K_HEADING * ae * HALF_BASE)
            return (-w, w) if e > 0.0 else (w, -w)
        if v <= 0.0 and ae < SETTLE_RAD:
            return 0.0, 0.0
        return wheels_from(v, K_HEADING * e)

    def _update_blocked(
        self, f, loc, v_goal: float, hold: bool, face_mode: bool, obstructed: bool = False
    ) -> None:
        """Blocked: wanting to move, not held by a rule, yet no ``BLOCKED_MOVE_M`` of progress in
        ``BLOCKED_S`` (+ a random share, to break symmetric stand-offs). Then: at the face, try
        another lateral target; in the corridor, switch lanes for ``BYPASS_M`` (or back); and,
        ``obstructed`` (something ahead leaves no room to advance), first back off
        ``BACKOFF_M``: wedged against a body or a soil corner, a robot cannot turn its way out
        (the side rays' repulsion cancels the turn)."""
        wl, wr = f.wheel_mps
        if self._bypass_m > 0.0:
            self._bypass_m -= abs(0.5 * (wl + wr)) * P.DT
        x, y = loc.x, loc.y
        ax, ay = self._anchor
        dx, dy = x - ax, y - ay
        if self._trap_tries:
            tx, ty = self._trap_anchor
            if (x - tx) ** 2 + (y - ty) ** 2 > TRAP_MOVE_M**2:
                self._trap_tries = 0  # it got away: the attempts begin again
        if hold or v_goal <= 0.0 or dx * dx + dy * dy > BLOCKED_MOVE_M**2:
            self._anchor = (x, y)
            self._blocked = 0
            return
        self._blocked += 1
        if self._blocked >= self._block_limit:
            self._anchor = (x, y)
            self._blocked = 0
            self._block_limit = self._draw_block_limit()
            if not self.immobile:  # (its own wheels held it: the attempt says nothing of
                # the bodies around it, robot_agent.zone_traffic ``_trapped``)
                if not self._trap_tries:
                    self._trap_anchor = (x, y)
                self._trap_tries += 1
            if obstructed:
                self._backoff_m = BACKOFF_M
            if self._wps:
                self._replan = True  # on a zone route: plan the route again from here
                return
            if face_mode:
                self.face_y = self._draw_face_y()
            else:
                self._bypass_m = 0.0 if self._bypass_m > 0.0 else BYPASS_M

    def _reverse(self, loc, y_t: float) -> tuple[float, float]:
        """Back away along the corridor, drifting towards the lane at ``y_t`` (a robot facing
        the face that backs up with its nose turned to +y moves towards -y)."""
        want = max(-REVERSE_TURN_RAD, min(REVERSE_TURN_RAD, REVERSE_K * (loc.y - y_t)))
        e = (want - loc.heading + math.pi) % (2.0 * math.pi) - math.pi
        if abs(e) > 0.5 * math.pi:  # facing the zone: driving forward backs away from the face
            return wheels_from(
                V_REVERSE,
                K_HEADING * ((math.pi - loc.heading + math.pi) % (2.0 * math.pi) - math.pi),
            )
        return wheels_from(-V_REVERSE, K_HEADING * e)
