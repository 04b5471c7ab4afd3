"""Predictive fault detection and diagnosis (PFDDR), as the paper's "Detection and Diagnosis".

"Each type of fault category is assigned an array into which robot states are recorded. Robot
states are only recorded when a robot is performing the appropriate corresponding task [...]
Every state recorded into the array is averaged over 10 [control steps] [...] Each array can
contain up to 50 states [...] A fault is detected when the median value of its associated array
is greater than a threshold value."

Detection arrays (``ARRAY_NAMES``) and what one recorded state is:

* ``sensor``: the handshake. At each peer tick the robot checks every neighbour it detects by
  range and bearing (the beacon excluded) within ``CHAIN_DISTANCE`` (2 m) whose latest peer
  message exists: the neighbour confirms when this robot's id is in its ``Peer.heard``. "If any
  neighbour within 2m does not confirm, the robot writes a 1 to the array, otherwise it writes a
  0"; nothing is written when no neighbour is within 2 m. By default no averaging: the
  handshake of a peer tick is itself a 10 Hz state. With ``RunConfig.handshake_states =
  "averaged"`` the robot handshakes every control step (against the neighbours' latest
  ``heard`` lists) and a state is the mean of 10 consecutive handshakes, as "Every state
  recorded into the array is averaged over 10" says of every array; a step with no neighbour
  near begins a state afresh.
* ``excavation``: mean excavation draw ``power[3]`` over 10 steps on which the robot dug (or,
  with ``diagnostics`` periodic, ran the tool for a check: :meth:`Pfddr.tool_check`).
* ``motor_{single,both}_{empty,loaded}``: "power consumption varies significantly depending on
  whether the robot is using one or both wheels, and whether it is carrying a payload". A wheel
  is in use when its command of the previous step (the draw of frame t comes from the act of
  t-1) is at least ``WHEEL_ACTIVE_SHARE`` of ``V_MAX``; loaded means ``payload >=
  LOADED_FRACTION``. The per-step value is the locomotion draw of the wheels in use over
  their commanded shares and ``1 + payload``, ``sum(power_w) / (sum(share_w) (1 + payload))``:
  the draw normalised to full command and no load, whose model expectation is ``p(dc) *
  WHEEL_POWER`` (both wheels degrade at one rate in the paper's experiments; a fault of one
  wheel alone shows fully in the one-wheel arrays). A state is the mean of 10 consecutive
  steps of one category (a step of another category, or with no wheel in use, restarts it).

Thresholds (:func:`thresholds`), derived from the model (``twin.protocol.equations``): the paper
chose them "with respect to the equations [...] and the rates of power consumption observed [...]
for dc < 0.3". We take the expected normalised draw at ``dc = config.threshold_dc``: by default
``twin.protocol.params.THRESHOLD_DC`` = 0.21, the dc at which a robot flagged at the deepest face
still reaches its slot and is serviced before the paper's worst case, dc 0.3, at the fastest
published degradation rate (docs/model.md, "Thresholds"); the power multiplier there is 1.65:

* every motor array: ``WHEEL_POWER * power_multiplier(threshold_dc)`` (3.63e-3 P0/s at 0.21;
  ideal 2.2e-3 with a 10-step noise of about 7e-5, so ideal runs stay 20 sigma below);
* excavation: ``EXCAVATION_POWER * power_multiplier(threshold_dc)`` (0.0330 P0/s; ideal 0.02,
  10-step noise 6e-4);
* sensor: 0 ("If the median value of the sensing array is greater than 0").

Diagnosis is hard-coded by array ("the orthogonality of these categories allows us to hard-code
diagnosis"): ``sensor`` -> sensor, any motor array -> motor, ``excavation`` -> excavation. A flag
persists until the world reports the subsystem serviced; then the flag and that subsystem's
arrays are cleared (and handshakes ignore neighbours' ``heard`` lists sent before the sensor
service: they describe the old emitter). With ``config.pfddr`` False the arrays still record
(telemetry) but never flag.
"""

from __future__ import annotations

from bisect import bisect_left, insort
from collections import deque
from collections.abc import Mapping, Sequence

from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Peer, SenseFrame

SENSOR_ARRAY = "sensor"
EXCAVATION_ARRAY = "excavation"
#: Indexed by ``2 * both_wheels + loaded``.
MOTOR_ARRAYS = (
    "motor_single_empty",
    "motor_single_loaded",
    "motor_both_empty",
    "motor_both_loaded",
)
ARRAY_NAMES = (SENSOR_ARRAY, EXCAVATION_ARRAY, *MOTOR_ARRAYS)
DIAGNOSIS = {SENSOR_ARRAY: "sensor", EXCAVATION_ARRAY: "excavation"} | {
    name: "motor" for name in MOTOR_ARRAYS
}
#: Arrays emptied when a subsystem is serviced.
ARRAYS_OF = {s: tuple(n for n in ARRAY_NAMES if DIAGNOSIS[n] == s) for s in P.SUBSYSTEMS}

