"""The configuration of one run, validated field by field.

Every field has a default (the paper's experiment) and an allowed range; a bad value raises
:class:`ConfigError` naming the field and what is allowed. The same record travels on the wire
(``RunInfo.config``) so that agents started by hand learn the run they joined.

:class:`RunConfig` is a frozen msgspec ``Struct`` whose field types carry the ranges of
``FIELD_RULES`` (one definition: :func:`field_type` derives them), so msgspec can decode a
config straight from JSON or msgpack and write its JSON Schema
(``docs/schemas/RunConfig.json``); whichever way a config is made, ``__post_init__`` checks
every rule and words the error.
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, Literal, TypeVar

import msgspec

from twin.protocol import params as P
from twin.protocol import site
from twin.protocol.wire_struct import retyped


class ConfigError(ValueError):
    """A configuration value outside its allowed range; the text names the field."""


# name -> (kind, allowed). kind: "int", "float", "bool", "choice", "str".
_RULES: dict[str, tuple[str, Any]] = {
    "scenario": ("choice", P.SCENARIOS),
    "faulty": ("int", (0, 50)),  # and at most ``robots``
    "pfddr": ("bool", None),
    "robots": ("int", (1, 50)),
    "seed": ("int", (0, 2**63 - 1)),
    "duration": ("float", (0.01, 864000.0)),
    "maintenance": ("choice", ("auto", "operator")),
    "clock": ("choice", ("lockstep", "realtime")),
    "speed": ("float", (0.01, 1000.0)),
    "tunnel_width_m": ("float", (0.4, 4.0)),
    "soil_length_m": ("float", (0.2, 50.0)),
    "tunnel_dug_m": ("float", (0.0, 50.0)),  # and less than ``soil_length_m``
    "fault_rate": ("float", (0.0, 1.0)),
    "combined_rate_min": ("float", (0.0, 1.0)),
    "combined_rate_max": ("float", (0.0, 1.0)),
    "dc_step": ("float", (0.0, 1.0)),
    "threshold_dc": ("float", (0.001, 0.5)),
    "detector": ("choice", ("median", "reactive", "trend")),
    "run_id": ("str", 64),
    "diagnostics": ("choice", ("off", "periodic")),
    "spacing_patience_s": ("float", (0.0, 3600.0)),
    "chain_links": ("choice", ("any", "staying")),
    "fix_links": ("choice", ("one_way", "two_way")),
    "handshake_states": ("choice", ("peer_tick", "averaged")),
}

#: each field's rule, for the wire's description of a config (twin.protocol.wire_records)
FIELD_RULES = _RULES


#: What each field is, with its unit, for command-line help (the range is added from _RULES).
FIELD_HELP: dict[str, str] = {
    "scenario": "which subsystem degrades: none (ideal), one in the first --faulty robots "
    "(sensor, motor, excavation), or all of every robot (combined)",
    "faulty": "robots whose subsystem degrades in the isolation scenarios, at most --robots",
    "pfddr": "predictive fault detection, diagnosis and recovery on the agents",
    "robots": "swarm size (the paper: 5)",
    "seed": "the run's seed: the world and every agent derive their generators from it",
    "duration": "simulated seconds (the paper: 900)",
    "maintenance": "auto: serviced on arrival at the charging zone, as in the paper; "
    "operator: serviced when a person says so (dashboard or swarm-twin maintain)",
    "clock": "lockstep: deterministic, as fast as the machine goes; realtime: paced to the "
    "wall clock at --speed",
    "speed": "real-time factor with --clock realtime (2: twice as fast as real time)",
    "tunnel_width_m": "corridor width in metres (the paper: 0.8)",
    "soil_length_m": "metres of soil beyond the start of the excavation zone",
    "tunnel_dug_m": "metres of the tunnel already dug when the run starts (whole blocks, "
    "less than --soil-length-m): a swarm that goes on with a long tunnel, its face that far "
    "beyond the excavation zone's start",
    "fault_rate": "probability per simulated second that a faulty subsystem's degradation "
    "coefficient dc grows by --dc-step (the paper: 0.15)",
    "combined_rate_min": "combined: lowest per-subsystem fault rate, per second",
    "combined_rate_max": "combined: highest per-subsystem fault rate, per second",
    "dc_step": "increment of a degradation coefficient dc (the paper: 0.01)",
    "threshold_dc": "dc at which PFDDR's power thresholds are set from the model "
    "(docs/model.md, section 5)",
    "detector": "fault detector: median (the paper's PFDDR), reactive (faults seen once they "
    "are failures) or trend (degradation and its trend, maintenance scheduled "
    "from the prediction)",
    "run_id": "names this run on the bus (a key-expression chunk)",
    "diagnostics": "periodic: a robot regularly checks its dig tool while charging; off: as "
    "in the paper",
    "chain_links": "which neighbours the chain rule counts as links: any localised one nearer "
    "the beacon (the paper's rule as written), or staying: only the beacon and robots heading "
    "out or held there, not those digging or heading home, which are about to leave (a relay "
    "chain that holds in a long tunnel, docs/model.md section 7)",
    "fix_links": "which receipts give a robot a fix: two_way (the model since version 9): only "
    "a reference that also confirms hearing this robot (a neighbour's heard list, the beacon's "
    "reply), so a robot whose own emitter has faded loses its fix; or one_way, any reference "
    "it hears (the beacon, or a localised neighbour nearer it; model version 8 and before; "
    "docs/model.md section 6)",
    "handshake_states": "what one state of the sensing array is: peer_tick, one handshake at "
    "each peer tick (10 Hz; the model up to version 9), or averaged (the default since "
    "model version 10), a handshake every control step and a state the mean of 10 of them, "
    "as the paper has every state recorded into an array (docs/model.md section 6)",
    "spacing_patience_s": "no longer has any effect (kept for scripts): robots heading home "
    "never hold an outgoing one, by rule (docs/model.md, Traffic)",
}

# The fields of the first release; any later field enters digests only when set (stable_dict).
_FIRST_RELEASE_FIELDS = frozenset(
    (
        "scenario",
        "faulty",
        "pfddr",
        "robots",
        "seed",
        "duration",
        "maintenance",
        "clock",
        "speed",
        "tunnel_width_m",
        "soil_length_m",
        "fault_rate",
        "combined_rate_min",
        "combined_rate_max",
        "dc_step",
        "threshold_dc",
        "detector",
        "run_id",
    )
)


T = TypeVar("T")
_Annotated: Any = Annotated  # (types built at run time from the rules)
_Literal: Any = Literal
#: what a ``str`` rule allows (as ``_check`` words it: letters, digits, '-', '_' or '.')
RUN_ID_PATTERN = r"^[\w.-]+$"


def field_type(kind: str, allowed: Any) -> Any:
    """The msgspec type of the values a rule ``(kind, allowed)`` of ``FIELD_RULES`` admits."""
    if kind == "bool":
        return bool
    if kind == "choice":
        return _Literal[tuple(allowed)]
    if kind == "str":
        meta = msgspec.Meta(min_length=1, max_length=allowed, pattern=RUN_ID_PATTERN)
        return _Annotated[str, meta]
    lo, hi = allowed
    return _Annotated[int if kind == "int" else float, msgspec.Meta(ge=lo, le=hi)]


def _typed_by_rules(cls: type[T]) -> type[T]:
    """``cls`` again, each field typed by its rule."""
    types = {name: field_type(*_RULES[name]) for name in cls.__struct_fields__}  # type: ignore[attr-defined]
    return retyped(cls, types, frozen=True, forbid_unknown_fields=True)


@_typed_by_rules
class RunConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One run of the excavation experiment.

    Args:
        scenario: degradation scenario: ``ideal``, ``sensor``, ``motor``, ``excavation`` (the
            first ``faulty`` robots degrade that subsystem at ``fault_rate``) or ``combined``
            (every subsystem of every robot at its own rate drawn from U(combined_rate_min,
            combined_rate_max)).
        faulty: number of faulty robots in the isolation scenarios (0..robots).
        pfddr: predictive fault detection, diagnosis and recovery on the agents.
        robots: swarm size (paper: 5).
        seed: the run's seed; the world and every agent derive their generators from it.
        duration: simulated seconds (paper: 900).
        maintenance: ``auto`` (on arrival, as in the paper) or ``operator`` (on command).
        clock: ``lockstep`` (deterministic) or ``realtime`` (paced to the wall clock).
        speed: real-time factor in ``realtime`` mode.
        tunnel_width_m: corridor width (paper: 0.8 m).
        soil_length_m: length of soil beyond the excavation zone start.
        tunnel_dug_m: the tunnel as the run finds it: every row dug to this many metres beyond
            the excavation zone's start (whole blocks; less than ``soil_length_m``), so that
            the swarm works a face far from its zone and its beacon. Depths and blocks count
            from there.
        fault_rate: per-second probability that a faulty dc grows by ``dc_step`` (paper: 0.15).
        combined_rate_min, combined_rate_max: range of per-subsystem rates in ``combined``.
        dc_step: dc increment (paper: 0.01).
        threshold_dc: dc at which PFDDR power thresholds are set from the model (model.md).
        detector: fault detector of the agents: ``median`` of the detection arrays (the paper's
            PFDDR), ``reactive`` (faults seen only once they are failures: the paper's promised
            baseline) or ``trend`` (degradation and its trend estimated from the same signals,
            maintenance scheduled from the prediction); see docs/faults.md.
        run_id: key-expression chunk naming this run on the bus.
        diagnostics: ``periodic`` self-diagnosis: a robot regularly runs a short check of the
            actuators it uses rarely (the dig tool, while charging) into the same arrays;
            ``off`` as in the paper.
        chain_links: the chain rule's links: ``any`` localised neighbour nearer the beacon (the
            paper's rule as written) or ``staying``: the beacon and robots heading out (or held
            on their way out), not robots digging or heading home, which are about to leave.
        fix_links: which range-and-bearing receipts give a fix: ``two_way`` (the model since
            version 9), only a reference that also confirms hearing this robot, over the link
            the paper calls "an unbroken communication link" read as one that works both ways;
            or ``one_way``, any reference heard (the beacon, or a localised neighbour nearer
            it; model version 8 and before).
        handshake_states: one state of the sensing array: ``peer_tick``, the handshake of
            one peer tick (10 Hz, no averaging; the model up to version 9), or ``averaged``
            (the default since model version 10), a handshake every control step (100 Hz,
            against the neighbours' latest ``heard`` lists) and a state the mean of 10
            consecutive ones, as "Every state recorded into the array is averaged over 10"
            reads for every array.
        spacing_patience_s: no longer has any effect (kept so that stored configs and scripts
            still load): since model version 2 robots heading home never hold an outgoing robot
            by the spacing rule, by rule rather than after a patience (docs/model.md, "Traffic").
    """

    scenario: str = "ideal"
    faulty: int = 0
    pfddr: bool = True
    robots: int = P.N_ROBOTS
    seed: int = 0
    duration: float = P.RUN_DURATION
    maintenance: str = "auto"
    clock: str = "lockstep"
    speed: float = 1.0
    tunnel_width_m: float = P.CORRIDOR_WIDTH
    soil_length_m: float = P.SOIL_LENGTH
    tunnel_dug_m: float = 0.0
    fault_rate: float = P.FAULT_RATE
    combined_rate_min: float = P.COMBINED_RATE_RANGE[0]
    combined_rate_max: float = P.COMBINED_RATE_RANGE[1]
    dc_step: float = P.DC_STEP
    threshold_dc: float = P.THRESHOLD_DC
    detector: str = "median"
    run_id: str = "default"
    diagnostics: str = "off"
    spacing_patience_s: float = 0.0
    chain_links: str = "any"
    fix_links: str = "two_way"
    handshake_states: str = "averaged"

    def __post_init__(self) -> None:
        for name in self.__struct_fields__:
            _check(name, getattr(self, name))
            if _RULES[name][0] == "float":  # ints are accepted for float fields; store floats
                msgspec.structs.force_setattr(self, name, float(getattr(self, name)))
        if self.faulty > self.robots:
            raise ConfigError(f"faulty: {self.faulty} is more than robots ({self.robots})")
        if site.dug_columns(self.tunnel_dug_m) >= site.soil_columns(self.soil_length_m):
            raise ConfigError(
                f"tunnel_dug_m: {self.tunnel_dug_m} leaves no soil: it must be less than "
                f"soil_length_m ({self.soil_length_m})"
            )
        if self.combined_rate_min > self.combined_rate_max:
            raise ConfigError("combined_rate_min: must not exceed combined_rate_max")

    def to_dict(self) -> dict[str, Any]:
        return msgspec.structs.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        """Build from a map; unknown fields are an error that names them."""
        if not isinstance(d, dict):
            raise ConfigError("config must be a map of field names to values")
        unknown = sorted(set(d) - set(_RULES), key=str)
        if unknown:
            raise ConfigError(f"{unknown[0]}: unknown config field (known: {', '.join(_RULES)})")
        return cls(**d)

    def replace(self, **changes: Any) -> RunConfig:
        return RunConfig.from_dict({**self.to_dict(), **changes})

    def stable_dict(self) -> dict[str, Any]:
        """``to_dict()`` without fields added after the first release that are at their default:
        adding an option never changes the digest (or derived seed) of a run that doesn't use
        it, so stored campaign runs stay valid."""
        d = self.to_dict()
        for f in msgspec.structs.fields(self):
            if f.name not in _FIRST_RELEASE_FIELDS and d[f.name] == f.default:
                del d[f.name]
        return d

    def digest(self) -> str:
        """Stable hash of the model-relevant config (run_id, clock and speed excluded) and of
        the model's version: a campaign never resumes from runs an older model made."""
        d = self.stable_dict()
        for k in ("run_id", "clock", "speed"):
            d.pop(k)
        d["model_version"] = P.MODEL_VERSION
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _check(name: str, value: Any) -> None:
    kind, allowed = _RULES[name]
    if kind == "bool":
        if type(value) is not bool:
            raise ConfigError(f"{name}: must be true or false, got {value!r}")
    elif kind == "choice":
        if value not in allowed:
            raise ConfigError(f"{name}: must be one of {', '.join(allowed)}, got {value!r}")
    elif kind == "str":
        ok = isinstance(value, str) and 0 < len(value) <= allowed
        if not ok or not all(c.isalnum() or c in "-_." for c in value):
            raise ConfigError(
                f"{name}: must be 1-{allowed} characters of letters, digits, '-', '_' or '.', "
                f"got {value!r}"
            )
    else:
        lo, hi = allowed
        numeric = (int,) if kind == "int" else (int, float)
        if type(value) is bool or not isinstance(value, numeric) or not (lo <= value <= hi):
            what = "an integer" if kind == "int" else "a number"
            raise ConfigError(f"{name}: must be {what} in [{lo}, {hi}], got {value!r}")


def allowed(name: str) -> str:
    """Human text of a field's allowed values (for CLI help)."""
    kind, a = _RULES[name]
    if kind == "choice":
        return "{" + ",".join(a) + "}"
    if kind in ("int", "float"):
        return f"[{a[0]}, {a[1]}]"
    return kind
