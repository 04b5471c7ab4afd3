"""RunConfig: the paper's experiment by default, every bad value named, a stable digest."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import msgpack
import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.protocol import params as P
from twin.protocol import wire as W
from twin.protocol.config import ConfigError, RunConfig, allowed

ROOT = Path(__file__).resolve().parents[3]
FAST = settings(max_examples=300, derandomize=True, deadline=None)


# --- defaults -----------------------------------------------------------------------------


def test_defaults_are_the_papers_experiment():
    c = RunConfig()
    assert c.robots == 5  # "a swarm of five robots"
    assert c.duration == 900.0  # "15 minutes of simulated time"
    assert c.tunnel_width_m == 0.8  # "a defined tunnel corridor (0.8m across)"
    assert c.fault_rate == 0.15  # "a fixed 15% probability ... per second"
    assert c.dc_step == 0.01  # "an increment of 0.01 per second"
    assert (c.combined_rate_min, c.combined_rate_max) == (0.01, 0.15)  # U(0.01, 0.15)
    assert c.scenario == "ideal"
    assert c.faulty == 0
    assert c.pfddr is True
    assert c.maintenance == "auto"  # maintenance on arrival, as in the paper
    assert c.detector == "median"
    assert c.clock == "lockstep"
    assert c.speed == 1.0
    assert c.seed == 0
    assert c.run_id == "default"


def test_defaults_come_from_params():
    c = RunConfig()
    assert c.robots == P.N_ROBOTS
    assert c.duration == P.RUN_DURATION
    assert c.tunnel_width_m == P.CORRIDOR_WIDTH
    assert c.soil_length_m == P.SOIL_LENGTH
    assert c.fault_rate == P.FAULT_RATE
    assert c.dc_step == P.DC_STEP
    assert (c.combined_rate_min, c.combined_rate_max) == P.COMBINED_RATE_RANGE
    assert c.threshold_dc == P.THRESHOLD_DC


def test_default_run_id_is_a_valid_key_chunk():
    assert W.Keys(RunConfig().run_id).root == f"{W.DEFAULT_PREFIX}/default"


@pytest.mark.parametrize("scenario", P.SCENARIOS)
def test_every_scenario_is_accepted(scenario):
    assert RunConfig(scenario=scenario, faulty=5).scenario == scenario


def test_float_fields_accept_ints_and_store_floats():
    c = RunConfig(duration=900, speed=2, fault_rate=0, tunnel_width_m=1)
    for name in ("duration", "speed", "fault_rate", "tunnel_width_m"):
        assert type(getattr(c, name)) is float
    assert c.duration == 900.0


def test_bounds_are_inclusive():
    RunConfig(robots=1)
    RunConfig(robots=50, faulty=50)
    RunConfig(duration=0.01)
    RunConfig(fault_rate=0.0)
    RunConfig(fault_rate=1.0)
    RunConfig(seed=2**63 - 1)
    RunConfig(run_id="x" * 64)
    RunConfig(combined_rate_min=0.1, combined_rate_max=0.1)


def test_config_is_frozen():
    c = RunConfig()
    with pytest.raises(AttributeError):  # (frozen)
        c.robots = 7  # type: ignore[misc]


# --- bad values: ConfigError naming the field and what is allowed -------------------------


BAD = [
    # (changes, field named first, texts that must appear)
    (
        {"scenario": "foo"},
        "scenario",
        ["ideal", "sensor", "motor", "excavation", "combined", "'foo'"],
    ),
    ({"scenario": None}, "scenario", ["ideal"]),
    ({"scenario": "Ideal"}, "scenario", ["ideal"]),
    ({"robots": 0}, "robots", ["[1, 50]", "integer"]),
    ({"robots": 51}, "robots", ["[1, 50]"]),
    ({"robots": -5}, "robots", ["[1, 50]"]),
    ({"robots": True}, "robots", ["[1, 50]", "True"]),
    ({"robots": 5.0}, "robots", ["[1, 50]", "integer"]),
    ({"robots": "5"}, "robots", ["[1, 50]"]),
    ({"faulty": 6}, "faulty", ["robots (5)"]),
    ({"faulty": 3, "robots": 2}, "faulty", ["robots (2)"]),
    ({"faulty": -1}, "faulty", ["[0, 50]"]),
    ({"faulty": False}, "faulty", ["integer"]),
    ({"duration": -1.0}, "duration", ["[0.01, 864000.0]", "number"]),
    ({"duration": 0.0}, "duration", ["[0.01, 864000.0]"]),
    ({"duration": math.nan}, "duration", ["[0.01, 864000.0]", "nan"]),
    ({"duration": math.inf}, "duration", ["[0.01, 864000.0]"]),
    ({"duration": -math.inf}, "duration", ["[0.01, 864000.0]"]),
    ({"duration": "900"}, "duration", ["[0.01, 864000.0]", "'900'"]),
    ({"duration": True}, "duration", ["[0.01, 864000.0]"]),
    ({"duration": None}, "duration", ["[0.01, 864000.0]"]),
    ({"fault_rate": "0.15"}, "fault_rate", ["[0.0, 1.0]"]),
    ({"fault_rate": 1.5}, "fault_rate", ["[0.0, 1.0]"]),
    ({"fault_rate": math.nan}, "fault_rate", ["[0.0, 1.0]"]),
    ({"dc_step": -0.01}, "dc_step", ["[0.0, 1.0]"]),
    ({"threshold_dc": 0.0}, "threshold_dc", ["[0.001, 0.5]"]),
    ({"tunnel_width_m": 0.1}, "tunnel_width_m", ["[0.4, 4.0]"]),
    ({"soil_length_m": 100.0}, "soil_length_m", ["[0.2, 50.0]"]),
    ({"speed": 0.0}, "speed", ["[0.01, 1000.0]"]),
    ({"speed": 1e4}, "speed", ["[0.01, 1000.0]"]),
    ({"seed": -1}, "seed", ["[0, 9223372036854775807]"]),
    ({"seed": 2**63}, "seed", ["[0, 9223372036854775807]"]),
    ({"seed": True}, "seed", ["integer"]),
    ({"seed": 1.5}, "seed", ["integer"]),
    ({"pfddr": 1}, "pfddr", ["true or false"]),
    ({"pfddr": "yes"}, "pfddr", ["true or false"]),
    ({"pfddr": None}, "pfddr", ["true or false"]),
    ({"clock": "fast"}, "clock", ["lockstep", "realtime"]),
    ({"maintenance": "manual"}, "maintenance", ["auto", "operator"]),
    ({"detector": "mean"}, "detector", ["median"]),
    ({"combined_rate_min": 1.5}, "combined_rate_min", ["[0.0, 1.0]"]),
    ({"combined_rate_max": -0.1}, "combined_rate_max", ["[0.0, 1.0]"]),
    ({"combined_rate_min": 0.2}, "combined_rate_min", ["combined_rate_max"]),
    ({"run_id": ""}, "run_id", ["1-64", "letters, digits"]),
    ({"run_id": "a/b"}, "run_id", ["1-64", "'a/b'"]),
    ({"run_id": "a b"}, "run_id", ["1-64"]),
    ({"run_id": "run*"}, "run_id", ["1-64"]),
    ({"run_id": "**"}, "run_id", ["1-64"]),
    ({"run_id": "$x"}, "run_id", ["1-64"]),
    ({"run_id": "r?q"}, "run_id", ["1-64"]),
    ({"run_id": "r#1"}, "run_id", ["1-64"]),
    ({"run_id": "x" * 65}, "run_id", ["1-64"]),
    ({"run_id": 7}, "run_id", ["1-64"]),
    ({"run_id": None}, "run_id", ["1-64"]),
]


@pytest.mark.parametrize(("changes", "name", "texts"), BAD, ids=[repr(b[0])[:50] for b in BAD])
def test_bad_value_names_field_and_allowed_values(changes, name, texts):
    with pytest.raises(ConfigError) as info:
        RunConfig(**changes)
    text = str(info.value)
    assert text.startswith(f"{name}:"), text
    for t in texts:
        assert t in text, text


@pytest.mark.parametrize(("changes", "name", "texts"), BAD, ids=[repr(b[0])[:50] for b in BAD])
def test_bad_value_via_from_dict_and_replace(changes, name, texts):
    with pytest.raises(ConfigError, match=rf"^{name}:"):
        RunConfig.from_dict(dict(changes))
    with pytest.raises(ConfigError, match=rf"^{name}:"):
        RunConfig().replace(**changes)


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


# --- from_dict / to_dict ------------------------------------------------------------------


def test_from_dict_rejects_unknown_field_by_name():
    with pytest.raises(ConfigError) as info:
        RunConfig.from_dict({"robots": 5, "robot": 5})
    text = str(info.value)
    assert text.startswith("robot: unknown config field")
    assert "robots" in text and "scenario" in text  # lists the known fields


def test_from_dict_names_the_first_unknown_field_alphabetically():
    with pytest.raises(ConfigError, match="^alpha: unknown"):
        RunConfig.from_dict({"zeta": 1, "alpha": 2})


@pytest.mark.parametrize("value", [None, [], "robots=5", 5, [("robots", 5)]])
def test_from_dict_rejects_non_maps(value):
    with pytest.raises(ConfigError, match="config must be a map"):
        RunConfig.from_dict(value)  # type: ignore[arg-type]


def test_from_dict_with_mixed_key_types():
    with pytest.raises(ConfigError):
        RunConfig.from_dict({1: 5, "bogus": 2})  # type: ignore[dict-item]


def test_from_dict_non_string_key_alone():
    with pytest.raises(ConfigError, match="unknown config field"):
        RunConfig.from_dict({1: 5})  # type: ignore[dict-item]


def test_from_dict_fills_defaults():
    assert RunConfig.from_dict({}) == RunConfig()
    c = RunConfig.from_dict({"scenario": "motor", "faulty": 3})
    assert c == RunConfig(scenario="motor", faulty=3)


def test_to_dict_has_every_field():
    d = RunConfig().to_dict()
    assert list(d) == [f.name for f in msgspec.structs.fields(RunConfig)]


def varied() -> RunConfig:
    return RunConfig(
        scenario="combined",
        faulty=2,
        pfddr=False,
        robots=7,
        seed=2**63 - 1,
        duration=123.456,
        maintenance="operator",
        clock="realtime",
        speed=2.5,
        tunnel_width_m=1.2,
        soil_length_m=7.0,
        fault_rate=0.2,
        combined_rate_min=0.02,
        combined_rate_max=0.3,
        dc_step=0.02,
        threshold_dc=0.2,
        detector="median",
        run_id="lab-1_a.b",
    )


@pytest.mark.parametrize("config", [RunConfig(), varied()], ids=["default", "varied"])
def test_to_dict_from_dict_round_trip(config):
    assert RunConfig.from_dict(config.to_dict()) == config
    # The config travels as JSON (files, results) and msgpack (RunInfo.config).
    assert RunConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert RunConfig.from_dict(msgpack.unpackb(msgpack.packb(config.to_dict()))) == config


@pytest.mark.parametrize("config", [RunConfig(), varied()], ids=["default", "varied"])
def test_config_travels_in_run_info(config):
    info = W.RunInfo(status="waiting", tick=0, t=0.0, config=config.to_dict(), version="0")
    back = W.decode(W.RunInfo, info.to_msgpack())
    assert RunConfig.from_dict(back.config) == config


CONFIGS = st.builds(
    RunConfig,
    scenario=st.sampled_from(P.SCENARIOS),
    faulty=st.integers(0, 5),
    pfddr=st.booleans(),
    robots=st.integers(5, 50),
    seed=st.integers(0, 2**63 - 1),
    duration=st.floats(0.01, 864000.0),
    maintenance=st.sampled_from(["auto", "operator"]),
    clock=st.sampled_from(["lockstep", "realtime"]),
    speed=st.floats(0.01, 1000.0),
    fault_rate=st.floats(0.0, 1.0),
    dc_step=st.floats(0.0, 1.0),
    run_id=st.from_regex(r"[A-Za-z0-9_.\-]{1,64}", fullmatch=True),
)


@FAST
@given(CONFIGS)
def test_round_trip_of_any_valid_config(config):
    assert RunConfig.from_dict(config.to_dict()) == config
    assert RunConfig.from_dict(msgpack.unpackb(msgpack.packb(config.to_dict()))) == config
    assert config.replace() == config
    assert RunConfig.from_dict(config.to_dict()).digest() == config.digest()


@FAST
@given(
    name=st.sampled_from([f.name for f in msgspec.structs.fields(RunConfig)]),
    value=st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats()
    | st.text(max_size=70)
    | st.lists(st.integers(), max_size=3)
    | st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
def test_any_field_value_is_accepted_or_named(name, value):
    try:
        c = RunConfig.from_dict({name: value})
    except ConfigError as e:
        # The field is named; a cross-field rule names both of its fields.
        assert name in str(e), str(e)
        assert str(e).split(":")[0] in {f.name for f in msgspec.structs.fields(RunConfig)}, str(e)
        return
    assert RunConfig.from_dict(c.to_dict()) == c


# --- replace -----------------------------------------------------------------------------


def test_replace_returns_a_new_validated_config():
    base = RunConfig()
    c = base.replace(scenario="motor", faulty=5, seed=3)
    assert (c.scenario, c.faulty, c.seed) == ("motor", 5, 3)
    assert base == RunConfig()  # unchanged
    assert c.replace(scenario="ideal", faulty=0, seed=0) == base
    assert type(base.replace(duration=60).duration) is float


def test_replace_rejects_bad_and_unknown_fields():
    with pytest.raises(ConfigError, match="^robots:"):
        RunConfig().replace(robots=0)
    with pytest.raises(ConfigError, match="^faulty:"):
        RunConfig(faulty=5).replace(robots=4)
    with pytest.raises(ConfigError, match="^nope: unknown config field"):
        RunConfig().replace(nope=1)


# --- digest -----------------------------------------------------------------------------


def test_digest_is_short_hex_and_deterministic():
    d = RunConfig().digest()
    assert len(d) == 16 and all(c in "0123456789abcdef" for c in d)
    assert RunConfig().digest() == d
    assert RunConfig.from_dict(RunConfig().to_dict()).digest() == d


def test_digest_is_stable_across_processes():
    code = (
        "from twin.protocol.config import RunConfig; "
        "print(RunConfig().digest(), RunConfig(scenario='motor', faulty=2, seed=9).digest())"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345", "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == [RunConfig().digest(), RunConfig(scenario="motor", faulty=2, seed=9).digest()]


@pytest.mark.parametrize(
    "changes",
    [{"run_id": "other"}, {"clock": "realtime"}, {"speed": 10.0}, {"duration": 900}],
    ids=["run_id", "clock", "speed", "int-duration"],
)
def test_digest_ignores_transport_and_pacing(changes):
    assert RunConfig(**changes).digest() == RunConfig().digest()


def test_digest_ignores_run_id_clock_and_speed_together():
    assert varied().replace(run_id="x", clock="lockstep", speed=1.0).digest() == varied().digest()


@pytest.mark.parametrize(
    "changes",
    [
        {"seed": 1},
        {"scenario": "sensor"},
        {"scenario": "combined"},
        {"robots": 6},
        {"faulty": 1},
        {"pfddr": False},
        {"duration": 899.0},
        {"fault_rate": 0.16},
        {"dc_step": 0.02},
        {"combined_rate_max": 0.2},
        {"threshold_dc": 0.25},
        {"maintenance": "operator"},
        {"tunnel_width_m": 1.0},
        {"soil_length_m": 4.0},
    ],
    ids=lambda c: next(iter(c)),
)
def test_digest_changes_with_the_model(changes):
    assert RunConfig(**changes).digest() != RunConfig().digest()


def test_digests_of_seeds_are_distinct():
    digests = {RunConfig(seed=s).digest() for s in range(100)}
    assert len(digests) == 100


# --- CLI help text -----------------------------------------------------------------------


def test_allowed_describes_each_field():
    assert allowed("robots") == "[1, 50]"
    assert allowed("duration") == "[0.01, 864000.0]"
    assert allowed("scenario") == "{" + ",".join(P.SCENARIOS) + "}"
    assert allowed("clock") == "{lockstep,realtime}"
    assert allowed("pfddr") == "bool"
    for f in msgspec.structs.fields(RunConfig):
        assert allowed(f.name)


def test_digests_and_derived_seeds_are_pinned():
    # Stored campaign runs are found by digest: a new option must not move existing digests (a
    # new model version does, on purpose: twin.protocol.params.MODEL_VERSION).
    from twin.experiments.plan import derive_seed

    c = RunConfig()
    assert (c.digest(), derive_seed(0, c, 0)) == ("e726ea9d887e7dc7", 292458246946133436)
    c = RunConfig(scenario="motor", faulty=3, pfddr=False, seed=7)
    assert (c.digest(), derive_seed(1, c, 2)) == ("f834c84d44bd5738", 75999302670107103)


# --- RunConfig as a msgspec Struct (issue 16) ----------------------------------------------------


def test_msgspec_decodes_a_config_with_its_rules_and_words_the_cross_field_ones():
    c = msgspec.json.decode(b'{"robots": 4, "duration": 60}', type=RunConfig)
    assert c == RunConfig(robots=4, duration=60.0) and type(c.duration) is float
    with pytest.raises(msgspec.ValidationError, match=r"<= 50 - at `\$.robots`"):
        msgspec.json.decode(b'{"robots": 99}', type=RunConfig)  # the bound, from FIELD_RULES
    with pytest.raises(msgspec.ValidationError, match="unknown field `robot`"):
        msgspec.json.decode(b'{"robot": 4}', type=RunConfig)
    with pytest.raises(msgspec.ValidationError, match=r"faulty: 9 is more than robots \(3\)"):
        msgspec.json.decode(b'{"faulty": 9, "robots": 3}', type=RunConfig)  # __post_init__'s


def test_the_field_types_say_what_the_rules_do():
    """Each rule's bounds or choices are in its field's type (docs/schemas/RunConfig.json)."""
    from twin.protocol.config import FIELD_RULES
    from twin.protocol.json_schema import run_config_schema

    props = run_config_schema()["properties"]
    assert set(props) == set(FIELD_RULES) and run_config_schema()["additionalProperties"] is False
    for name, (kind, rule) in FIELD_RULES.items():
        p = props[name]
        if kind in ("int", "float"):
            assert (p["minimum"], p["maximum"]) == tuple(rule), name
        elif kind == "choice":
            assert sorted(p["enum"]) == sorted(rule), name
        elif kind == "str":
            assert p["maxLength"] == rule and p["minLength"] == 1
        else:
            assert p["type"] == "boolean"
        assert p["default"] == getattr(RunConfig(), name)