_ACTIVE_MPS = P.WHEEL_ACTIVE_SHARE * P.V_MAX
_INV_VMAX = 1.0 / P.V_MAX


def thresholds(config: RunConfig) -> dict[str, float]:
    """Fault threshold of every detection array, from the model at ``config.threshold_dc``."""
    p = equations.power_multiplier(config.threshold_dc)
    out = {SENSOR_ARRAY: 0.0, EXCAVATION_ARRAY: P.EXCAVATION_POWER * p}
    for name in MOTOR_ARRAYS:
        out[name] = P.WHEEL_POWER * p
    return out


def handshake_state(
    me: int, frame: SenseFrame, peers: Mapping[int, Peer], within_m: float, since_tick: int
) -> float | None:
    """The handshake over the neighbours detected within ``within_m``: 1.0 if one of them does
    not list ``me`` in its ``heard``, 0.0 if all do, None if none is near. A neighbour's
    ``heard`` list older than ``since_tick`` (my last sensor service) is about my old emitter."""
    near = False
    for emitter, range_m, _bearing in frame.rb:
        if emitter == P.BEACON_ID or emitter == me or range_m >= within_m:
            continue
        peer = peers.get(emitter)
        if peer is None or peer.state == "dead" or peer.tick < since_tick:
            continue
        near = True
        if me not in peer.heard:
            return 1.0
    return 0.0 if near else None


class DetectionArray:
    """The last ``ARRAY_LENGTH`` recorded states of one fault category and their median.

    A sorted copy is kept beside the ring buffer so that the median costs O(1) to read and
    O(log n + n) (a memmove of at most 50 floats) to update.

    Args:
        name: array name (one of ``ARRAY_NAMES``).
        threshold: fault when the median is greater than this.
        length: capacity (paper: 50).
    """

    __slots__ = ("name", "threshold", "states", "_sorted", "_length")

    def __init__(self, name: str, threshold: float, length: int = P.ARRAY_LENGTH):
        self.name = name
        self.threshold = threshold
        self._length = length
        self.states: deque[float] = deque(maxlen=length)
        self._sorted: list[float] = []

    def __len__(self) -> int:
        return len(self.states)

    def record(self, state: float) -> None:
        """Append one recorded state, dropping the oldest when full."""
        srt = self._sorted
        if len(self.states) == self._length:
            del srt[bisect_left(srt, self.states[0])]
        self.states.append(state)
        insort(srt, state)

    def median(self) -> float | None:
        """Median of the recorded states (mean of the middle two when even); None when empty."""
        srt = self._sorted
        n = len(srt)
        if n == 0:
            return None
        h = n >> 1
        return srt[h] if n & 1 else 0.5 * (srt[h - 1] + srt[h])

    def fault(self) -> bool:
        """The paper's detector: median greater than the threshold."""
        m = self.median()
        return m is not None and m > self.threshold

    def clear(self) -> None:
        self.states.clear()
        self._sorted.clear()


