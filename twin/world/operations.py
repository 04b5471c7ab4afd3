"""The world's operations, asked by the operator and by the agents: servicing a robot, the
maintenance mode, recalls, injected degradation, placing a robot, and the events they raise.

A mixin of :class:`twin.world.world.World`, which holds the state (declared in
:class:`twin.world.host.WorldHost`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from twin.protocol.wire import Event
from twin.world.degradation import (
    COEFFS,
    SUBSYSTEM_COEFFS,
)
from twin.world.host import WorldHost


class Operations(WorldHost):
    """Operator commands and their events; mixed into the world."""

    def _new_request(self, i: int, request: Sequence[str]) -> None:
        """Record subsystems newly flagged by robot ``i``: each is one detection."""
        req = tuple(dict.fromkeys(request))  # de-duplicated, in the agent's order
        old = self._request[i]
        if req != old:
            for s in req:
                if s not in old:
                    dc = self.degradation.value(i, s)  # true dc; motor: the worse wheel
                    rec = self.metrics.detection(i + 1, s, self.t, dc)
                    note = " (false alarm)" if rec["false_alarm"] else ""
                    self._event("fault_raised", i + 1, f"{s} at dc {dc:.2f}{note}")
            self._request[i] = req

    def _start_service(self, i: int, subsystems: Sequence[str]) -> None:
        """One maintenance visit: MAINTENANCE_S per subsystem, one after another."""
        self.maintenance.start(i, subsystems)
        self._waiting[i] = False
        self.metrics.maintenance_visits[i] += 1
        self._event("maintenance_started", i + 1, ", ".join(subsystems))

    def set_responsive(self, robot: int, responsive: bool) -> None:
        """An agent died or froze (False): its body stops and it emits no ultrasound."""
        self._check_robot(robot)
        self.responsive[robot - 1] = bool(responsive)

    def service(self, robot: int, subsystems: Sequence[str] = ()) -> tuple[bool, str]:
        """Operator maintenance: service ``subsystems`` (empty: all flagged) of ``robot``.

        Accepted in either maintenance mode. Returns ``(True, "servicing motor, sensor")`` when
        service starts, else ``(False, reason)``.
        """
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        i = robot - 1
        in_zone = self.layout.in_zone(self._x[i], self._y[i])
        asked, refusal = self.maintenance.check(
            i, self.alive[i], in_zone, self._request[i], subsystems
        )
        if refusal:
            return False, f"robot {robot} {refusal}"
        self._start_service(i, asked)
        return True, f"servicing {', '.join(asked)}"

    @property
    def maintenance_mode(self) -> str:
        """``auto`` (parked robots are serviced on arrival) or ``operator`` (on command)."""
        return "auto" if self._auto else "operator"

    def set_maintenance_mode(self, mode: str) -> tuple[bool, str]:
        """Switch between ``auto`` and ``operator`` maintenance; robots already waiting for the
        operator are serviced at the next step once it is ``auto``."""
        if mode not in ("auto", "operator"):
            return False, f"unknown maintenance mode {mode!r} (auto or operator)"
        self._auto = mode == "auto"
        return True, f"maintenance {mode}"

    def set_recall(self, robot: int, on: bool) -> tuple[bool, str]:
        """Operator recall: robot ``robot``'s frames carry ``recall`` until it is withdrawn."""
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        if on and not self.alive[robot - 1]:
            return False, f"robot {robot} is depleted"
        self.recall[robot - 1] = bool(on)
        return True, f"robot {robot} {'recalled' if on else 'released'}"

    def inject_degradation(self, robot: int, subsystem: str, amount: float) -> tuple[bool, str]:
        """Demonstration: raise ``subsystem``'s dc (a PFDDR name, motor = both wheels, or one
        wheel's ``motor_left``/``motor_right``) of ``robot`` by ``amount``, capped at 1."""
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        coeffs = SUBSYSTEM_COEFFS.get(subsystem)
        if coeffs is None and subsystem in COEFFS:
            coeffs = (COEFFS.index(subsystem),)
        if coeffs is None:
            return False, f"unknown subsystem {subsystem!r}"
        if not 0.0 < amount <= 1.0:
            return False, f"degradation {amount} must be in (0, 1]"
        if not self.alive[robot - 1]:
            return False, f"robot {robot} is depleted"
        dc = self.degradation.dc[robot - 1]
        for c in coeffs:
            dc[c] = min(1.0, dc[c] + amount)
        return True, f"robot {robot} {subsystem} dc now {max(dc[c] for c in coeffs):.2f}"

    def place(self, robot: int, x: float, y: float, heading_rad: float = 0.0) -> None:
        """Put a robot's body at a pose (scenario set-up, tests); the next frame shows it there."""
        self._check_robot(robot)
        i, body = robot - 1, self._bodies[robot - 1]
        body.position, body.angle = (x, y), heading_rad
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        self._drives[i].velocity, self._drives[i].angular_velocity = (0.0, 0.0), 0.0
        self._moving[i] = False
        self._space.reindex_shapes_for_body(body)
        self._x[i], self._y[i], self._th[i] = float(x), float(y), float(heading_rad)
        if self.alive[i]:
            c, s = math.cos(heading_rad), math.sin(heading_rad)
            self._contact[i] = self._tool_contact(x, y, c, s)

    def _check_robot(self, robot: int) -> None:
        if not 1 <= robot <= self.n:
            raise ValueError(f"unknown robot {robot} (robots are 1..{self.n})")

    def _event(self, kind: str, robot: int, detail: str) -> None:
        self._events.append(Event(self.tick, self.t, kind, robot, detail))

    def drain_events(self) -> list[Event]:
        """Events since the last call, oldest first."""
        out, self._events = self._events, []
        return out
