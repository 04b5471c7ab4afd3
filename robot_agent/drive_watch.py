"""Whether this robot's own wheels still move it, read from its wheel encoders.

The paper's motor failure: "every robot left with it eventually cannot move and dies in the
tunnel". Until its battery runs out such a robot still wants to move, and the robots behind it
would wait for it as for any living robot: a standstill of the paper's failure that looked
like a traffic deadlock. The robot can tell from its own encoders that a wheel delivers only a
small share of the speed it commands. It says so in its peer messages (state ``immobile``) and
the others treat it as they treat a dead robot, an obstacle passed where there is room
(``robot_agent.traffic``). This is no fault detection: it flags nothing and sends nobody home
(it could not get there); PFDDR's power arrays see the fault near dc 0.3, long before a wheel
gives out (an empty wheel delivers half its speed at dc 1.5, a loaded one at dc 0.5).

Pure; one instance per robot, fed every control step.
"""

from __future__ import annotations

from collections.abc import Sequence

from twin.protocol import params as P

#: a wheel commanded slower than this says nothing of its motor (the noise of a slow command)
ACTIVE_MPS = P.WHEEL_ACTIVE_SHARE * P.V_MAX
#: share of the innovation per step a wheel is commanded: a time constant of 1 s at 100 Hz
GAIN = 0.01
#: a wheel delivering less than this share of its command moves the robot nowhere useful
IMMOBILE_SHARE = P.IMMOBILE_SHARE
#: above this share again the robot moves (hysteresis against the noise of the draw)
MOBILE_SHARE = 0.5
#: steps of commanded motion before any verdict (the mean needs a few time constants)
MIN_ACTIVE = 200


class DriveWatch:
    """Smoothed share of its command each wheel delivers, and the verdict ``immobile``."""

    __slots__ = ("share", "active", "immobile")

    def __init__(self) -> None:
        self.share = [1.0, 1.0]
        self.active = 0
        self.immobile = False

    def reset(self) -> None:
        """After maintenance (the motors are as new) or a revival."""
        self.share = [1.0, 1.0]
        self.active = 0
        self.immobile = False

    def observe(self, commanded: Sequence[float], delivered: Sequence[float]) -> bool:
        """The previous step's wheel commands and the speeds the encoders report for them;
        returns ``immobile``."""
        used = False
        share = self.share
        for k in (0, 1):
            c = commanded[k]
            if -ACTIVE_MPS < c < ACTIVE_MPS:
                continue
            c = P.V_MAX if c > P.V_MAX else -P.V_MAX if c < -P.V_MAX else c  # the world clamps
            share[k] += GAIN * (delivered[k] / c - share[k])
            used = True
        if used:
            self.active += 1
        worst = share[0] if share[0] < share[1] else share[1]
        if self.active >= MIN_ACTIVE and worst < IMMOBILE_SHARE:
            self.immobile = True
        elif worst > MOBILE_SHARE:
            self.immobile = False
        return self.immobile
