"""Self-localisation through the range-and-bearing comm_chain to the reference beacon.

"Robots localise with respect to a known reference point at the entrance [...] and must maintain
an unbroken communications chain with a known reference point in order to localise." A robot
knows only its sensor frame and its neighbours' peer messages:

* heading: the IMU (``frame.heading_rad``);
* prediction: odometry from the encoder wheel speeds, each control step;
* fix: every range-and-bearing receipt ``[emitter, r, b]`` from a *reference* gives a candidate
  position ``p_ref - R(heading) (r cos b, r sin b)``. References are the beacon (known position,
  0 hops) and neighbours whose last peer message says they are localised. Candidates are
  weighted by ``1 / ((r^2 + eps) (hops + 1))`` (near and short-chained references are better)
  and the estimate moves ``FIX_GAIN`` of the way to their mean each step: a complementary filter
  that trusts odometry at high frequency and the chain at low frequency;
* two-way links (``RunConfig.fix_links = "two_way"``, the default): a reference counts only
  if it also hears this robot (the beacon's reply, a neighbour's ``heard`` list), so a robot
  whose own emitter has faded below its neighbours' distance loses its fix;
* hops = 1 + the fewest hops among the references used; localised = a fix within the last
  ``FIX_TIMEOUT_S`` (1 s). An unlocalised robot reports hops ``HOPS_CAP`` and is no reference.

Loop safety: a neighbour is a reference only if its advertised position is nearer the beacon
than this robot's own estimate by ``POTENTIAL_MARGIN_M``. Distance to the beacon is then a
potential that strictly decreases along every link in use, so two robots can never localise off
each other (no count-to-infinity), whatever the order in which they lose the beacon. In a
straight tunnel the chain grows outwards from the entrance anyway. The references used also give
``upstream_m``, the distance to the nearest one heard (telemetry; the controller's comm chain
rule judges shared positions instead: ``robot_agent.traffic.chain_gap_m``).

The module also keeps a smoothed world-frame offset to every robot heard (``neighbours``), for
the spacing rule: single readings carry 10 % range and ~0.1 rad bearing noise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from twin.protocol import params as P
from twin.protocol.wire import Peer, SenseFrame

HOPS_CAP = 255  # the wire's maximum: "no link to the reference"
FIX_GAIN = 0.05  # share of the innovation applied per control step (time constant 0.2 s)
FIX_TIMEOUT_S = 1.0
FIX_TIMEOUT_STEPS = round(FIX_TIMEOUT_S / P.DT)
RANGE_EPS = 0.01  # m^2, keeps the weight of a reference at r ~ 0 finite
POTENTIAL_MARGIN_M = 0.05
NEIGHBOUR_GAIN = 0.1  # exponential smoothing of neighbour offsets per step
NEIGHBOUR_TIMEOUT_STEPS = 20  # an offset older than this is restarted from the next reading

_BX, _BY = P.BEACON_XY
_BEACON = P.BEACON_ID
_DT = P.DT
_cos = math.cos
_sin = math.sin
_sqrt = math.sqrt


class ChainLocaliser:
    """Pose estimate of one robot.

    Args:
        robot_id: this robot's id (its own emitter id, never a reference).
        start_xy: the known start position (the robot's home slot).
        two_way: a reference gives a fix only over a link that works both ways: the beacon if
            its reply says it heard this robot (``SenseFrame.beacon_heard``), a neighbour if
            its last peer message lists this robot as heard (``RunConfig.fix_links``, the
            default); false: any reference heard (``one_way``).

    Attributes:
        x, y: position estimate (m, site frame).
        heading: IMU heading of the last frame (rad).
        localised: a fix within the last second.
        hops: links to the beacon through the chain (1 = sees the beacon), ``HOPS_CAP`` if lost.
        upstream_m: distance to the nearest reference heard this step (``inf`` if none).
        neighbours: emitter id -> ``[dx, dy, tick]``, smoothed world-frame offset of a robot.
        heard: ids of the robots heard this step (sorted, as the world sends them).
    """

    def __init__(self, robot_id: int, start_xy: tuple[float, float], two_way: bool = True):
        self.robot_id = robot_id
        self.two_way = two_way
        self.x, self.y = float(start_xy[0]), float(start_xy[1])
        self.heading = 0.0
        self.localised = True  # it knows its start slot
        self.hops = 1
        self.upstream_m = math.inf
        self.neighbours: dict[int, list] = {}
        self.heard: list[int] = []
        self.last_fix_tick: int | None = None
        self._fix_hops = 1
        self._prev_heading: float | None = None

    def reset_pose(self, x: float, y: float) -> None:
        """Set the estimate (tests and re-initialisation)."""
        self.x, self.y = float(x), float(y)

    def update(self, frame: SenseFrame, peers: Mapping[int, Peer]) -> None:
        """Predict by odometry, then correct with this frame's range-and-bearing receipts."""
        tick = frame.tick
        h = frame.heading_rad
        x, y = self._predict(frame, tick, h)
        lim = _sqrt(x * x + y * y) - POTENTIAL_MARGIN_M
        lim2 = lim * lim if lim > 0.0 else -1.0
        me = self.robot_id
        nb = self.neighbours
        heard = []
        sw = sx = sy = 0.0
        min_hops = HOPS_CAP
        nearest2 = math.inf
        two_way = self.two_way
        for emitter, r, b in frame.rb:
            a = h + b
            rx = r * _cos(a)
            ry = r * _sin(a)
            if emitter == _BEACON:
                if two_way and not frame.beacon_heard:
                    continue
                px, py, hops = _BX, _BY, 0
            else:
                if emitter == me:
                    continue
                heard.append(emitter)
                e = nb.get(emitter)
                if e is None or tick - e[2] > NEIGHBOUR_TIMEOUT_STEPS:
                    nb[emitter] = [rx, ry, tick]
                else:
                    e[0] += NEIGHBOUR_GAIN * (rx - e[0])
                    e[1] += NEIGHBOUR_GAIN * (ry - e[1])
                    e[2] = tick
                peer = peers.get(emitter)
                if peer is None or not peer.localised or peer.hops >= HOPS_CAP - 1:
                    continue
                if two_way and me not in peer.heard:
                    continue  # it does not hear this robot: a link one way only
                px, py, hops = peer.x, peer.y, peer.hops
                if px * px + py * py >= lim2:  # not upstream of me: could close a loop
                    continue
            w = 1.0 / ((r * r + RANGE_EPS) * (hops + 1))
            sw += w
            sx += w * (px - rx)
            sy += w * (py - ry)
            if hops < min_hops:
                min_hops = hops
            ddx = px - x
            ddy = py - y
            d2 = ddx * ddx + ddy * ddy
            if d2 < nearest2:
                nearest2 = d2
        self.heard = heard
        self._correct(tick, x, y, sw, sx, sy, min_hops, nearest2)

    def _predict(self, frame: SenseFrame, tick: int, h: float) -> tuple[float, float]:
        """The position by odometry from the last estimate (the heading is the IMU's)."""
        if self.last_fix_tick is None:
            self.last_fix_tick = tick
        # The world moves the body along the heading it had when the act was applied.
        hp = self._prev_heading if self._prev_heading is not None else h
        self._prev_heading = h
        self.heading = h
        wl, wr = frame.wheel_mps
        d = 0.5 * (wl + wr) * _DT
        return self.x + d * _cos(hp), self.y + d * _sin(hp)

    def _correct(
        self,
        tick: int,
        x: float,
        y: float,
        sw: float,
        sx: float,
        sy: float,
        min_hops: int,
        nearest2: float,
    ) -> None:
        """The predicted position pulled towards the weighted mean of the fixes (weights ``sw``,
        sums ``sx``, ``sy``), and whether the robot is still localised, and at how many hops."""
        if sw > 0.0:
            x += FIX_GAIN * (sx / sw - x)
            y += FIX_GAIN * (sy / sw - y)
            self.last_fix_tick = tick
            self._fix_hops = min_hops + 1
        self.x = x
        self.y = y
        self.upstream_m = _sqrt(nearest2) if nearest2 < math.inf else math.inf
        assert self.last_fix_tick is not None  # (update() sets it on the first frame)
        self.localised = tick - self.last_fix_tick < FIX_TIMEOUT_STEPS
        self.hops = self._fix_hops if self.localised else HOPS_CAP

    def neighbour_offsets(self, tick: int, max_age: int = 2):
        """Smoothed offsets ``(dx, dy)`` of the robots heard within the last ``max_age`` steps."""
        return [(e[0], e[1]) for e in self.neighbours.values() if tick - e[2] <= max_age]
