"""The wire: every key expression and every message schema of swarm-twin, in one module.

Reading this file tells you the whole protocol (``docs/protocol.md`` says the same in prose).
All payloads are msgpack maps with a schema version ``"v"``. A receiver decodes with
:func:`decode`, which either returns a validated message or raises :class:`WireError` naming
the first bad field; processes count and drop such messages (see :class:`RejectCounter`) and
never let them change the world.

Key space, under a configurable prefix (default ``swarm/@v1``) and a run id::

    <prefix>/<run>/robot/<id>/sense     world -> agent    SenseFrame, every control step
    <prefix>/<run>/robot/<id>/act       agent -> world    Act, every control step
    <prefix>/<run>/robot/<id>/peer      agent -> agents   Peer, 10 Hz (self-estimated state)
    <prefix>/<run>/robot/<id>/state     agent -> anyone   AgentState, 10 Hz (telemetry)
    <prefix>/<run>/world/state          world -> anyone   WorldState, 10 Hz (ground truth)
    <prefix>/<run>/world/events         world -> anyone   Event
    <prefix>/<run>/world/run            world -> anyone   RunInfo, 1 Hz and on change
    <prefix>/<run>/world/results        world -> anyone   RunResults, once at the run's end
    <prefix>/<run>/world/config         queryable         reply: RunInfo (config of this run)
    <prefix>/<run>/world/cmd/maintain   queryable         MaintainCommand -> CommandReply
    <prefix>/<run>/world/cmd/control    queryable         ControlCommand -> CommandReply
    <prefix>/<run>/alive/world          liveliness token of the world process
    <prefix>/<run>/alive/robot/<id>     liveliness token of agent <id> (declared once subscribed)
    <prefix>/<run>/alive/dashboard/<n>  liveliness token of a dashboard
    <prefix>/<run>/replay/cmd           queryable (replay) ReplayCommand -> ReplayStatus
    <prefix>/<run>/replay/status        replay -> anyone  ReplayStatus, 1 Hz and on change
    <prefix>/<run>/record/flush         a recorder's barrier to itself as it closes (ignore)
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import msgpack

from twin.protocol import params as P
from twin.protocol.wire_fields import (
    MAX_PAYLOAD_BYTES,
    Any_,
    Bool,
    Float,
    Int,
    ListOf,
    MapOf,
    Optional,
    RejectCounter,
    Str,
    Tuple,
    WireError,
    unpack,
    wrap_angle,
)

__all__ = ["MAX_PAYLOAD_BYTES", "RejectCounter", "WireError", "unpack", "wrap_angle"]

SCHEMA_VERSION = 1
DEFAULT_PREFIX = "swarm/@v1"
MAX_ROBOT_ID = 1000

# --- key expressions -------------------------------------------------------------------------


class Keys:
    """Key expressions of one run. ``Keys("run7").sense(3)`` -> ``swarm/@v1/run7/robot/3/sense``."""

    def __init__(self, run: str = "default", prefix: str = DEFAULT_PREFIX):
        for name, value in (("run", run), ("prefix", prefix)):
            if not value or any(c in value for c in "*$?#") or value.strip("/") != value:
                raise ValueError(
                    f"{name} {value!r} must be a non-empty key expression chunk without "
                    "wildcards and without leading or trailing '/'"
                )
        if "/" in run:
            raise ValueError(f"run {run!r} must be a single chunk (no '/')")
        self.run = run
        self.prefix = prefix
        self.root = f"{prefix}/{run}"

    def _robot(self, robot: int, leaf: str) -> str:
        return f"{self.root}/robot/{robot}/{leaf}"

    def sense(self, robot: int) -> str:
        return self._robot(robot, "sense")

    def act(self, robot: int) -> str:
        return self._robot(robot, "act")

    def peer(self, robot: int) -> str:
        return self._robot(robot, "peer")

    def state(self, robot: int) -> str:
        return self._robot(robot, "state")

    def all_robots(self, leaf: str) -> str:
        """Wildcard over every robot, e.g. ``all_robots("act")``."""
        return f"{self.root}/robot/*/{leaf}"

    @property
    def world_state(self) -> str:
        return f"{self.root}/world/state"

    @property
    def world_events(self) -> str:
        return f"{self.root}/world/events"

    @property
    def world_run(self) -> str:
        return f"{self.root}/world/run"

    @property
    def world_results(self) -> str:
        return f"{self.root}/world/results"

    @property
    def replay_cmd(self) -> str:
        return f"{self.root}/replay/cmd"

    @property
    def replay_status(self) -> str:
        return f"{self.root}/replay/status"

    @property
    def world_config(self) -> str:
        return f"{self.root}/world/config"

    @property
    def cmd_maintain(self) -> str:
        return f"{self.root}/world/cmd/maintain"

    @property
    def cmd_control(self) -> str:
        return f"{self.root}/world/cmd/control"

    @property
    def alive_world(self) -> str:
        return f"{self.root}/alive/world"

    def alive_robot(self, robot: int) -> str:
        return f"{self.root}/alive/robot/{robot}"

    @property
    def alive_robots(self) -> str:
        return f"{self.root}/alive/robot/*"

    def alive_dashboard(self, name: str) -> str:
        return f"{self.root}/alive/dashboard/{name}"

    def robot_id(self, key: str) -> int | None:
        """The robot id of ``<root>/robot/<id>/<leaf>`` or ``<root>/alive/robot/<id>``, else None.

        Only keys of this run count, and only ASCII decimal ids in [1, MAX_ROBOT_ID].
        """
        key = str(key)
        head = self.root + "/"
        if not key.startswith(head):
            return None
        parts = key[len(head):].split("/")
        if len(parts) != 3:
            return None
        if parts[0] == "robot":
            token = parts[1]
        elif parts[0] == "alive" and parts[1] == "robot":
            token = parts[2]
        else:
            return None
        if not (token.isascii() and token.isdigit() and len(token) <= 6):
            return None
        n = int(token)
        return n if 1 <= n <= MAX_ROBOT_ID else None


SUBSYSTEM = Str(16, P.SUBSYSTEMS)
ROBOT = Int(1, MAX_ROBOT_ID)
TICK = Int(0, 2**53)
TIME = Float(0.0, 1e9)
ANGLE = Float(-4.0, 4.0)  # radians, wrapped to [-pi, pi] by senders; slack for rounding
COORD = Float(-1e4, 1e4)
WHEEL = Float(-P.V_MAX * 1.0001, P.V_MAX * 1.0001)
UNIT = Float(0.0, 1.0)
RATE = Float(0.0, 10.0)  # P0 per second
STATE_NAME = Str(32)


# --- messages --------------------------------------------------------------------------------


@dataclass(slots=True)
class Message:
    """Base of all messages: msgpack map of the dataclass fields plus ``"v"``."""

    SCHEMA: ClassVar[dict[str, Any]] = {}

    def to_dict(self) -> dict[str, Any]:
        d = {"v": SCHEMA_VERSION}
        for name in self.SCHEMA:  # the schema lists every field (dataclasses.fields is slow)
            d[name] = getattr(self, name)
        return d

    def to_msgpack(self) -> bytes:
        return msgpack.packb(self.to_dict(), use_bin_type=True)

    @classmethod
    def from_dict(cls, d: Any):
        if type(d) is not dict:
            raise WireError(f"{cls.__name__}: payload must be a msgpack map")
        v = d.get("v")
        if type(v) is not int or v != SCHEMA_VERSION:
            raise WireError(
                f"{cls.__name__}.v: unknown schema version {v!r}, want {SCHEMA_VERSION}"
            )
        kwargs = {}
        for name, check in cls.SCHEMA.items():
            if name not in d:
                if name in _optional_fields(cls):
                    continue  # the dataclass default applies
                raise WireError(f"{cls.__name__}.{name}: missing")
            try:
                kwargs[name] = check(d[name])
            except WireError as e:
                raise WireError(f"{cls.__name__}.{name}: {e}") from None
        return cls(**kwargs)

    @classmethod
    def from_msgpack(cls, payload: bytes):
        return cls.from_dict(unpack(payload))


_OPTIONAL_CACHE: dict[type, frozenset[str]] = {}


def _optional_fields(cls: type) -> frozenset[str]:
    """Fields with a dataclass default: a sender may omit them (additive schema changes)."""
    got = _OPTIONAL_CACHE.get(cls)
    if got is None:
        got = frozenset(
            f.name
            for f in fields(cls)
            if f.default is not MISSING or f.default_factory is not MISSING
        )
        _OPTIONAL_CACHE[cls] = got
    return got


@dataclass(slots=True)
class SenseFrame(Message):
    """World -> agent, every control step: what robot ``robot``'s own sensors read at ``tick``.

    ``proximity_m``: 7 ray ranges from the body surface at -90..90 deg (PROXIMITY_RANGE = nothing).
    ``rb``: range-and-bearing receipts ``[emitter, range_m, bearing_rad]`` of every emitter whose
    (degraded) emission reached this robot; emitter 0 is the reference beacon.
    ``power``: measured draw this step ``[wheel_left, wheel_right, sensing, excavation]`` P0/s.
    ``peers_expected``: in lockstep, the robots whose peer message of the last peer tick was sent
    (the agent waits for those before it acts, so runs are deterministic).
    """

    tick: int
    t: float
    robot: int
    alive: bool
    proximity_m: list
    heading_rad: float
    wheel_mps: list
    battery: float
    payload: float
    tool_contact: bool
    excavating: bool
    power: list
    rb: list
    charging: bool
    maintenance: list
    serviced: list
    waiting_operator: bool
    recall: bool
    peers_expected: list

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "t": TIME,
        "robot": ROBOT,
        "alive": Bool,
        "proximity_m": ListOf(Float(0.0, P.PROXIMITY_RANGE), 7, exact=7),
        "heading_rad": ANGLE,
        "wheel_mps": ListOf(WHEEL, 2, exact=2),
        "battery": UNIT,
        "payload": UNIT,
        "tool_contact": Bool,
        "excavating": Bool,
        "power": ListOf(RATE, 4, exact=4),
        "rb": ListOf(Tuple(Int(0, MAX_ROBOT_ID), Float(0.0, 100.0), ANGLE), MAX_ROBOT_ID),
        "charging": Bool,
        "maintenance": ListOf(SUBSYSTEM, 3),
        "serviced": ListOf(SUBSYSTEM, 3),
        "waiting_operator": Bool,
        "recall": Bool,
        "peers_expected": ListOf(ROBOT, MAX_ROBOT_ID),
    }


@dataclass(slots=True)
class Act(Message):
    """Agent -> world, every control step: the commands of robot ``robot`` for ``tick``.

    ``charge`` asks the charger of the zone for power (10 %/s while parked in the zone).
    ``maintenance_request`` lists the subsystems PFDDR has flagged; the world services them when
    the robot is parked in the zone. ``localised`` and ``state`` are self-reports, used only for
    the experiment's metrics, never for physics.
    """

    tick: int
    robot: int
    wheel_mps: list
    excavate: bool
    deposit: bool
    charge: bool
    maintenance_request: list
    localised: bool
    state: str

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "robot": ROBOT,
        "wheel_mps": ListOf(WHEEL, 2, exact=2),
        "excavate": Bool,
        "deposit": Bool,
        "charge": Bool,
        "maintenance_request": ListOf(SUBSYSTEM, 3),
        "localised": Bool,
        "state": STATE_NAME,
    }


@dataclass(slots=True)
class Peer(Message):
    """Agent -> agents, 10 Hz: self-estimated state shared over the radio (DW1000-like).

    ``hops``: links to the reference beacon through the range-and-bearing chain (1 = sees the
    beacon). ``heard``: emitters whose ultrasonic emission this robot received at ``tick``; the
    sensing handshake of PFDDR checks whether its neighbours heard it.
    """

    tick: int
    robot: int
    x: float
    y: float
    heading_rad: float
    localised: bool
    hops: int
    heard: list
    state: str
    flags: list
    battery: float

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "robot": ROBOT,
        "x": COORD,
        "y": COORD,
        "heading_rad": ANGLE,
        "localised": Bool,
        "hops": Int(0, 255),
        "heard": ListOf(Int(0, MAX_ROBOT_ID), MAX_ROBOT_ID),
        "state": STATE_NAME,
        "flags": ListOf(SUBSYSTEM, 3),
        "battery": UNIT,
    }


@dataclass(slots=True)
class AgentState(Message):
    """Agent -> anyone, 10 Hz: what the agent believes (for dashboards; never read by the world)."""

    tick: int
    t: float
    robot: int
    state: str
    x: float
    y: float
    heading_rad: float
    localised: bool
    hops: int
    battery: float
    payload: float
    flags: list
    pfddr: bool
    medians: dict
    thresholds: dict
    fill: dict

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "t": TIME,
        "robot": ROBOT,
        "state": STATE_NAME,
        "x": COORD,
        "y": COORD,
        "heading_rad": ANGLE,
        "localised": Bool,
        "hops": Int(0, 255),
        "battery": UNIT,
        "payload": UNIT,
        "flags": ListOf(SUBSYSTEM, 3),
        "pfddr": Bool,
        "medians": MapOf(Optional(Float(-1e6, 1e6))),
        "thresholds": MapOf(Float(-1e6, 1e6)),
        "fill": MapOf(Int(0, 1 << 16)),
    }


@dataclass(slots=True)
class WorldState(Message):
    """World -> anyone, 10 Hz: ground truth for dashboards and recorders.

    ``robots``: one map per robot with ``id, x, y, heading_rad, battery, payload, alive,
    responsive, range_m, in_zone, dc {sensor, motor_left, motor_right, excavation},
    maintenance [..], waiting_operator``. ``soil_face_x``: x of the first remaining block of each
    corridor row; ``soil_face_mass``: its remaining mass (M_R). ``metrics``: running totals.
    """

    tick: int
    t: float
    robots: list
    soil_face_x: list
    soil_face_mass: list
    metrics: dict

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "t": TIME,
        "robots": ListOf(MapOf(Any_), MAX_ROBOT_ID),
        "soil_face_x": ListOf(COORD, 64),
        "soil_face_mass": ListOf(Float(0.0, 1.0), 64),
        "metrics": MapOf(Any_),
    }


@dataclass(slots=True)
class Event(Message):
    """World -> anyone: something a person wants in a log (fault raised, robot depleted, ...)."""

    KINDS: ClassVar[tuple[str, ...]] = (
        "fault_raised",
        "maintenance_started",
        "maintenance_done",
        "robot_depleted",
        "agent_lost",
        "agent_rejoined",
        "block_excavated",
        "run_started",
        "run_ended",
        "command_refused",
        "command_accepted",
    )

    tick: int
    t: float
    kind: str
    robot: int
    detail: str

    SCHEMA: ClassVar[dict[str, Any]] = {
        "tick": TICK,
        "t": TIME,
        "kind": Str(32, KINDS),
        "robot": Int(0, MAX_ROBOT_ID),  # 0: not about one robot
        "detail": Str(256),
    }


@dataclass(slots=True)
class RunInfo(Message):
    # the docstring's first line is the description of recordings' schemas: kept word for word
    # (RunConfig is twin.protocol.config's)
    """World -> anyone: the run's status and its full configuration (``twin.config.RunConfig``)."""  # noqa: E501

    STATUSES: ClassVar[tuple[str, ...]] = ("waiting", "running", "paused", "ended")

    status: str
    tick: int
    t: float
    config: dict
    version: str
    demo: bool = False  # the world accepts ControlCommand "degrade" (swarm-twin up --demo)
    recalled: list = field(default_factory=list)  # robots an operator has recalled home

    SCHEMA: ClassVar[dict[str, Any]] = {
        "status": Str(16, STATUSES),
        "tick": TICK,
        "t": TIME,
        "config": MapOf(Any_),
        "version": Str(32),
        "demo": Bool,
        "recalled": ListOf(ROBOT, MAX_ROBOT_ID),
    }


