"""The maps inside ``twin.protocol.wire``'s messages, field by field: a robot's ground truth
(``WorldState.robots``), the running totals (``WorldState.metrics``), a run's configuration
(``RunInfo.config``) and the results body (``RunResults.results``).

Each is a :func:`~twin.protocol.wire_fields.Record`: the fields named here are checked where
present, and other keys pass unchecked, so a newer sender's additions do not make an older
receiver drop the message (as with unknown message fields). The world sends every field listed
(``tests/twin/launch/test_foxglove.py`` checks a recorded run's messages against the schemas
made from these records, unknown keys included).
"""

from __future__ import annotations

from typing import Any

from twin.protocol.config import FIELD_RULES
from twin.protocol.keys import MAX_ROBOT_ID
from twin.protocol.message import ANGLE, COORD, ROBOT, SUBSYSTEM, TICK, TIME, UNIT
from twin.protocol.wire_fields import Bool, Float, Int, ListOf, Optional, Record, Str

COUNT = Int(0, 2**53)
SECONDS = Float(0.0, 1e9)
DC = Float(0.0, 1e6)  # a degradation coefficient: grows without bound until serviced
PERCENT = Float(0.0, 1e12)  # energy in % of one full battery (P0), summed over time and robots

#: Degradation coefficients of one robot, by coefficient (twin.world.degradation.COEFFS)
DC_BY_COEFF = Record({"sensor": DC, "motor_left": DC, "motor_right": DC, "excavation": DC})

_ROBOT_TRUTH: dict[str, Any] = {
    "id": ROBOT,
    "x": COORD,
    "y": COORD,
    "heading_rad": ANGLE,
    "battery": UNIT,
    "payload": UNIT,
    "alive": Bool,
    "responsive": Bool,
    "range_m": Float(0.0, 100.0),
    "in_zone": Bool,
    "dc": DC_BY_COEFF,
    "maintenance": ListOf(SUBSYSTEM, 3),
    "waiting_operator": Bool,
}
#: One robot's ground truth in ``WorldState.robots`` (``id`` is required: clients key on it)
ROBOT_TRUTH = Record(_ROBOT_TRUTH, required=("id",))

_RUNNING: dict[str, Any] = {
    "blocks_excavated": COUNT,
    "power_consumed_pct": PERCENT,
    "robots_depleted": COUNT,
    "detections": COUNT,
    "tunnel_depth_m": COORD,
    "mass_deposited": Float(0.0, 1e9),
}
#: ``WorldState.metrics``: the running totals (twin.world.metrics.Metrics.running)
RUNNING_METRICS = Record(_RUNNING)


def _config_field(kind: str, allowed: Any):
    if kind == "int":
        return Int(*allowed)
    if kind == "float":
        return Float(*allowed)
    if kind == "bool":
        return Bool
    if kind == "choice":
        return Str(32, tuple(allowed))
    return Str(allowed)


#: ``RunInfo.config`` and the results' ``config``: twin.protocol.config.RunConfig, field by
#: field with its allowed range (a field left out takes its default, as RunConfig.from_dict does)
RUN_CONFIG = Record({name: _config_field(*rule) for name, rule in FIELD_RULES.items()})

DETECTION = Record(
    {
        "robot": ROBOT,
        "subsystem": SUBSYSTEM,
        "t": TIME,
        "dc": DC,
        "false_alarm": Bool,
        "repaired_t": Optional(TIME),
    }
)
ROBOT_RESULT = Record(
    {
        "id": ROBOT,
        "blocks": COUNT,
        "energy_pct": PERCENT,
        "maintenance_visits": COUNT,
        "depleted": Bool,
        "final_dc": DC_BY_COEFF,
        "time_unlocalised_s": SECONDS,
        "recharges": COUNT,
        "localisation_losses": COUNT,
        "chain_breaks": COUNT,
    }
)
_RESULTS: dict[str, Any] = {
    "version": Str(32),
    "config": RUN_CONFIG,
    "seed": Int(0, 2**63 - 1),
    "sim_time_s": SECONDS,
    "ticks": TICK,
    **{k: v for k, v in _RUNNING.items() if k != "detections"},
    "detections": ListOf(DETECTION, 1024),
    "robots": ListOf(ROBOT_RESULT, MAX_ROBOT_ID),
    "localisation_losses": COUNT,
    "comm_chain_breaks": COUNT,
    "tunnel_max_depth_m": COORD,
    "deadlocks": COUNT,
    "deadlocked_s": SECONDS,
    "unlocalised_stalls": COUNT,
    "unlocalised_stalled_s": SECONDS,
    "immobile_stalls": COUNT,
    "immobile_stalled_s": SECONDS,
    "stranded": COUNT,
    "stranded_s": SECONDS,
    "rejected_messages": COUNT,
}
#: ``RunResults.results``: the results body (twin.world.world.World.results, and the world
#: node's count of rejected messages); the README's results section says what each means
RESULTS = Record(_RESULTS, max_len=256)
