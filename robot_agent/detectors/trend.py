"""Trend predictor (``detector = trend``): each subsystem's dc and its growth rate, estimated from
the signals PFDDR records, and maintenance scheduled from the prediction.

The paper's PFDDR flags a subsystem as soon as a median crosses a threshold, wherever the robot
is; the robot then abandons its trip. This detector estimates, per severity coefficient, the
current dc and its slope (dc per second), predicts when dc will reach a level, and asks for
maintenance at the robot's *natural* home visits (a full load, or the 30 % battery rule) for
every subsystem predicted to reach ``PLAN_DC`` before the next visit. It interrupts a trip only
when the prediction says the subsystem would reach ``DC_LIMIT`` (0.3, the paper's "worst case")
before the robot could get home and be serviced, or when the estimate itself reaches ``NOW_DC``.

Estimates (all inverted through the published model, ``twin.protocol.equations``):

* **motor**, one channel per wheel: each 10-step mean of the wheel's draw normalised by its
  commanded share and by ``1 + load`` (expectation ``p(dc) * WHEEL_POWER``, see
  :mod:`robot_agent.detectors.pfddr`) is one state, ``dc_at_power_multiplier(value / WHEEL_POWER)``.
  A wheel is observed whenever it is in use, whatever PFDDR category the step falls in, so each
  wheel gets its own dc (the world reports a motor detection at the worse wheel).
* **excavation**: each 10-step mean of the excavation draw while digging, over
  ``EXCAVATION_POWER``, inverted the same way.
* **sensor**: the handshake is binary, so no single state carries a dc. What it tells: a
  neighbour at true distance D hears this robot iff D < d, its emitter range, and d = 2.5 -
  D_s(dc_s) shrinks from 2.5 m. Each detected neighbour, at any measured range (not only within
  2 m), is a censored observation of d: confirmed means d > D, unconfirmed d < D, with the
  measured range r = D (1 + N(0, 0.1)). Observations pair this robot's range-and-bearing
  receipts of a peer tick with the neighbours' ``heard`` lists of that same tick (in lockstep the
  agent has them one peer tick later), so both describe the same positions. The likelihood
  ``P(confirm | r, dc) = eps + (1 - 2 eps) Phi((d(dc) - r) / (0.1 r))`` is summed over a grid of
  dc with exponential forgetting (``SENSOR_MEMORY_S``); the estimate is the *smallest* dc whose
  log-likelihood is within ``SENSOR_LL_DROP`` of the best: the degradation the evidence demands.
  While every neighbour confirms, the likelihood is flat above the largest confirmed range and
  the estimate is 0: ideal runs never flag, but a sensor is seen only once its range falls below
  the distances neighbours happen to be at (the chain holds them within about 1.85 m).

Each coefficient's states go through a :class:`Channel`: the current estimate is the median of
the last few states (robust to the noise tails), the states are averaged into ``BIN_S`` bins,
and the slope is the least-squares line through the anchor ``(t_service, 0)`` (dc is exactly 0
at the start of the run and after every service) and the bins: for dc growing by 0.01 steps at a
fixed rate this is the rate's natural estimate (count over elapsed time), smoothed over the
bins. A coefficient's growth rate is a fixed property of the robot (one rate per robot and
subsystem), so each service banks the cycle's dc and duration and the slope used for prediction
is the rate pooled over completed cycles once there is one. A coefficient keeps degrading while
it is not observed (wheels of a parked robot, the dig tool between digs): its estimate is carried
forward along the slope, and a subsystem not observed yet this cycle (and the sensor, whose
censored estimate lags) is predicted at least at ``rate * (t - t_service)``. A flag needs a
measured dc of ``MIN_DC`` or a rate-only prediction of ``MIN_PRIOR_DC``. The motor estimate is
the worse wheel's.

Why schedule at visits, and why these levels: in this twin a robot goes home after every block
anyway (about every 100-130 s), and a service costs 5 s per subsystem, so a flag raised at a
natural visit costs only the service, while a flag raised mid-trip costs the rest of the trip
(PFDDR's 40-odd mid-trip returns per combined run halve the blocks). Swarm power is motion,
digging and sensing, each motion or dig draw multiplied by ``p(dc) = 2 - exp(-5 dc)``, which is
steepest at dc 0 (1.22 at 0.05, 1.39 at 0.1, 1.53 at 0.15): keeping dc low is what keeps power
near the ideal control, hence low planning levels (motor 0.12, excavation 0.15), bounded below
by the false-alarm floor (dc 0.05).

Flags persist until the world reports the subsystem serviced, as in PFDDR; then that
subsystem's channels restart from the anchor. With ``config.pfddr`` False the estimates are
still kept (and PFDDR's arrays recorded for telemetry) but nothing is ever flagged. No wall
clock and no random numbers: the same frames give the same flags.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from robot_agent.detectors.pfddr import Pfddr
from robot_agent.detectors.trend_estimates import (  # noqa: F401  (part of this API)
    RECENT,
    Channel,
    SensorLikelihood,
    dc_of_multiplier,
)
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Peer, SenseFrame

#: The paper's "worst case" dc: maintenance must come before any subsystem reaches it.
DC_LIMIT = 0.3
#: At a natural home visit, service what is predicted to reach this before the next visit. The
#: sensor's is lower: its estimate lags (it needs failed handshakes), and at dc_s 0.2 the range
#: (1.84 m) no longer spans the chain's 1.85 m links.
PLAN_DC = {"sensor": 0.10, "motor": 0.12, "excavation": 0.15}
#: Interrupt a trip when the estimate itself reaches this.
NOW_DC = {"sensor": 0.16, "motor": 0.22, "excavation": 0.22}
#: Never flag below this measured dc (a detection with true dc < 0.05 is a false alarm).
MIN_DC = 0.06
#: Nor on the learnt rate alone below this: dc grows in 0.01 steps at random times, so a
#: prediction of 0.12 leaves P(true dc < 0.05) = P(Poisson(12) <= 4) < 1 %.
MIN_PRIOR_DC = 0.12
#: Time to get home from anywhere in the tunnel and start service (s), our estimate; plus
#: ``MAINTENANCE_S`` per subsystem.
HOME_S = 40.0
#: First guess of the time between natural home visits, before one is observed (s).
VISIT_S0 = 120.0
VISIT_GAIN = 0.3  # weight of the latest interval in the running visit period

RECENT_SENSOR = 5  # sensor states are one a second


_ACTIVE_MPS = P.WHEEL_ACTIVE_SHARE * P.V_MAX
_FULL = 1.0 - 1e-6
COEFF_NAMES = ("sensor", "motor_left", "motor_right", "excavation")
_OF = {"sensor": ("sensor",), "motor": ("motor_left", "motor_right"),
       "excavation": ("excavation",)}  # fmt: skip


class TrendPfddr:
    """Trend predictor with the interface of :class:`robot_agent.detectors.pfddr.Pfddr`.

    Args:
        robot_id: this robot's id.
        config: the run; ``pfddr`` switches flagging. PFDDR's arrays are kept (never flagging)
            for telemetry: ``medians()``, ``fill()`` and ``thresholds`` are theirs.
    """

    def __init__(self, robot_id: int, config: RunConfig):
        self.robot_id = robot_id
        self.enabled = config.pfddr
        self._arrays = Pfddr(robot_id, config.replace(pfddr=False))  # telemetry only
        self.thresholds = self._arrays.thresholds
        # The published growth law bounds the slope: dc_step per second at the highest rate.
        top = config.dc_step * max(config.fault_rate, config.combined_rate_max)
        self.channels = {
            c: Channel(RECENT_SENSOR if c == "sensor" else RECENT, max_slope=top)
            for c in COEFF_NAMES
        }
        self.sensor_ll = SensorLikelihood()
        self.flags: list[str] = []
        self._flagged: set[str] = set()
        self._t = 0.0
        self._wheel = [[0.0, 0], [0.0, 0]]  # per wheel: sum and count of normalised draws
        self._exc = [0.0, 0]
        self._payload = 0.0
        self._battery = 1.0
        self.visit_s = VISIT_S0
        self._last_visit: float | None = None
        self._rb_at: dict[int, dict[int, float]] = {}  # peer tick -> emitter -> measured range
        self._sensor_since = -1
        self._sensor_t = -math.inf

    # --- recording ----------------------------------------------------------------------------

    def observe(self, frame: SenseFrame, wheel_cmd_prev: Sequence[float]) -> None:
        """Record the draws of one control step (see :meth:`Pfddr.observe`) and, on a natural
        home visit (the load just became full, or the battery just reached 30 %), schedule
        maintenance from the prediction."""
        self._arrays.observe(frame, wheel_cmd_prev)
        t = self._t = frame.t
        power = frame.power
        fresh = self._excavation_draw(t, power[3]) if frame.excavating else False
        norm = P.V_MAX / (1.0 + frame.payload)
        for w, name in ((0, "motor_left"), (1, "motor_right")):
            c = wheel_cmd_prev[w]
            c = -c if c < 0.0 else c
            acc = self._wheel[w]
            if c < _ACTIVE_MPS:
                acc[0], acc[1] = 0.0, 0  # a state is 10 consecutive steps in use
                continue
            acc[0] += power[w] * norm / c
            acc[1] += 1
            if acc[1] == P.RECORD_EVERY:
                p = acc[0] / (P.RECORD_EVERY * P.WHEEL_POWER)
                self.channels[name].record(t, dc_of_multiplier(p))
                acc[0], acc[1] = 0.0, 0
                fresh = True
        visit = (frame.payload >= _FULL > self._payload) or (
            frame.battery <= P.LOW_BATTERY < self._battery
        )
        self._payload, self._battery = frame.payload, frame.battery
        if visit:
            if self._last_visit is not None:
                self.visit_s += VISIT_GAIN * (t - self._last_visit - self.visit_s)
            self._last_visit = t
        if fresh or visit:
            self._decide(visit)

    def tool_check(self, frame: SenseFrame) -> None:
        """A self-diagnosis run of the dig tool (``diagnostics`` periodic): its draw is an
        excavation state like a dig's (see :meth:`Pfddr.tool_check`)."""
        check = getattr(self._arrays, "tool_check", None)
        if check is not None:
            check(frame)
        pe = frame.power[3]
        if pe > 0.0 and not frame.excavating and self._excavation_draw(frame.t, pe):
            self._decide(False)

    def _excavation_draw(self, t: float, pe: float) -> bool:
        """Accumulate one excavation draw; True when it completed a state."""
        acc = self._exc
        acc[0] += pe
        acc[1] += 1
        if acc[1] < P.RECORD_EVERY:
            return False
        p = acc[0] / (P.RECORD_EVERY * P.EXCAVATION_POWER)
        self.channels["excavation"].record(t, dc_of_multiplier(p))
        acc[0], acc[1] = 0.0, 0
        return True

    def handshake(self, frame: SenseFrame, peers: Mapping[int, Peer]) -> None:
        """Censored observations of this robot's emitter range (see the module docstring)."""
        self._arrays.handshake(frame, peers)
        me, tick = self.robot_id, frame.tick
        self._rb_at[tick] = {e: r for e, r, _b in frame.rb if e != P.BEACON_ID and e != me}
        obs = []
        for j, peer in peers.items():
            if peer.state == "dead" or peer.tick < self._sensor_since:
                continue
            seen = self._rb_at.get(peer.tick)
            if seen is None or j not in seen:
                continue
            obs.append((seen[j], me in peer.heard))
        for k in [k for k in self._rb_at if k < tick - 2 * P.PEER_EVERY]:
            del self._rb_at[k]
        t = frame.t
        if obs:
            self.sensor_ll.add(t, obs)
        if t - self._sensor_t >= 1.0:  # one sensor state a second
            est = self.sensor_ll.estimate()
            if est is not None:
                self.channels["sensor"].record(t, est)
                self._sensor_t = t
                self._decide(False)

    # --- prediction and scheduling --------------------------------------------------------------

    def estimate(self, subsystem: str) -> tuple[float | None, float]:
        """``(dc, slope)`` of a subsystem now; motor: the worse wheel's dc and the larger slope.

        See :meth:`Channel.predict_at`; the sensor's censored estimate lags, so its learnt rate
        always bounds it from below. The slope is the learnt rate once there is one (it pools
        every cycle), else this cycle's."""
        best, slope = None, 0.0
        for c in _OF[subsystem]:
            ch = self.channels[c]
            e = ch.predict_at(self._t, prior=c == "sensor")
            if e is not None and (best is None or e > best):
                best = e
            rate = ch.rate()
            slope = max(slope, ch.predict()[1] if rate is None else rate)
        return best, slope

    def measured(self, subsystem: str) -> float | None:
        """The subsystem's dc from this cycle's states alone (carried forward), or None."""
        best = None
        for c in _OF[subsystem]:
            ch = self.channels[c]
            if len(ch):
                e = ch.predict_at(self._t)
                assert e is not None  # (a channel with states this cycle has an estimate)
                best = e if best is None else max(best, e)
        return best

    def _due(self, subsystem: str, visit: bool) -> bool:
        dc, slope = self.estimate(subsystem)
        if dc is None or dc < MIN_DC:
            return False
        if dc < MIN_PRIOR_DC:
            seen = self.measured(subsystem)
            if seen is None or seen < MIN_DC:
                return False
        if dc >= NOW_DC[subsystem]:
            return True
        if visit and dc + slope * self.visit_s >= PLAN_DC[subsystem]:
            return True
        home = HOME_S + P.MAINTENANCE_S * (len(self._flagged) + 1)
        return dc + slope * home >= DC_LIMIT

    def _decide(self, visit: bool) -> None:
        if not self.enabled:
            return
        new = [s for s in P.SUBSYSTEMS if s not in self._flagged and self._due(s, visit)]
        if new and not visit:  # the robot goes home now anyway: a visit for the others
            new = [s for s in P.SUBSYSTEMS if s not in self._flagged and self._due(s, True)]
        if new:
            self._flagged.update(new)
            self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- recovery -----------------------------------------------------------------------------

    def serviced(self, subsystems: Sequence[str], tick: int = 0) -> None:
        """Maintenance completed: clear the flags; dc is 0 now, the channels restart there."""
        self._arrays.serviced(subsystems, tick)
        t = tick * P.DT
        for s in subsystems:
            self._flagged.discard(s)
            self._t = max(self._t, t)
            for c in _OF.get(s, ()):
                self.channels[c].serviced(t)
            if s == "motor":
                self._wheel = [[0.0, 0], [0.0, 0]]
            elif s == "excavation":
                self._exc = [0.0, 0]
            elif s == "sensor":
                self.sensor_ll.reset()
                self._sensor_since = tick
        self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- telemetry ----------------------------------------------------------------------------

    def medians(self) -> dict[str, float | None]:
        return self._arrays.medians()

    def fill(self) -> dict[str, int]:
        return self._arrays.fill()
