"""Deadlock windows: the ground-truth check that the swarm's traffic never stands still.

A *deadlock* (issue 11) is a window of at least ``WINDOW_S`` simulated seconds in which some
robot that is alive, not charging, not in maintenance and not waiting for the operator wants to
move (its controller reports a travelling state), yet none of those robots moves more than
``MOVE_M`` from where it was when the window opened. ``deadlocked_s`` is the windows' total
length. A robot that stands still because it has lost localisation is the paper's failure ("the
swarm completely lost the ability to localise itself"), not a traffic deadlock: unlocalised
robots are watched apart, by a second :class:`StallWatch` (``unlocalised_stalls``). So, by the
same token, are robots whose wheels no longer move them (ground truth: a wheel's noiseless speed
factor at the robot's load below ``params.IMMOBILE_SHARE``), the paper's motor failure ("every
robot left with it eventually cannot move"), by a third (``immobile_stalls``). The robots held
up behind one stay in the deadlock watch: they must pass it where there is room.

Pure and cheap: the world calls :meth:`StallWatch.observe` at peer ticks (10 Hz).
"""

from __future__ import annotations

from collections.abc import Mapping

#: "a window of at least 30 simulated seconds" (issue 11)
WINDOW_S = 30.0
#: "none of those robots moves more than 5 cm" (issue 11)
MOVE_M = 0.05
#: Controller states in which a robot wants to move (robot_agent.controller's travelling
#: states; ``lost`` is watched apart, with every unlocalised robot).
TRAVELLING = frozenset(("leave_zone", "to_face", "return"))
#: A travelling robot that reports its wheels no longer move it (robot_agent.drive_watch).
IMMOBILE = "immobile"
#: A robot standing for a person (the world counts those in the corridor apart: ``stranded``).
WAIT_OPERATOR = "wait_operator"


class StallWatch:
    """Windows in which a watched set of robots stands still.

    Args:
        window_s: a stall shorter than this is not counted.
        move_m: a watched robot that moves more than this ends the window.
    """

    def __init__(self, window_s: float = WINDOW_S, move_m: float = MOVE_M):
        self.window_s = window_s
        self._move2 = move_m * move_m
        self.count = 0  # closed windows of at least window_s
        self.total_s = 0.0  # their total length
        self._start: float | None = None  # the open window's start
        self._anchors: dict[int, tuple[float, float]] = {}
        self._t = 0.0

    def observe(self, t: float, watched: Mapping[int, tuple[float, float]]) -> None:
        """The robots watched at time ``t`` (id -> true position)."""
        if not watched:
            self._close()
            return
        anchors = self._anchors
        if self._start is not None:
            for i, (x, y) in watched.items():
                a = anchors.get(i)
                if a is not None and (x - a[0]) ** 2 + (y - a[1]) ** 2 > self._move2:
                    self._close()
                    break
        self._t = t  # the last time the open window still held
        if self._start is None:
            self._start = t
            self._anchors = dict(watched)
            return
        # robots that stopped being watched drop out; newcomers are anchored where they are
        self._anchors = {i: anchors.get(i, p) for i, p in watched.items()}

    def _close(self) -> None:
        t = self._t
        if self._start is not None and t - self._start >= self.window_s:
            self.count += 1
            self.total_s += t - self._start
        self._start = None
        self._anchors = {}

    def totals(self) -> tuple[int, float]:
        """``(windows, seconds)`` so far, the open window included if it is already long enough
        (the run may end inside it); the watch itself is left as it is."""
        count, total = self.count, self.total_s
        if self._start is not None and self._t - self._start >= self.window_s:
            count += 1
            total += self._t - self._start
        return count, round(total, 6)
