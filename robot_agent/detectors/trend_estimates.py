"""The trend detector's estimators: a degradation channel (recent median, binned slope, the
learnt rate across services) and the sensor's likelihood over dc from handshakes heard and
missed; both inverted through the published model (``twin.protocol.equations``). Used by
:class:`robot_agent.detectors.trend.TrendPfddr`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from twin.protocol import equations
from twin.protocol import params as P

BIN_S = 5.0  # states are averaged into bins of this length for the slope
N_BINS = 60  # bins kept (at most 300 s of history since the last service)
RECENT = 20  # states in the current estimate's median (motor, excavation: 2 s of use)
SENSOR_MEMORY_S = 20.0
SENSOR_LL_DROP = 0.5
SENSOR_LAPSE = 0.01
SENSOR_GRID = np.round(np.arange(0.0, 1.5 + 1e-9, 0.005), 6)
_SENSOR_D = np.array([equations.sensing_range(float(x)) for x in SENSOR_GRID])
_P_MAX = 2.0 - 1e-9


def dc_of_multiplier(p: float) -> float:
    """``twin.protocol.equations.dc_at_power_multiplier``, clipped to its domain (noise goes
    below 1)."""
    return equations.dc_at_power_multiplier(min(_P_MAX, max(1.0, p)))


class Channel:
    """The dc states of one coefficient since its last service: estimate and slope.

    Args:
        recent: states in the median of the current estimate.
        t0: time of the anchor (start of run or last service), where dc is 0.
    """

    __slots__ = ("recent", "t0", "t_last", "max_slope", "_last", "_bins", "_bin_t", "_bin_sum",
                 "_bin_n", "_bin_tsum", "_cache", "hist_dc", "hist_s")  # fmt: skip

    def __init__(self, recent: int = RECENT, t0: float = 0.0, max_slope: float = math.inf):
        self.recent = recent
        self.max_slope = max_slope
        self.hist_dc = self.hist_s = 0.0  # dc reached and time taken, over completed cycles
        self.reset(t0)

    def serviced(self, t: float) -> None:
        """The coefficient was reset to 0 at ``t``: bank this cycle's dc and duration into the
        history (the growth rate of a coefficient is a fixed property of the robot), restart."""
        dc = self.predict_at(t)
        if dc is not None and t > self.t0:
            self.hist_dc += dc
            self.hist_s += t - self.t0
        self.reset(t)

    def rate(self) -> float | None:
        """The growth rate learnt over completed cycles (None before the first service)."""
        if self.hist_s <= 0.0:
            return None
        return min(self.max_slope, self.hist_dc / self.hist_s)

    def predict_at(self, t: float, prior: bool = False) -> float | None:
        """dc at ``t``: the last estimate carried forward along the slope (a coefficient keeps
        degrading while unobserved). With ``prior`` (or without any state this cycle), at least
        what the learnt rate predicts since the anchor."""
        e, s = self.predict()
        rate = self.rate()
        if e is not None:
            e += s * (t - self.t_last)
        if rate is not None and (prior or e is None):
            p = rate * (t - self.t0)
            e = p if e is None else max(e, p)
        return e

    def reset(self, t0: float) -> None:
        self.t0 = self.t_last = t0
        self._last: deque[float] = deque(maxlen=self.recent)
        self._bins: deque[tuple[float, float]] = deque(maxlen=N_BINS)
        self._bin_t = -math.inf
        self._bin_sum = self._bin_tsum = 0.0
        self._bin_n = 0
        self._cache: tuple[float | None, float] | None = None

    def __len__(self) -> int:
        return len(self._last)

    def record(self, t: float, dc: float) -> None:
        """One state: estimated dc at sim time ``t``."""
        self._last.append(dc)
        self.t_last = t
        self._cache = None
        if t - self._bin_t >= BIN_S:
            self._close_bin()
            self._bin_t = t
        self._bin_sum += dc
        self._bin_tsum += t
        self._bin_n += 1

    def _close_bin(self) -> None:
        if self._bin_n:
            self._bins.append((self._bin_tsum / self._bin_n, self._bin_sum / self._bin_n))
        self._bin_sum = self._bin_tsum = 0.0
        self._bin_n = 0

    def predict(self) -> tuple[float | None, float]:
        """``(estimate(), slope())``, cached until the next state."""
        if self._cache is None:
            self._cache = (self.estimate(), self.slope())
        return self._cache

    def estimate(self) -> float | None:
        """Median of the last ``recent`` states (None before any)."""
        s = sorted(self._last)
        n = len(s)
        if n == 0:
            return None
        h = n >> 1
        return max(0.0, s[h] if n & 1 else 0.5 * (s[h - 1] + s[h]))

    def slope(self) -> float:
        """dc per second: least squares through ``(t0, 0)`` and the bins (open one included),
        within ``[0, max_slope]``."""
        pts = list(self._bins)
        if self._bin_n:
            pts.append((self._bin_tsum / self._bin_n, self._bin_sum / self._bin_n))
        sxy = sxx = 0.0
        for t, y in pts:
            dt = t - self.t0
            sxy += dt * y
            sxx += dt * dt
        return min(self.max_slope, max(0.0, sxy / sxx)) if sxx > 0.0 else 0.0


class SensorLikelihood:
    """Log-likelihood of dc_s on ``SENSOR_GRID`` from censored handshake observations."""

    __slots__ = ("ll", "n", "_t")

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.ll = np.zeros(len(SENSOR_GRID))
        self.n = 0.0  # forgotten count of observations
        self._t: float | None = None

    def add(self, t: float, observations: Sequence[tuple[float, bool]]) -> None:
        """Fold in ``(measured range, confirmed)`` pairs seen at sim time ``t``."""
        if self._t is not None and t > self._t:
            decay = math.exp(-(t - self._t) / SENSOR_MEMORY_S)
            self.ll *= decay
            self.n *= decay
        self._t = t
        for r, confirmed in observations:
            sigma = P.RB_RANGE_ERROR * max(r, 0.1)
            x = (_SENSOR_D - r) / sigma
            if not confirmed:
                x = -x
            phi = 1.0 / (1.0 + np.exp(-1.702 * x))  # logistic approximation of Phi
            self.ll += np.log(SENSOR_LAPSE + (1.0 - 2.0 * SENSOR_LAPSE) * phi)
            self.n += 1.0

    def estimate(self) -> float | None:
        """Smallest dc within ``SENSOR_LL_DROP`` of the best (None without observations)."""
        if self.n == 0.0:
            return None
        ok = np.nonzero(self.ll >= self.ll.max() - SENSOR_LL_DROP)[0]
        return float(SENSOR_GRID[ok[0]])