@dataclass(slots=True)
class RunResults(Message):
    """World -> anyone, once at the run's end: the results body (the ``--out`` JSON's content),
    so that a recording of the bus holds the run's final metrics."""

    results: dict

    SCHEMA: ClassVar[dict[str, Any]] = {"results": MapOf(Any_)}


@dataclass(slots=True)
class MaintainCommand(Message):
    """Operator -> world (query payload on ``world/cmd/maintain``): service a robot.

    ``subsystems`` empty means every subsystem the robot has flagged. ``token`` authorises the
    operator where the world requires one (empty otherwise).
    """

    robot: int
    subsystems: list = field(default_factory=list)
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


@dataclass(slots=True)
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


@dataclass(slots=True)
class CommandReply(Message):
    """World -> operator: whether a command was accepted, and why not."""

    ok: bool
    reason: str

    SCHEMA: ClassVar[dict[str, Any]] = {"ok": Bool, "reason": Str(256)}


@dataclass(slots=True)
class ReplayCommand(Message):
    """Anyone -> replay (query payload on ``replay/cmd``): ``pause``, ``resume``, ``toggle``,
    ``speed`` (set ``speed``; 0 = as fast as possible), ``stop`` (end the replay now) or
    ``status`` (change nothing)."""

    ACTIONS: ClassVar[tuple[str, ...]] = ("pause", "resume", "toggle", "speed", "stop", "status")

    action: str
    speed: float = 1.0

    SCHEMA: ClassVar[dict[str, Any]] = {
        "action": Str(16, ACTIONS),
        "speed": Float(0.0, 1000.0),
    }


@dataclass(slots=True)
class ReplayStatus(Message):
    """Replay -> anyone: where a replay is (reply to ``replay/cmd``; also on ``replay/status``).

    ``position_s`` and ``duration_s`` are wall seconds of the recording; ``t`` is the simulated
    time of the newest replayed ``RunInfo``/``WorldState``.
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
    }


def decode(cls, payload: bytes, *, robot: int | None = None):
    """Decode and validate ``payload`` as ``cls``; if ``robot`` is given, the message must be
    about that robot (a message on robot 2's key claiming to be robot 3 is rejected)."""
    msg = cls.from_msgpack(payload)
    if robot is not None and getattr(msg, "robot", robot) != robot:
        raise WireError(f"{cls.__name__}.robot: {msg.robot} does not match key's robot {robot}")
    return msg
