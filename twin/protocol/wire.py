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

from typing import Any, ClassVar

import msgspec

from twin.protocol import params as P
from twin.protocol.commands import (
    DEGRADE_TARGETS,
    SPEED_RANGE,
    CommandReply,
    ControlCommand,
    MaintainCommand,
    ReplayCommand,
    ReplayStatus,
)
from twin.protocol.keys import DEFAULT_PREFIX, MAX_ROBOT_ID, Keys
from twin.protocol.message import (
    ANGLE,
    COORD,
    RATE,
    ROBOT,
    SCHEMA_VERSION,
    STATE_NAME,
    SUBSYSTEM,
    TICK,
    TIME,
    UNIT,
    WHEEL,
    Message,
    decode,
)
from twin.protocol.wire_fields import (
    MAX_PAYLOAD_BYTES,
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
from twin.protocol.wire_records import RESULTS, ROBOT_TRUTH, RUN_CONFIG, RUNNING_METRICS
from twin.protocol.wire_struct import typed_by_schema

__all__ = [
    "DEFAULT_PREFIX",
    "MAX_PAYLOAD_BYTES",
    "MAX_ROBOT_ID",
    "SCHEMA_VERSION",
    "DEGRADE_TARGETS",
    "SPEED_RANGE",
    "Keys",
    "Message",
    "decode",
    "RejectCounter",
    "WireError",
    "unpack",
    "wrap_angle",
    "CommandReply",
    "ControlCommand",
    "MaintainCommand",
    "ReplayCommand",
    "ReplayStatus",
    "SenseFrame",
    "Act",
    "Peer",
    "AgentState",
    "WorldState",
    "Event",
    "RunInfo",
    "RunResults",
]


@typed_by_schema
class SenseFrame(Message):
    """World -> agent, every control step: what robot ``robot``'s own sensors read at ``tick``.

    ``proximity_m``: 7 ray ranges from the body surface at -90..90 deg (PROXIMITY_RANGE = nothing).
    ``rb``: range-and-bearing receipts ``[emitter, range_m, bearing_rad]`` of every emitter whose
    (degraded) emission reached this robot; emitter 0 is the reference beacon.
    ``power``: measured draw this step ``[wheel_left, wheel_right, sensing, excavation]`` P0/s.
    ``peers_expected``: in lockstep, the robots whose peer message of the last peer tick was sent
    (the agent waits for those before it acts, so runs are deterministic).
    ``beacon_heard``: the reference beacon received this robot's emission this step (its
    confirmation, as a neighbour's ``Peer.heard`` is; absent from older senders: false).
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
    beacon_heard: bool = False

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
        "beacon_heard": Bool,
    }


@typed_by_schema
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


@typed_by_schema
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


@typed_by_schema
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


@typed_by_schema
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
        "robots": ListOf(ROBOT_TRUTH, MAX_ROBOT_ID),
        "soil_face_x": ListOf(COORD, 64),
        "soil_face_mass": ListOf(Float(0.0, 1.0), 64),
        "metrics": RUNNING_METRICS,
    }


@typed_by_schema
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


@typed_by_schema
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
    recalled: list = msgspec.field(default_factory=list)  # robots an operator has recalled home

    SCHEMA: ClassVar[dict[str, Any]] = {
        "status": Str(16, STATUSES),
        "tick": TICK,
        "t": TIME,
        "config": RUN_CONFIG,
        "version": Str(32),
        "demo": Bool,
        "recalled": ListOf(ROBOT, MAX_ROBOT_ID),
    }


@typed_by_schema
class RunResults(Message):
    """World -> anyone, once at the run's end: the results body (the ``--out`` JSON's content),
    so that a recording of the bus holds the run's final metrics."""

    results: dict

    SCHEMA: ClassVar[dict[str, Any]] = {"results": RESULTS}