class Pfddr:
    """The detection arrays of one robot, their diagnosis, and its maintenance flags.

    Args:
        robot_id: this robot's id (the handshake looks for it in neighbours' ``heard`` lists).
        config: the run; ``pfddr`` switches flagging, ``threshold_dc`` sets the thresholds.
    """

    def __init__(self, robot_id: int, config: RunConfig):
        self.robot_id = robot_id
        self.enabled = config.pfddr
        self.thresholds = thresholds(config)
        self.arrays = {n: DetectionArray(n, self.thresholds[n]) for n in ARRAY_NAMES}
        self._motor = [self.arrays[n] for n in MOTOR_ARRAYS]
        self._flagged: set[str] = set()
        self.flags: list[str] = []  # flagged subsystems in SUBSYSTEMS order
        self._loco_cat = -1  # category of the locomotion steps being averaged
        self._loco_sum = 0.0
        self._loco_n = 0
        self._exc_sum = 0.0
        self._exc_n = 0
        self._sensor_since = -1  # peer messages before this tick predate the last sensor service
        #: a handshake every step, a state the mean of 10 (RunConfig.handshake_states)
        self.averaged_handshakes = config.handshake_states == "averaged"
        self._hs_n = 0
        self._hs_sum = 0.0

    # --- recording ----------------------------------------------------------------------------

    def observe(self, frame: SenseFrame, wheel_cmd_prev: Sequence[float]) -> None:
        """Record locomotion and excavation draws of one control step.

        Args:
            frame: this step's sensor frame (its ``power`` results from the previous act).
            wheel_cmd_prev: the wheel commands ``[l, r]`` of the previous act.
        """
        power = frame.power
        if frame.excavating:
            self._excavation_draw(power[3])
        cl, cr = wheel_cmd_prev
        cl = -cl if cl < 0.0 else cl
        cr = -cr if cr < 0.0 else cr
        use_l = cl >= _ACTIVE_MPS
        use_r = cr >= _ACTIVE_MPS
        if not (use_l or use_r):
            self._loco_n = 0
            return
        load = frame.payload
        # The draw of the wheels in use over their commanded shares and (1 + load): unbiased (the
        # larger of two noisy draws would sit ~0.56 sigma, 1.2e-4 P0/s, above the model).
        share = (cl if use_l else 0.0) + (cr if use_r else 0.0)
        drawn = (power[0] if use_l else 0.0) + (power[1] if use_r else 0.0)
        value = drawn * P.V_MAX / (share * (1.0 + load))
        cat = (2 if (use_l and use_r) else 0) + (1 if load >= P.LOADED_FRACTION else 0)
        if cat != self._loco_cat or self._loco_n == 0:
            self._loco_cat = cat
            self._loco_sum = 0.0
            self._loco_n = 0
        self._loco_sum += value
        self._loco_n += 1
        if self._loco_n == P.RECORD_EVERY:
            self._record(self._motor[cat], self._loco_sum / P.RECORD_EVERY)
            self._loco_n = 0

    def tool_check(self, frame: SenseFrame) -> None:
        """The previous act ran the dig tool as a self-diagnosis check (robot_agent.diagnostics):
        its draw is an excavation state like a dig's. A draw the world did not make (the tool
        stopped by maintenance) is skipped."""
        pe = frame.power[3]
        if pe > 0.0 and not frame.excavating:
            self._excavation_draw(pe)

    def _excavation_draw(self, pe: float) -> None:
        self._exc_sum += pe
        self._exc_n += 1
        if self._exc_n == P.RECORD_EVERY:
            self._record(self.arrays[EXCAVATION_ARRAY], self._exc_sum / P.RECORD_EVERY)
            self._exc_sum = 0.0
            self._exc_n = 0

    def handshake(self, frame: SenseFrame, peers: Mapping[int, Peer]) -> None:
        """One handshake (see the module docstring): a state of its own at a peer tick, or,
        with ``averaged`` handshake states, one step of the 10 whose mean is a state."""
        state = handshake_state(self.robot_id, frame, peers, P.CHAIN_DISTANCE, self._sensor_since)
        if not self.averaged_handshakes:
            if state is not None:
                self._record(self.arrays[SENSOR_ARRAY], state)
            return
        if state is None:  # no neighbour near: not handshaking, a state begins afresh
            self._hs_n = 0
            self._hs_sum = 0.0
            return
        self._hs_sum += state
        self._hs_n += 1
        if self._hs_n == P.RECORD_EVERY:
            self._record(self.arrays[SENSOR_ARRAY], self._hs_sum / P.RECORD_EVERY)
            self._hs_n = 0
            self._hs_sum = 0.0

    def _record(self, array: DetectionArray, state: float) -> None:
        array.record(state)
        if self.enabled and array.fault():
            subsystem = DIAGNOSIS[array.name]
            if subsystem not in self._flagged:
                self._flagged.add(subsystem)
                self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- recovery -----------------------------------------------------------------------------

    def serviced(self, subsystems: Sequence[str], tick: int = 0) -> None:
        """Maintenance completed on ``subsystems`` (reported at ``tick``): clear their flags and
        empty their arrays."""
        for s in subsystems:
            self._flagged.discard(s)
            for name in ARRAYS_OF.get(s, ()):
                self.arrays[name].clear()
            if s == "motor":
                self._loco_n = 0
            elif s == "sensor":
                self._sensor_since = tick
                self._hs_n = 0
                self._hs_sum = 0.0
            elif s == "excavation":
                self._exc_n = 0
                self._exc_sum = 0.0
        self.flags = [s for s in P.SUBSYSTEMS if s in self._flagged]

    # --- telemetry ----------------------------------------------------------------------------

    def medians(self) -> dict[str, float | None]:
        return {n: a.median() for n, a in self.arrays.items()}

    def fill(self) -> dict[str, int]:
        return {n: len(a) for n, a in self.arrays.items()}
