"""Gradual hardware degradation: four severity coefficients per robot and their growth.

"each faulty subsystem's dc += 0.01 with probability 0.15 per second" (isolation experiments);
"we initialise each fault type with a random probability (between 1% and 15% per second of
simulated time) of its corresponding degradation severity coefficient increasing by 0.01"
(combination). Maintenance sets a coefficient back to zero: "Once a robot has received
maintenance on a given sensor or actuator, its corresponding degradation severity coefficient is
set to zero."

The world owns the random generator; this module only consumes the uniform draws it is given.
"""

from __future__ import annotations

from collections.abc import Sequence

from twin.protocol.config import RunConfig

#: The coefficients, in this order everywhere (dc lists, uniform draw blocks, results).
COEFFS = ("sensor", "motor_left", "motor_right", "excavation")
SENSOR, MOTOR_LEFT, MOTOR_RIGHT, EXCAVATION = range(4)
#: Which coefficients a PFDDR subsystem name covers: a motor fault is diagnosed for both wheels.
SUBSYSTEM_COEFFS = {
    "sensor": (SENSOR,),
    "motor": (MOTOR_LEFT, MOTOR_RIGHT),
    "excavation": (EXCAVATION,),
}
N_COEFFS = len(COEFFS)


def scenario_rates(config: RunConfig, combined: Sequence[Sequence[float]]) -> list[list[float]]:
    """Per-second growth probability of every coefficient of every robot.

    Args:
        config: the run; ``scenario`` and ``faulty`` pick who degrades, ``fault_rate`` how fast.
        combined: one row per robot of three rates (sensor, motor, excavation), already drawn
            from U(combined_rate_min, combined_rate_max); used only by the ``combined`` scenario
            (the world draws them in every scenario so that all scenarios share a noise stream).

    Returns:
        ``rates[robot_index][coeff]`` in the order of :data:`COEFFS`. Both wheels share the motor
        rate but grow independently.
    """
    n = config.robots
    rates = [[0.0] * N_COEFFS for _ in range(n)]
    s = config.scenario
    if s == "combined":
        for i in range(n):
            sensor, motor, excavation = (float(v) for v in combined[i])
            rates[i] = [sensor, motor, motor, excavation]
    elif s in SUBSYSTEM_COEFFS:
        for i in range(min(config.faulty, n)):
            for c in SUBSYSTEM_COEFFS[s]:
                rates[i][c] = config.fault_rate
    elif s != "ideal":
        raise ValueError(f"unknown scenario {s!r}")
    return rates


class Degradation:
    """Severity coefficients of every robot.

    Args:
        rates: from :func:`scenario_rates`.
        dc_step: increment of one growth event (paper: 0.01).
    """

    def __init__(self, rates: list[list[float]], dc_step: float):
        self.rates = [list(r) for r in rates]
        self.dc_step = dc_step
        self.n = len(rates)
        self.dc = [[0.0] * N_COEFFS for _ in range(self.n)]
        # Only coefficients that can grow are visited each second.
        self._growing = [(i, c) for i in range(self.n) for c in range(N_COEFFS) if rates[i][c] > 0]

    def draws_per_second(self) -> int:
        """Size of the uniform block :meth:`second` consumes (always the same, for determinism)."""
        return self.n * N_COEFFS

    def second(self, u: Sequence[float], alive: Sequence[bool]) -> None:
        """One simulated second of wear: each coefficient grows by ``dc_step`` if ``u < rate``.

        ``u`` holds ``n * 4`` uniform draws in robot-major, :data:`COEFFS` order. A dead robot's
        hardware is no longer used, so it stops degrading: its final dc is its dc at death.
        """
        step = self.dc_step
        for i, c in self._growing:
            if alive[i] and u[i * N_COEFFS + c] < self.rates[i][c]:
                self.dc[i][c] += step

    def value(self, i: int, subsystem: str) -> float:
        """True dc of a PFDDR subsystem of robot index ``i`` (motor: the worse wheel)."""
        return max(self.dc[i][c] for c in SUBSYSTEM_COEFFS[subsystem])

    def repair(self, i: int, subsystem: str) -> None:
        """Maintenance done: the subsystem's coefficients are set to zero (motor: both wheels)."""
        for c in SUBSYSTEM_COEFFS[subsystem]:
            self.dc[i][c] = 0.0

    def as_dict(self, i: int) -> dict[str, float]:
        return dict(zip(COEFFS, self.dc[i], strict=True))


class Maintenance:
    """Service sessions: "Performing maintenance on a sensor/actuator takes 5 seconds".

    A session services its subsystems one after another; each one done is repaired (its dc set
    to zero). The world decides when a session starts (auto: parked in the zone; operator: on
    command) and forbids motion while one runs.

    Args:
        n: number of robots.
        ticks_per_subsystem: control steps per subsystem (MAINTENANCE_S / DT).
    """

    def __init__(self, n: int, ticks_per_subsystem: int):
        self.ticks = ticks_per_subsystem
        self.queue: list[list[str]] = [[] for _ in range(n)]  # subsystems left, current first
        self.left = [0] * n  # steps left on the current subsystem

    def check(
        self, i: int, alive: bool, in_zone: bool, flagged: Sequence[str], asked: Sequence[str]
    ) -> tuple[tuple[str, ...], str]:
        """Whether an operator may service robot ``i`` now.

        Returns:
            ``(subsystems to service, "")``, or ``((), reason)`` with the reason it may not
            (worded to follow "robot <id> ").
        """
        if not alive:
            return (), "is depleted"
        if self.queue[i]:
            return (), "is already being serviced"
        if not in_zone:
            return (), "is not in the maintenance zone"
        if not flagged:
            return (), "has flagged nothing"
        chosen = tuple(dict.fromkeys(asked)) or tuple(flagged)
        missing = [s for s in chosen if s not in flagged]
        if missing:
            return (), f"has not flagged {', '.join(missing)} (flagged: {', '.join(flagged)})"
        return chosen, ""

    def start(self, i: int, subsystems: Sequence[str]) -> None:
        self.queue[i] = list(subsystems)
        self.left[i] = self.ticks

    def cancel(self, i: int) -> None:
        self.queue[i], self.left[i] = [], 0

    def advance(self, i: int, degradation: Degradation) -> str | None:
        """One control step of robot ``i``'s session; returns the subsystem finished, if any."""
        self.left[i] -= 1
        if self.left[i] > 0:
            return None
        done = self.queue[i].pop(0)
        degradation.repair(i, done)
        self.left[i] = self.ticks if self.queue[i] else 0
        return done
