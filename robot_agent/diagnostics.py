"""Periodic self-diagnosis (``RunConfig.diagnostics == "periodic"``): a short dig-tool check.

The paper's own weakness: "excavation faults are usually detected late [...] because the
excavation array is only populated while a robot excavates", and its proposed fix, "robots
could periodically run a self-diagnosis of actuators they use rarely". A robot digs only at the
face, for a few seconds a trip, so its excavation array is seldom refreshed. Here a robot parked
at its slot in the charging zone runs the tool for ``CHECK_STEPS`` steps, at most once every
``PERIOD_STEPS``: the world draws excavation power whenever the tool is commanded, soil or not
(``p_E (0.02 + N(0, 0.002))``), so the check's draws are the same quantity the excavation array
holds and go into it (:meth:`robot_agent.detectors.pfddr.Pfddr.tool_check`).

Our choices: the check runs while the robot charges (the charger covers the tool's 2 %/s and
the robot stays parked anyway), and at every other stop at its slot too (after a deposit) when
a check is due, charging meanwhile. It lasts ``CHECK_S`` = 3 s, i.e. 30 draws: three recorded
states more than half of a 50-state array, so that one check moves the median by itself when
the tool has degraded past the threshold since the last dig.
"""

from __future__ import annotations

from twin.protocol import params as P

PERIOD_S = 120.0  # at most one check every two minutes of simulated time (tuned, docs/model.md)
CHECK_S = 3.0  # 30 draws: 3 states over half the excavation array
PERIOD_STEPS = round(PERIOD_S / P.DT)
CHECK_STEPS = round(CHECK_S / P.DT)


class ToolCheck:
    """When one robot runs its dig-tool check (ticks of the control clock)."""

    __slots__ = ("_started", "_left")

    def __init__(self) -> None:
        self._started = -PERIOD_STEPS  # the first stop at the slot may check
        self._left = 0  # steps of the running check still to go

    def due(self, tick: int) -> bool:
        """A check is running, or may start at ``tick``."""
        return self._left > 0 or tick - self._started >= PERIOD_STEPS

    def dig(self, tick: int) -> bool:
        """Whether to command the tool at ``tick`` (the robot is parked at its slot)."""
        if self._left == 0:
            if tick - self._started < PERIOD_STEPS:
                return False
            self._started = tick
            self._left = CHECK_STEPS
        self._left -= 1
        return True

    def abort(self) -> None:
        """The robot is being serviced: a running check ends, to be run again afterwards."""
        if self._left:
            self._left = 0
            self._started = -PERIOD_STEPS

    @property
    def running(self) -> bool:
        return self._left > 0
