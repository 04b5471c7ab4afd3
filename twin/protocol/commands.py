"""The wire's commands and their replies: maintenance and control of the world, and a replay's
control and status (the key space: twin.protocol.wire)."""

from __future__ import annotations

from typing import Any, ClassVar

import msgspec

from twin.protocol import params as P
from twin.protocol.keys import MAX_ROBOT_ID
from twin.protocol.message import ROBOT, SUBSYSTEM, TIME, Message
from twin.protocol.wire_fields import (
    Bool,
    Float,
    Int,
    ListOf,
    Str,
)
from twin.protocol.wire_struct import typed_by_schema


@typed_by_schema
class MaintainCommand(Message):
    """Operator -> world (query payload on ``world/cmd/maintain``): service a robot.

    ``subsystems`` empty means every subsystem the robot has flagged. ``token`` authorises the
    operator where the world requires one (empty otherwise).
    """

    robot: int
    subsystems: list = msgspec.field(default_factory=list)
    token: str = ""

    SCHEMA: ClassVar[dict[str, Any]] = {
        "robot": ROBOT,
        "subsystems": ListOf(SUBSYSTEM, 3),
        "token": Str(256),
    }


#: ControlCommand.speed bounds: slower is unwatchable, faster outruns one machine's agents.
SPEED_RANGE = (0.1, 50.0)
#: Subsystems a demo ``degrade`` may raise: PFDDR's names (motor: both wheels) or one wheel.
DEGRADE_TARGETS = (*P.SUBSYSTEMS, "motor_left", "motor_right")


@typed_by_schema
class ControlCommand(Message):
    """Operator -> world (query payload on ``world/cmd/control``): steer the run.

    ``action``: ``pause``, ``resume``, ``speed`` (real-time factor ``value`` in
    :data:`SPEED_RANGE`, realtime runs), ``reset`` (start afresh with ``seed``; -1 keeps the
    run's seed), ``recall`` (``on``: robot ``robot`` returns home and stays; off releases it),
    ``auto_maintenance`` (``on``: the world services parked robots itself; off: the operator
    does), ``degrade`` (demo mode only: raise robot ``robot``'s ``subsystem`` dc by ``value``).
    ``token`` authorises the operator where the world requires one.
    """

    ACTIONS: ClassVar[tuple[str, ...]] = (
        "pause", "resume", "speed", "reset", "recall", "auto_maintenance", "degrade",
    )  # fmt: skip

    action: str
    robot: int = 0
    value: float = 0.0
    on: bool = False
    seed: int = -1
    subsystem: str = ""
    token: str = ""

    SCHEMA: ClassVar[dict[str, Any]] = {
        "action": Str(32, ACTIONS),
        "robot": Int(0, MAX_ROBOT_ID),  # 0: not about one robot
        "value": Float(-1e6, 1e6),
        "on": Bool,
        "seed": Int(-1, 2**63 - 1),
        "subsystem": Str(16, ("", *DEGRADE_TARGETS)),
        "token": Str(256),
    }


@typed_by_schema
class CommandReply(Message):
    """World -> operator: whether a command was accepted, and why not."""

    ok: bool
    reason: str

    SCHEMA: ClassVar[dict[str, Any]] = {"ok": Bool, "reason": Str(256)}


@typed_by_schema
class ReplayCommand(Message):
    """Anyone -> replay (query payload on ``replay/cmd``): ``pause``, ``resume``, ``toggle``,
    ``speed`` (set ``speed``; 0 = as fast as possible), ``seek`` (go to ``position_s``, seconds
    into the recording, clamped to its length; paused or playing as before), ``stop`` (end the
    replay now) or ``status`` (change nothing)."""

    ACTIONS: ClassVar[tuple[str, ...]] = (
        "pause",
        "resume",
        "toggle",
        "speed",
        "seek",
        "stop",
        "status",
    )

    action: str
    speed: float = 1.0
    position_s: float = 0.0

    SCHEMA: ClassVar[dict[str, Any]] = {
        "action": Str(16, ACTIONS),
        "speed": Float(0.0, 1000.0),
        "position_s": Float(0.0, 1e9),
    }


@typed_by_schema
class ReplayStatus(Message):
    """Replay -> anyone: where a replay is (reply to ``replay/cmd``; also on ``replay/status``).

    ``position_s`` and ``duration_s`` are seconds of the recording's time (simulated time; the
    recorder's wall clock in msgpack recordings of before); ``t`` is the simulated time of the
    newest replayed ``RunInfo``/``WorldState``; ``seeks`` counts the seeks so far (a client
    that sees it change knows that what follows is the recording from another instant: the
    replay sends, before going on, the newest state of each topic and the latest events
    before that instant).
    """

    paused: bool
    speed: float
    position_s: float
    duration_s: float
    t: float
    messages: int
    total: int
    loop: bool
    done: bool
    reason: str = ""
    seeks: int = 0

    SCHEMA: ClassVar[dict[str, Any]] = {
        "paused": Bool,
        "speed": Float(0.0, 1000.0),
        "position_s": Float(0.0, 1e9),
        "duration_s": Float(0.0, 1e9),
        "t": TIME,
        "messages": Int(0, 2**53),
        "total": Int(0, 2**53),
        "loop": Bool,
        "done": Bool,
        "reason": Str(256),
        "seeks": Int(0, 2**53),
    }
