"""Reactive FDDR: the baseline the paper promises, faults detected only once they are failures.

"We also aim to compare PFDDR against a reactive approach, in which faults are only detected
once they manifest as failures." PFDDR watches the *power* a subsystem draws, which rises long
before the subsystem stops working (the multiplier is 1.5 at dc 0.14); this detector watches
what the subsystem *delivers*, which the model degrades only late (``twin.protocol.equations``:
wheel speed D_{l,r} and digging rate D_E are sigmoids centred on dc + load = 1.5 and dc_E = 0.5).

It uses only what the robot senses and knows, never the world:

* ``wheel_speed`` (motor): the shortfall ``1 - delivered / commanded`` of every wheel in use
  (commanded at least ``WHEEL_ACTIVE_SHARE`` of ``V_MAX`` on the previous act; the encoder
  speed of frame t results from the act of t-1), the larger of the two wheels, averaged over 10
  steps as PFDDR's states are. Fault when the median of the last 50 states exceeds
  ``SPEED_SHORTFALL``: the wheels deliver less than 70 % of what they are told (dc + load >
  1.41; a full robot at dc_{l,r} > 0.41, an empty one only beyond 1.41).
* ``dig_rate`` (excavation): the shortfall ``1 - gain / (EXCAVATION_RATE_MAX dt)`` of the
  payload gained on each step the robot dug (a step whose gain the full load cut short is
  skipped), averaged and recorded likewise. Fault above ``DIG_SHORTFALL``: digging at less than
  70 % of the nominal rate (D_E < 0.7, dc_E > 0.42).
* sensor, two failures the robot can see. ``localisation_lost``: the localiser has had no fix
  for ``LOST_S`` seconds (fault when the run of unlocalised steps reaches it; the agent calls
  :meth:`ReactiveFddr.after_localisation`). ``heard_near``: the handshake of PFDDR restricted to
  neighbours within ``UNHEARD_M`` (1 m): a neighbour that close who does not hear this robot
  means its emitter has failed, not merely weakened (range 1 m at dc_s ~ 0.7); fault when the
  median of the last 50 handshakes is above 0. The emitter's range is what degrades (the range
  of a reading is the emitter's), so a robot with a failing emitter keeps localising: others
  lose it. ``localisation_lost`` may thus flag the robot downstream of the failing one; that is
  the reactive baseline's own misdiagnosis, and the metrics count it (a false alarm when the
  flagged robot's dc_s < 0.05).

Detection flags the subsystem as PFDDR does (the controller takes the robot home, the world
services it); a robot too slow to get home is depleted, a failure. ``config.pfddr`` False
records and never flags. Telemetry reports these signals under their own names (not PFDDR's
array names, whose medians the dashboard reads as power draws).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from robot_agent.detectors.pfddr import DetectionArray, handshake_state
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Peer, SenseFrame

SPEED_ARRAY = "wheel_speed"
DIG_ARRAY = "dig_rate"
HEARD_ARRAY = "heard_near"
LOST = "localisation_lost"
SIGNALS = (HEARD_ARRAY, SPEED_ARRAY, DIG_ARRAY)
DIAGNOSIS = {HEARD_ARRAY: "sensor", LOST: "sensor", SPEED_ARRAY: "motor", DIG_ARRAY: "excavation"}

SPEED_SHORTFALL = 0.3  # delivered wheel speed below 70 % of the command
DIG_SHORTFALL = 0.3  # digging rate below 70 % of EXCAVATION_RATE_MAX
LOST_S = 5.0  # localisation lost this long is a failure, not a gap between fixes (1 s timeout)
LOST_STEPS = round(LOST_S / P.DT)
UNHEARD_M = 1.0  # half the chain distance: a neighbour this close must hear a working emitter
FULL = 1.0 - 1e-9

_ACTIVE_MPS = P.WHEEL_ACTIVE_SHARE * P.V_MAX
_NOMINAL_GAIN = P.EXCAVATION_RATE_MAX * P.DT


class ReactiveFddr:
    """Failure-based detection of one robot; the interface of
    :class:`~robot_agent.detectors.pfddr.Pfddr`.

    Args:
        robot_id: this robot's id (looked up in neighbours' ``heard`` lists).
        config: the run; ``pfddr`` switches flagging.
    """

    def __init__(self, robot_id: int, config: RunConfig):
        self.robot_id = robot_id
        self.enabled = config.pfddr
        self.thresholds = {
            HEARD_ARRAY: 0.0,
            SPEED_ARRAY: SPEED_SHORTFALL,
            DIG_ARRAY: DIG_SHORTFALL,
            LOST: LOST_S,
        }
        self.arrays = {n: DetectionArray(n, self.thresholds[n]) for n in SIGNALS}
        self._flagged: set[str] = set()
        self.flags: list[str] = []
        self._speed_sum = 0.0
        self._speed_n = 0
        self._dig_sum = 0.0
        self._dig_n = 0
        self._payload = 0.0  # payload of the previous frame
        self._lost = 0  # consecutive unlocalised steps
        self._sensor_since = -1

    # --- recording ----------------------------------------------------------------------------

    def observe(self, frame: SenseFrame, wheel_cmd_prev: Sequence[float]) -> None:
        """Record the wheel speeds delivered for the previous act and the digging of this step."""
        payload = frame.payload
        if frame.excavating and payload < FULL:
            self._dig_sum += 1.0 - (payload - self._payload) / _NOMINAL_GAIN
            self._dig_n += 1
            if self._dig_n == P.RECORD_EVERY:
                self._record(self.arrays[DIG_ARRAY], self._dig_sum / P.RECORD_EVERY)
                self._dig_sum = 0.0
                self._dig_n = 0
        self._payload = payload
        shortfall = -1.0
        for cmd, got in zip(wheel_cmd_prev, frame.wheel_mps, strict=True):
            c = -cmd if cmd < 0.0 else cmd
            if c < _ACTIVE_MPS:
                continue
            if c > P.V_MAX:  # the world clamps commands to V_MAX
                c = P.V_MAX
            s = 1.0 - (got if cmd > 0.0 else -got) / c
            if s > shortfall:
                shortfall = s
        if shortfall < -0.5:  # no wheel in use: the mean restarts
            self._speed_n = 0
            self._speed_sum = 0.0
            return
        self._speed_sum += shortfall
        self._speed_n += 1
        if self._speed_n == P.RECORD_EVERY:
            self._record(self.arrays[SPEED_ARRAY], self._speed_sum / P.RECORD_EVERY)
            self._speed_sum = 0.0
            self._speed_n = 0

    def after_localisation(self, loc) -> None:
        """The localiser's state after this step's update: count the run of steps without a fix."""
        if loc.localised:
            self._lost = 0
            return
        self._lost += 1
        if self._lost >= LOST_STEPS:
            self._flag(DIAGNOSIS[LOST])

    def handshake(self, frame: SenseFrame, peers: Mapping[int, Peer]) -> None:
        """PFDDR's handshake, only for neighbours within ``UNHEARD_M``."""
        state = handshake_state(self.robot_id, frame, peers, UNHEARD_M, self._sensor_since)
        if state is not None:
            self._record(self.arrays[HEARD_ARRAY], state)

    def _record(self, array: DetectionArray, state: float) -> None:
        array.record(state)
        if array.fault():
            self._flag(DIAGNOSIS[array.name])

    def _flag(self, subsystem: str) -> None:
        if self.enabled and subsystem not in self._flagged:
            self._flagged.add(subsystem)
            self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- recovery -----------------------------------------------------------------------------

    def serviced(self, subsystems: Sequence[str], tick: int = 0) -> None:
        """Maintenance completed on ``subsystems``: clear their flags and their signals."""
        for s in subsystems:
            self._flagged.discard(s)
            for name in SIGNALS:
                if DIAGNOSIS[name] == s:
                    self.arrays[name].clear()
            if s == "motor":
                self._speed_n = 0
                self._speed_sum = 0.0
            elif s == "excavation":
                self._dig_n = 0
                self._dig_sum = 0.0
            elif s == "sensor":
                self._lost = 0
                self._sensor_since = tick
        self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- telemetry ----------------------------------------------------------------------------

    def medians(self) -> dict[str, float | None]:
        out: dict[str, float | None] = {n: a.median() for n, a in self.arrays.items()}
        out[LOST] = self._lost * P.DT
        return out

    def fill(self) -> dict[str, int]:
        out = {n: len(a) for n, a in self.arrays.items()}
        out[LOST] = self._lost
        return out
