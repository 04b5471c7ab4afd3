"""The wire: key expressions, exact round trips, validation on receipt, and hostile payloads.

Whatever arrives on the bus, :func:`twin.protocol.wire.decode` either returns a valid message or
raises :class:`WireError`; no other exception type, no hang, no absurd allocation.
"""

from __future__ import annotations

import copy
import gc
import logging
import math
import re
import sys
import threading
import tracemalloc

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from msgspec import NODEFAULT as MISSING  # (messages are msgspec Structs)
from msgspec.structs import fields

from twin.protocol import params as P
from twin.protocol import wire as W

FAST = settings(
    max_examples=400,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
MESSAGE_CLASSES = (
    W.SenseFrame,
    W.Act,
    W.Peer,
    W.AgentState,
    W.WorldState,
    W.Event,
    W.RunInfo,
    W.MaintainCommand,
    W.CommandReply,
)
ROBOT_CLASSES = tuple(c for c in MESSAGE_CLASSES if "robot" in c.SCHEMA)


# --- valid examples of every message ------------------------------------------------------
# Floats are chosen to be awkward in binary (0.1 + 0.2, 1/3, pi, -0.0, subnormals) so that
# "round-trips exactly" means bit-exact.


def sample(cls):
    """A valid instance of ``cls`` with every field set to a non-default value."""
    third = 1.0 / 3.0
    if cls is W.SenseFrame:
        return W.SenseFrame(
            tick=123_456,
            t=1234.56,
            robot=3,
            alive=True,
            proximity_m=[1.0, 0.5, 0.1 + 0.2, P.PROXIMITY_RANGE, third, 0.0, 5e-324],
            heading_rad=-math.pi,
            wheel_mps=[P.V_MAX, -0.0],
            battery=0.7312345678901234,
            payload=third,
            tool_contact=False,
            excavating=True,
            power=[2.2e-3, 2.1e-3 * third, 1.67e-4, 0.0201],
            rb=[(0, 1.234, 0.1), (2, 2.2, -1.5), (5, 0.0, math.pi)],  # (entries decode as tuples)
            charging=False,
            maintenance=["motor", "sensor"],
            serviced=["excavation"],
            waiting_operator=True,
            recall=False,
            peers_expected=[1, 2, 4, 5],
            beacon_heard=True,
        )
    if cls is W.Act:
        return W.Act(
            tick=77,
            robot=3,
            wheel_mps=[0.1 + 0.2 - 0.3, -P.V_MAX],
            excavate=True,
            deposit=False,
            charge=True,
            maintenance_request=["excavation"],
            localised=True,
            state="excavating",
        )
    if cls is W.Peer:
        return W.Peer(
            tick=80,
            robot=3,
            x=1.1 + 2.2,
            y=-third,
            heading_rad=math.pi / 7.0,
            localised=False,
            hops=3,
            heard=[0, 1, 2],
            state="to_face",
            flags=["sensor"],
            battery=0.29999999999999993,
        )
    if cls is W.AgentState:
        return W.AgentState(
            tick=90,
            t=0.9000000000000001,
            robot=3,
            state="returning",
            x=-0.4,
            y=third,
            heading_rad=3.14,
            localised=True,
            hops=1,
            battery=0.5,
            payload=1.0,
            flags=["motor"],
            pfddr=True,
            medians={"excavation": 0.0201, "wheel_left_empty": None, "sensing": 1.0},
            thresholds={"excavation": 0.0234, "wheel_left_empty": 2.4e-3},
            fill={"excavation": 50, "wheel_left_empty": 0},
        )
    if cls is W.WorldState:
        return W.WorldState(
            tick=100,
            t=1.0,
            robots=[
                {
                    "id": 1,
                    "x": 0.1 + 0.2,
                    "y": -third,
                    "alive": True,
                    "dc": {"sensor": 0.01, "motor_left": 0.0, "motor_right": 0.02},
                    "maintenance": ["motor"],
                },
                {"id": 2, "x": -0.4, "y": 0.0, "alive": False, "dc": {}, "maintenance": []},
            ],
            soil_face_x=[1.5, 1.7, 1.5, 1.9],
            soil_face_mass=[1.0, third, 0.0, 0.5],
            metrics={"blocks": 3, "energy": 1.23456789, "depleted": [], "note": None},
        )
    if cls is W.Event:
        return W.Event(tick=5, t=0.05, kind="fault_raised", robot=4, detail="motor median 3.1e-3")
    if cls is W.RunInfo:
        return W.RunInfo(
            status="running",
            tick=500,
            t=5.0,
            config={"scenario": "combined", "robots": 5, "duration": 900.0, "pfddr": True},
            version="0.1.0",
        )
    if cls is W.MaintainCommand:
        return W.MaintainCommand(robot=3, subsystems=["motor", "excavation"], token="s3cret")
    if cls is W.CommandReply:
        return W.CommandReply(ok=False, reason="robot 3 is not in the zone")
    raise AssertionError(cls)


def payload_of(cls, **changes) -> bytes:
    d = sample(cls).to_dict()
    d.update(changes)
    return msgpack.packb(d, use_bin_type=True)


def bits(x):
    """A structure where every float is replaced by its exact hex text (so -0.0 != 0.0)."""
    if isinstance(x, float):
        return ("f", x.hex())
    if isinstance(x, list | tuple):
        return [bits(v) for v in x]
    if isinstance(x, dict):
        return {k: bits(v) for k, v in x.items()}
    return (type(x).__name__, x)


def try_decode(cls, payload, **kw):
    """decode(), with WireError turned into None; any other exception fails the test."""
    try:
        return W.decode(cls, payload, **kw)
    except W.WireError:
        return None


def assert_stable(msg) -> None:
    """An accepted message re-encodes and decodes to the same bits."""
    again = type(msg).from_msgpack(msg.to_msgpack())
    assert bits(again.to_dict()) == bits(msg.to_dict())


# --- key expressions ---------------------------------------------------------------------


def test_keys_per_robot():
    k = W.Keys("run7")
    assert k.root == "swarm/@v1/run7"
    assert k.sense(3) == "swarm/@v1/run7/robot/3/sense"
    assert k.act(3) == "swarm/@v1/run7/robot/3/act"
    assert k.peer(3) == "swarm/@v1/run7/robot/3/peer"
    assert k.state(3) == "swarm/@v1/run7/robot/3/state"
    assert k.all_robots("act") == "swarm/@v1/run7/robot/*/act"
    assert k.all_robots("peer") == "swarm/@v1/run7/robot/*/peer"


def test_keys_world_queryables_and_liveliness():
    k = W.Keys("run7")
    assert k.world_state == "swarm/@v1/run7/world/state"
    assert k.world_events == "swarm/@v1/run7/world/events"
    assert k.world_run == "swarm/@v1/run7/world/run"
    assert k.world_config == "swarm/@v1/run7/world/config"
    assert k.cmd_maintain == "swarm/@v1/run7/world/cmd/maintain"
    assert k.alive_world == "swarm/@v1/run7/alive/world"
    assert k.alive_robot(12) == "swarm/@v1/run7/alive/robot/12"
    assert k.alive_robots == "swarm/@v1/run7/alive/robot/*"
    assert k.alive_dashboard("ops1") == "swarm/@v1/run7/alive/dashboard/ops1"


def test_keys_defaults_and_custom_prefix():
    assert W.DEFAULT_PREFIX == "swarm/@v1"
    assert W.Keys().root == "swarm/@v1/default"
    k = W.Keys("r", prefix="site/north")
    assert k.sense(1) == "site/north/r/robot/1/sense"
    assert k.robot_id(k.sense(1)) == 1


@pytest.mark.parametrize(
    ("run", "prefix"),
    [
        ("", W.DEFAULT_PREFIX),
        ("a/b", W.DEFAULT_PREFIX),
        ("/a", W.DEFAULT_PREFIX),
        ("a/", W.DEFAULT_PREFIX),
        ("r*", W.DEFAULT_PREFIX),
        ("**", W.DEFAULT_PREFIX),
        ("$x", W.DEFAULT_PREFIX),
        ("r?", W.DEFAULT_PREFIX),
        ("r#1", W.DEFAULT_PREFIX),
        ("run", ""),
        ("run", "/swarm"),
        ("run", "swarm/"),
        ("run", "swarm/*"),
    ],
)
def test_keys_reject_bad_run_or_prefix(run, prefix):
    with pytest.raises(ValueError, match="run|prefix"):
        W.Keys(run, prefix)


@pytest.mark.parametrize("robot", [1, 2, 7, 42, 999, W.MAX_ROBOT_ID])
def test_robot_id_parses_every_robot_key(robot):
    k = W.Keys("run7")
    for key in (k.sense(robot), k.act(robot), k.peer(robot), k.state(robot), k.alive_robot(robot)):
        assert k.robot_id(key) == robot


@pytest.mark.parametrize(
    "key",
    [
        "",
        "robot",
        "swarm/@v1/run7/robot",
        "swarm/@v1/run7/world/state",
        "swarm/@v1/run7/world/cmd/maintain",
        "swarm/@v1/run7/alive/world",
        "swarm/@v1/run7/alive/dashboard/3",
        "swarm/@v1/run7/robot/*/act",
        "swarm/@v1/run7/robot/**",
        "swarm/@v1/run7/robot/0/act",
        "swarm/@v1/run7/robot/1001/act",
        "swarm/@v1/run7/robot/9999999/act",
        "swarm/@v1/run7/robot/-1/act",
        "swarm/@v1/run7/robot/+3/act",
        "swarm/@v1/run7/robot/3.0/act",
        "swarm/@v1/run7/robot/1e3/act",
        "swarm/@v1/run7/robot/ 3/act",
        "swarm/@v1/run7/robot/3 /act",
        "swarm/@v1/run7/robot/0x3/act",
        "swarm/@v1/run7/robot/three/act",
        "swarm/@v1/run7/robot//act",
        "swarm/@v1/run7/alive/robot/",
    ],
)
def test_robot_id_rejects_junk(key):
    assert W.Keys("run7").robot_id(key) is None


@FAST
@given(st.text(alphabet=st.characters(max_codepoint=127), max_size=80))
def test_robot_id_never_raises_on_ascii(key):
    n = W.Keys("run7").robot_id(key)
    assert n is None or (type(n) is int and 1 <= n <= W.MAX_ROBOT_ID)


@FAST
@given(
    run=st.from_regex(r"[A-Za-z0-9_.\-]{1,20}", fullmatch=True).filter(lambda s: s != "robot"),
    robot=st.integers(1, W.MAX_ROBOT_ID),
    leaf=st.sampled_from(["sense", "act", "peer", "state"]),
)
def test_robot_id_inverts_keys(run, robot, leaf):
    k = W.Keys(run)
    assert k.robot_id(getattr(k, leaf)(robot)) == robot
    assert k.robot_id(k.alive_robot(robot)) == robot


def test_robot_id_never_raises_on_unicode_digits():
    k = W.Keys("run7")
    assert k.robot_id("swarm/@v1/run7/robot/²/act") is None


def test_robot_id_rejects_non_ascii_digits():
    k = W.Keys("run7")
    assert k.robot_id("swarm/@v1/run7/robot/\u0663/act") is None


def test_robot_id_with_run_named_robot():
    k = W.Keys("robot")
    assert k.robot_id(k.act(3)) == 3
    assert k.robot_id(k.alive_robot(3)) == 3


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_round_trip_is_exact(cls):
    msg = sample(cls)
    payload = msg.to_msgpack()
    assert isinstance(payload, bytes)
    back = cls.from_msgpack(payload)
    assert type(back) is cls
    assert back == msg
    assert bits(back.to_dict()) == bits(msg.to_dict())
    assert back.to_msgpack() == payload
    assert W.decode(cls, payload) == msg


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_to_dict_carries_schema_version_and_every_field(cls):
    d = sample(cls).to_dict()
    assert d["v"] == W.SCHEMA_VERSION == 1
    assert set(d) == {"v"} | {f.name for f in fields(cls)}
    assert set(cls.SCHEMA) == {f.name for f in fields(cls)}


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_decode_accepts_bytearray_and_memoryview(cls):
    payload = sample(cls).to_msgpack()
    assert W.decode(cls, bytearray(payload)) == sample(cls)
    assert W.decode(cls, memoryview(payload)) == sample(cls)


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_unknown_keys_are_ignored(cls):
    # Additive fields do not bump "v": an older receiver ignores what it does not know.
    payload = payload_of(cls, future_field={"nested": [1, 2.5]}, z_extra="x")
    assert W.decode(cls, payload) == sample(cls)


def test_ints_are_accepted_for_float_fields_and_stored_as_floats():
    msg = W.decode(W.Peer, payload_of(W.Peer, x=2, y=-1, battery=1))
    assert (msg.x, msg.y, msg.battery) == (2.0, -1.0, 1.0)
    assert all(type(v) is float for v in (msg.x, msg.y, msg.battery))


def test_float32_on_the_wire_is_accepted():
    d = sample(W.Peer).to_dict()
    payload = msgpack.packb(d, use_single_float=True)
    msg = W.decode(W.Peer, payload)
    assert msg.x == pytest.approx(sample(W.Peer).x, rel=1e-6)


FLOAT_FIELD = st.floats(allow_nan=False, allow_infinity=False)


@FAST
@given(
    prox=st.lists(st.floats(0.0, P.PROXIMITY_RANGE), min_size=7, max_size=7),
    heading=st.floats(-math.pi, math.pi),
    wheels=st.lists(st.floats(-P.V_MAX, P.V_MAX), min_size=2, max_size=2),
    battery=st.floats(0.0, 1.0),
    power=st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4),
    rb=st.lists(
        st.tuples(st.integers(0, 1000), st.floats(0.0, 100.0), st.floats(-math.pi, math.pi)),
        max_size=10,
    ),
    t=st.floats(0.0, 1e9),
)
def test_sense_frame_round_trips_bit_exact_for_any_valid_floats(
    prox, heading, wheels, battery, power, rb, t
):
    msg = copy.deepcopy(sample(W.SenseFrame))
    msg.proximity_m, msg.heading_rad, msg.wheel_mps = prox, heading, wheels
    msg.battery, msg.power, msg.rb, msg.t = battery, power, rb, t
    back = W.decode(W.SenseFrame, msg.to_msgpack())
    assert bits(back.to_dict()) == bits(msg.to_dict())


@FAST
@given(
    x=st.floats(-1e4, 1e4),
    y=st.floats(-1e4, 1e4),
    heading=st.floats(-4.0, 4.0),
    battery=st.floats(0.0, 1.0),
    wheels=st.lists(st.floats(-P.V_MAX, P.V_MAX), min_size=2, max_size=2),
    medians=st.dictionaries(st.text(max_size=20), st.none() | st.floats(-1e6, 1e6), max_size=8),
)
def test_peer_act_and_agent_state_round_trip_bit_exact(x, y, heading, battery, wheels, medians):
    peer = copy.deepcopy(sample(W.Peer))
    peer.x, peer.y, peer.heading_rad, peer.battery = x, y, heading, battery
    act = copy.deepcopy(sample(W.Act))
    act.wheel_mps = wheels
    state = copy.deepcopy(sample(W.AgentState))
    state.x, state.y, state.battery, state.medians = x, y, battery, medians
    for msg in (peer, act, state):
        back = W.decode(type(msg), msg.to_msgpack())
        assert bits(back.to_dict()) == bits(msg.to_dict())


# --- decode(..., robot=N) ----------------------------------------------------------------


@pytest.mark.parametrize("cls", ROBOT_CLASSES, ids=lambda c: c.__name__)
def test_decode_rejects_another_robots_message(cls):
    payload = sample(cls).to_msgpack()
    assert sample(cls).robot == 3 or cls is W.Event
    own = sample(cls).robot
    assert W.decode(cls, payload, robot=own) == sample(cls)
    with pytest.raises(W.WireError, match=rf"{cls.__name__}\.robot"):
        W.decode(cls, payload, robot=own + 1)


def test_decode_robot_check_skips_messages_without_robot():
    payload = sample(W.WorldState).to_msgpack()
    assert W.decode(W.WorldState, payload, robot=2) == sample(W.WorldState)


# --- validation: each bad value raises WireError naming the field ------------------------


def expect_reject(cls, field_name: str, value, match: str | None = None) -> str:
    payload = payload_of(cls, **{field_name: value})
    with pytest.raises(W.WireError) as info:
        W.decode(cls, payload)
    text = str(info.value)
    assert text.startswith(f"{cls.__name__}.{field_name}:"), text
    if match is not None:
        assert match in text, text
    return text


ALL_FIELDS = [(cls, name) for cls in MESSAGE_CLASSES for name in cls.SCHEMA]
# Fields without a default are required on the wire; for the others see
# test_fields_with_defaults_may_be_omitted.
REQUIRED_FIELDS = [
    (cls, f.name)
    for cls in MESSAGE_CLASSES
    for f in fields(cls)
    if f.default is MISSING and f.default_factory is MISSING
]


@pytest.mark.parametrize(
    ("cls", "name"), REQUIRED_FIELDS, ids=[f"{c.__name__}.{n}" for c, n in REQUIRED_FIELDS]
)
def test_missing_field_is_named(cls, name):
    d = sample(cls).to_dict()
    del d[name]
    with pytest.raises(W.WireError, match=rf"^{cls.__name__}\.{name}: missing"):
        W.decode(cls, msgpack.packb(d))


def wrong_types(value):
    """Values of the wrong type for a field whose valid value is ``value``."""
    common = [None, {"a": 1}, b"\x00\x01"]
    if type(value) is bool:
        return [*common, 1, 0, 1.0, "true", [True]]
    if type(value) is int:
        return [*common, 1.5, float(value), True, False, str(value), [value]]
    if type(value) is float:
        return [*common, "1.0", str(value), True, False, [value]]
    if type(value) is str:
        return [*common, 1, 1.5, True, [value]]
    if type(value) is list:
        return [*common, "abc", 1, True, 1.5]
    if type(value) is dict:
        return [None, [], "abc", 1, True, b"\x00"]
    raise AssertionError(value)


WRONG_TYPE_CASES = [
    (cls, name, bad) for cls, name in ALL_FIELDS for bad in wrong_types(getattr(sample(cls), name))
]


@pytest.mark.parametrize(
    ("cls", "name", "bad"),
    WRONG_TYPE_CASES,
    ids=[f"{c.__name__}.{n}={b!r}"[:60] for c, n, b in WRONG_TYPE_CASES],
)
def test_wrong_type_is_named(cls, name, bad):
    expect_reject(cls, name, bad)


FLOAT_FIELDS = [
    (cls, name) for cls, name in ALL_FIELDS if type(getattr(sample(cls), name)) is float
]


@pytest.mark.parametrize(
    ("cls", "name"), FLOAT_FIELDS, ids=[f"{c.__name__}.{n}" for c, n in FLOAT_FIELDS]
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, -1e300])
def test_non_finite_or_huge_float_is_named(cls, name, bad):
    expect_reject(cls, name, bad, match="finite number")


LIST_FLOAT_CASES = [
    (W.SenseFrame, "proximity_m", 7, 0.5),
    (W.SenseFrame, "wheel_mps", 2, 0.1),
    (W.SenseFrame, "power", 4, 1e-3),
    (W.Act, "wheel_mps", 2, 0.1),
    (W.WorldState, "soil_face_x", 4, 1.5),
    (W.WorldState, "soil_face_mass", 4, 0.5),
]


@pytest.mark.parametrize(("cls", "name", "n", "ok"), LIST_FLOAT_CASES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "0.1", None, True])
def test_bad_float_inside_a_list_is_named(cls, name, n, ok, bad):
    for i in range(n):
        value = [ok] * n
        value[i] = bad
        expect_reject(cls, name, value)


@pytest.mark.parametrize(
    ("cls", "name", "bad", "match"),
    [
        (W.SenseFrame, "wheel_mps", [1e6, 0.0], "finite number"),
        (W.SenseFrame, "wheel_mps", [0.0, -0.23], "finite number"),
        (W.Act, "wheel_mps", [1e6, 0.0], "finite number"),
        (W.Act, "wheel_mps", [0.0, -1e6], "finite number"),
        (W.Act, "wheel_mps", [P.V_MAX * 1.01, 0.0], "finite number"),
        (W.SenseFrame, "battery", 2.0, "[0.0, 1.0]"),
        (W.SenseFrame, "battery", -0.01, "[0.0, 1.0]"),
        (W.Peer, "battery", 2.0, "[0.0, 1.0]"),
        (W.AgentState, "battery", 2.0, "[0.0, 1.0]"),
        (W.SenseFrame, "payload", 1.5, "[0.0, 1.0]"),
        (W.SenseFrame, "proximity_m", [0.5] * 6 + [1.5], "finite number"),
        (W.SenseFrame, "proximity_m", [-0.1] + [0.5] * 6, "finite number"),
        (W.SenseFrame, "power", [0.0, 0.0, 0.0, 11.0], "finite number"),
        (W.SenseFrame, "power", [-1e-9, 0.0, 0.0, 0.0], "finite number"),
        (W.SenseFrame, "heading_rad", 4.5, "finite number"),
        (W.SenseFrame, "t", -1.0, "finite number"),
        (W.SenseFrame, "tick", -1, "integer"),
        (W.SenseFrame, "tick", 2**53 + 1, "integer"),
        (W.SenseFrame, "tick", 2**64 - 1, "integer"),
        (W.SenseFrame, "tick", -(2**63), "integer"),
        (W.SenseFrame, "robot", 0, "[1, 1000]"),
        (W.SenseFrame, "robot", 1001, "[1, 1000]"),
        (W.SenseFrame, "rb", [[1001, 1.0, 0.0]], "rb"),
        (W.SenseFrame, "rb", [[1, 101.0, 0.0]], "rb"),
        (W.SenseFrame, "rb", [[1, 1.0, 5.0]], "rb"),
        (W.SenseFrame, "peers_expected", [0], "integer"),
        (W.Peer, "x", 1e5, "finite number"),
        (W.Peer, "hops", 256, "integer"),
        (W.Peer, "hops", -1, "integer"),
        (W.Peer, "heard", [1001], "integer"),
        (W.AgentState, "fill", {"x": -1}, "integer"),
        (W.AgentState, "medians", {"x": 1e7}, "finite number"),
        (W.AgentState, "thresholds", {"x": None}, "finite number"),
        (W.AgentState, "medians", {"k" * 65: 1.0}, "short strings"),
        (W.AgentState, "medians", {f"k{i}": 1.0 for i in range(65)}, "at most 64"),
        (W.Event, "robot", -1, "integer"),
        (W.Event, "detail", "x" * 257, "256"),
        (W.Act, "state", "s" * 33, "32"),
        (W.MaintainCommand, "token", "t" * 257, "256"),
        (W.MaintainCommand, "robot", 0, "integer"),
        (W.RunInfo, "version", "v" * 33, "32"),
        (W.WorldState, "soil_face_mass", [1.5], "finite number"),
    ],
)
def test_out_of_range_value_is_named(cls, name, bad, match):
    expect_reject(cls, name, bad, match=match)


@pytest.mark.parametrize(
    ("cls", "name", "bad"),
    [
        (W.SenseFrame, "proximity_m", [0.5] * 6),
        (W.SenseFrame, "proximity_m", [0.5] * 8),
        (W.SenseFrame, "proximity_m", []),
        (W.SenseFrame, "wheel_mps", [0.1]),
        (W.SenseFrame, "wheel_mps", [0.1, 0.1, 0.1]),
        (W.SenseFrame, "power", [0.0] * 3),
        (W.SenseFrame, "power", [0.0] * 5),
        (W.Act, "wheel_mps", []),
        (W.Act, "wheel_mps", [0.1, 0.1, 0.1]),
        (W.SenseFrame, "rb", [[1, 1.0]]),
        (W.SenseFrame, "rb", [[1, 1.0, 0.0, 0.0]]),
        (W.SenseFrame, "rb", [1, 1.0, 0.0]),
        (W.SenseFrame, "maintenance", ["motor", "sensor", "excavation", "motor"]),
        (W.SenseFrame, "peers_expected", list(range(1, 1001)) + [1]),
        (W.Peer, "flags", ["motor"] * 4),
        (W.MaintainCommand, "subsystems", ["motor"] * 4),
        (W.WorldState, "soil_face_x", [1.5] * 65),
    ],
)
def test_wrong_list_length_is_named(cls, name, bad):
    text = expect_reject(cls, name, bad)
    assert "item" in text or "list" in text, text


@pytest.mark.parametrize(
    ("cls", "name", "bad"),
    [
        (W.SenseFrame, "maintenance", ["wheels"]),
        (W.SenseFrame, "serviced", ["Motor"]),
        (W.Act, "maintenance_request", ["motor_left"]),
        (W.Peer, "flags", ["sensors"]),
        (W.AgentState, "flags", [""]),
        (W.MaintainCommand, "subsystems", ["battery"]),
    ],
)
def test_unknown_subsystem_is_named_with_the_choices(cls, name, bad):
    expect_reject(cls, name, bad, match="sensor, motor, excavation")


def test_unknown_event_kind_and_run_status_are_named():
    expect_reject(W.Event, "kind", "explode", match="fault_raised")
    expect_reject(W.RunInfo, "status", "done", match="running")


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("v", [0, 2, -1, 99, "1", None, [1], 2**64 - 1])
def test_unknown_schema_version(cls, v):
    with pytest.raises(W.WireError, match=rf"^{cls.__name__}\.v: unknown schema version"):
        W.decode(cls, payload_of(cls, v=v))


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_missing_schema_version(cls):
    d = sample(cls).to_dict()
    del d["v"]
    with pytest.raises(W.WireError, match=rf"^{cls.__name__}\.v: unknown schema version"):
        W.decode(cls, msgpack.packb(d))


@pytest.mark.parametrize("v", [True, 1.0])
def test_schema_version_must_be_the_integer_one(v):
    with pytest.raises(W.WireError, match=r"\.v: unknown schema version"):
        W.decode(W.CommandReply, payload_of(W.CommandReply, v=v))


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("value", [[], [1, 2], 1, -1, 1.5, "x", None, True, b"x", [{"v": 1}]])
def test_non_map_payload(cls, value):
    with pytest.raises(W.WireError, match=rf"^{cls.__name__}: payload must be a msgpack map"):
        W.decode(cls, msgpack.packb(value, use_bin_type=True))


@pytest.mark.parametrize(
    "payload",
    [
        b"\x81\x01\x02",  # {1: 2}: integer key
        b"\x81\xc0\x02",  # {nil: 2}
        b"\x81\x91\x01\x02",  # {[1]: 2}: unhashable key
        b"\x81\x81\xa1a\x01\x02",  # {{"a": 1}: 2}
    ],
)
def test_non_string_map_keys(payload):
    for cls in MESSAGE_CLASSES:
        with pytest.raises(W.WireError):
            W.decode(cls, payload)


def test_bytes_map_keys_do_not_count_as_field_names():
    # strict_map_key lets bin keys through; they must not satisfy str field names.
    d = {k.encode() if isinstance(k, str) else k: v for k, v in sample(W.Act).to_dict().items()}
    with pytest.raises(W.WireError):
        W.decode(W.Act, msgpack.packb(d, use_bin_type=True))


def test_fields_with_defaults_may_be_omitted():
    cmd = W.decode(W.MaintainCommand, msgpack.packb({"v": 1, "robot": 3}))
    assert cmd == W.MaintainCommand(robot=3)


def test_a_frame_from_before_the_beacons_reply_decodes_as_not_heard():
    """``SenseFrame.beacon_heard`` was added later: a frame without it (an older world, a
    recording) decodes with it false, on both decoders."""
    d = msgpack.unpackb(sample(W.SenseFrame).to_msgpack())
    del d["beacon_heard"]
    frame = W.decode(W.SenseFrame, msgpack.packb(d), robot=3)
    assert frame.beacon_heard is False and frame.peers_expected == [1, 2, 4, 5]
    assert W.SenseFrame.from_msgpack(msgpack.packb(d)).beacon_heard is False


# --- field-value mutations (hypothesis) ------------------------------------------------------

MSGPACK_SCALAR = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=40)
    | st.binary(max_size=40)
)
MSGPACK_VALUE = st.recursive(
    MSGPACK_SCALAR,
    lambda inner: (
        st.lists(inner, max_size=8) | st.dictionaries(st.text(max_size=10), inner, max_size=6)
    ),
    max_leaves=30,
)


def mutate_field(data, cls) -> tuple[str, dict]:
    """The map of ``cls``'s sample with one field (or one item of a list) replaced by any
    msgpack value: (the field's name, the map)."""
    d = sample(cls).to_dict()
    name = data.draw(st.sampled_from(sorted(d)), label="field")
    old = d[name]
    if isinstance(old, list) and old and data.draw(st.booleans(), label="mutate item"):
        i = data.draw(st.integers(0, len(old) - 1), label="index")
        new = list(old)
        new[i] = data.draw(MSGPACK_VALUE, label="item")
    else:
        new = data.draw(MSGPACK_VALUE, label="value")
    d[name] = new
    return name, d


def edit_bytes(data, cls) -> bytes:
    """``cls``'s sample payload with one to four bytes set, inserted or deleted."""
    payload = bytearray(sample(cls).to_msgpack())
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        i = data.draw(st.integers(0, len(payload) - 1), label="position")
        op = data.draw(st.sampled_from(["set", "insert", "delete"]), label="op")
        if op == "set":
            payload[i] = data.draw(st.integers(0, 255), label="byte")
        elif op == "insert":
            payload[i:i] = data.draw(st.binary(min_size=1, max_size=6), label="bytes")
        elif len(payload) > 1:
            del payload[i]
    return bytes(payload)


@FAST
@given(data=st.data(), cls=st.sampled_from(MESSAGE_CLASSES))
def test_random_field_mutation_is_rejected_by_name_or_accepted_valid(data, cls):
    name, d = mutate_field(data, cls)
    payload = msgpack.packb(d, use_bin_type=True)
    try:
        msg = W.decode(cls, payload)
    except W.WireError as e:
        assert str(e).startswith(f"{cls.__name__}.{name}:"), str(e)
        return
    assert_stable(msg)


@FAST
@given(data=st.data(), cls=st.sampled_from(MESSAGE_CLASSES))
def test_random_byte_edits_of_valid_payloads(data, cls):
    msg = try_decode(cls, edit_bytes(data, cls))
    if msg is not None:
        assert_stable(msg)


@FAST
@given(st.binary(max_size=600))
def test_random_bytes(payload):
    for cls in MESSAGE_CLASSES:
        msg = try_decode(cls, payload)
        assert msg is None or isinstance(msg, cls)


@FAST
@given(MSGPACK_VALUE)
def test_random_msgpack_structures(value):
    payload = msgpack.packb(value, use_bin_type=True)
    for cls in MESSAGE_CLASSES:
        assert try_decode(cls, payload) is None or isinstance(value, dict)


# --- garbage: truncation, nesting, huge lengths, ext, oversize -------------------------------


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_truncated_payload_at_every_cut_point(cls):
    payload = sample(cls).to_msgpack()
    for cut in range(len(payload)):
        with pytest.raises(W.WireError):
            W.decode(cls, payload[:cut])


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_trailing_bytes_are_rejected(cls):
    with pytest.raises(W.WireError, match="not valid msgpack"):
        W.decode(cls, sample(cls).to_msgpack() + b"\xc0")


def _decode_counting_calls(cls, payload: bytes) -> tuple[W.WireError | None, int]:
    """``decode(cls, payload)``'s WireError (None if it decoded) and how many function calls,
    Python or C, it made: a measure of its work that does not depend on the machine's load.
    Counted on a second decode: the first of a class in a process also fills its caches (an
    error path's first use), hundreds of calls that a worker which ran no other wire test
    before this one counted (635 for a SenseFrame), and that no later message pays. The cyclic
    garbage collector is off while counting: a collection the decoder's allocations trigger
    calls whatever ``gc.callbacks`` another test left registered in this worker (a Dask
    cluster's), no work of the decoder's (once 66 calls for an Act against its 8)."""
    calls = 0

    def count(frame, event, arg) -> None:
        nonlocal calls
        if event in ("call", "c_call"):
            calls += 1

    try:
        W.decode(cls, payload)
    except W.WireError:
        pass
    was_enabled = gc.isenabled()
    gc.disable()
    sys.setprofile(count)
    try:
        W.decode(cls, payload)
    except W.WireError as e:
        return e, calls
    finally:
        sys.setprofile(None)
        if was_enabled:
            gc.enable()
    return None, calls


def guarded(payload: bytes, cause: str, *, max_calls: int = 50, max_bytes: int = 16 << 20) -> None:
    """Every class rejects ``payload`` with WireError because msgpack's own limit (``cause``, a
    regex on the msgpack error the WireError was raised from) stopped the decoder, in bounded
    work: a few calls per message, never one per level or item, and no big allocation."""
    for cls in MESSAGE_CLASSES:
        tracemalloc.start()
        try:
            error, calls = _decode_counting_calls(cls, payload)
        finally:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        assert error is not None, f"{cls.__name__} decoded {payload[:16]!r}..."
        assert str(error).startswith("not valid msgpack:"), f"{cls.__name__}: {error}"
        origin = error.__context__  # (``raise ... from None`` hides it, but keeps it)
        assert re.search(cause, f"{type(origin).__name__}: {origin}"), f"{cls.__name__}: {origin!r}"
        assert calls <= max_calls, f"{cls.__name__}: {calls} calls"
        assert peak < max_bytes, f"{cls.__name__}: peak {peak / 1e6:.1f} MB"


DEPTH_LIMIT = "^StackError"  # msgpack's unpacker stops at 1024 levels, however deep it goes


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "payload",
    [
        b"\x91" * 100_000 + b"\xc0",  # 100,000 levels of [[[...nil...]]]
        b"\x81\xa1v" + b"\x91" * 100_000 + b"\xc0",  # the same under a map key
        b"\x81\xa1a" * 50_000 + b"\xc0",  # 50,000 levels of {"a": {"a": ...}}
        b"\xdc\x00\x01" * 30_000 + b"\xc0",  # array16 headers
    ],
    ids=["array", "array-in-map", "map", "array16"],
)
def test_deeply_nested_payload(payload):
    guarded(payload, DEPTH_LIMIT)


ARRAY_CAP = r"exceeds max_array_len\(1024\)"
MAP_CAP = r"exceeds max_map_len\(4096\)"
# a str or bin longer than the payload, or than the cap: refused before reading it
STR_REFUSED = r"incomplete input|exceeds max_str_len\(65536\)"
BIN_REFUSED = r"incomplete input|exceeds max_bin_len\(65536\)"


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("payload", "cause"),
    [
        (b"\xdd\xff\xff\xff\xff", ARRAY_CAP),  # array32 of 4G items
        (b"\xdd\xff\xff\xff\xff" + b"\xc0" * 1000, ARRAY_CAP),
        (b"\xdf\xff\xff\xff\xff", MAP_CAP),  # map32 of 4G pairs
        (b"\xdf\xff\xff\xff\xff" + b"\xa1a\xc0" * 100, MAP_CAP),
        (b"\xdb\xff\xff\xff\xff", STR_REFUSED),  # str32 of 4 GB
        (b"\xdb\xff\xff\xff\xff" + b"a" * 1000, STR_REFUSED),
        (b"\xc6\xff\xff\xff\xff", BIN_REFUSED),  # bin32 of 4 GB
        (b"\xc6\xff\xff\xff\xff" + b"\x00" * 1000, BIN_REFUSED),
        (b"\xc9\xff\xff\xff\xff\x05", r"exceeds max_ext_len\(0\)"),  # ext32 of 4 GB
        (b"\xdc\xff\xff", ARRAY_CAP),  # array16 of 65535 items
        (b"\xde\xff\xff", MAP_CAP),  # map16 of 65535 pairs
        (b"\xda\xff\xff", STR_REFUSED),  # str16 of 65535 bytes
        (b"\x81\xa1v\xdd\xff\xff\xff\xff", ARRAY_CAP),  # huge array as a field value
        (b"\x81\xa1v\xdb\xff\xff\xff\xff", STR_REFUSED),  # huge str as a field value
        (b"\x91" * 1000 + b"\xdd\xff\xff\xff\xff", ARRAY_CAP),  # huge array at depth
    ],
)
def test_huge_declared_length(payload, cause):
    guarded(payload, cause)


@pytest.mark.timeout(60)
def test_nested_max_length_arrays_do_not_amplify_memory():
    guarded(b"\xdc\x40\x00" * 1100, ARRAY_CAP)


@pytest.mark.parametrize(
    "payload",
    [
        b"\xd4\x05\x00",  # fixext1
        b"\xd5\x05\x00\x00",  # fixext2
        b"\xd8\x05" + b"\x00" * 16,  # fixext16
        b"\xc7\x03\x05abc",  # ext8
        b"\xc8\x00\x03\x05abc",  # ext16
        b"\xc7\x00\x05",  # ext8 of zero length
        b"\xd6\xff\x00\x00\x00\x00",  # timestamp32
        b"\xd7\xff" + b"\x00" * 8,  # timestamp64
        b"\xc7\x0c\xff" + b"\x00" * 12,  # timestamp96
        b"\xc1",  # never-used type byte
    ],
)
def test_ext_types_and_reserved_bytes_are_rejected(payload):
    for cls in MESSAGE_CLASSES:
        with pytest.raises(W.WireError):
            W.decode(cls, payload)


@pytest.mark.parametrize(
    "ext", [msgpack.ExtType(5, b"abc"), msgpack.Timestamp(0)], ids=["ext5", "timestamp"]
)
@pytest.mark.parametrize(
    ("cls", "name"),
    [(W.SenseFrame, "battery"), (W.Act, "state"), (W.WorldState, "metrics"), (W.RunInfo, "config")],
)
def test_ext_inside_a_message_is_rejected(cls, name, ext):
    value = {"k": ext} if name in ("metrics", "config") else ext
    with pytest.raises(W.WireError):
        W.decode(cls, payload_of(cls, **{name: value}))


def test_zero_length_ext_inside_a_free_form_field_is_rejected():
    with pytest.raises(W.WireError):
        W.decode(W.WorldState, payload_of(W.WorldState, metrics={"k": msgpack.ExtType(5, b"")}))


def test_deep_but_legal_nesting_in_a_free_form_field_re_encodes():
    # msgpack's unpacker stops at 1024 levels; whatever it admits, the packer can write again.
    d = sample(W.WorldState).to_dict()
    deep = None
    for _ in range(1000):
        deep = [deep]
    d["metrics"] = {"deep": deep}
    payload = msgpack.packb(d)
    msg = W.decode(W.WorldState, payload)
    assert msg.to_msgpack() == payload


def test_oversized_payload_is_rejected_before_decoding():
    assert W.MAX_PAYLOAD_BYTES == 1 << 20
    too_big = b"\x00" * (W.MAX_PAYLOAD_BYTES + 1)
    for cls in MESSAGE_CLASSES:
        for payload in (too_big, bytearray(too_big), memoryview(too_big)):
            with pytest.raises(W.WireError, match="exceeds"):
                W.decode(cls, payload)


def test_oversized_valid_looking_message_is_rejected():
    d = sample(W.Event).to_dict()
    d["padding"] = "x" * W.MAX_PAYLOAD_BYTES
    with pytest.raises(W.WireError, match="exceeds"):
        W.decode(W.Event, msgpack.packb(d))


def test_payload_at_the_size_limit_is_decoded():
    d = sample(W.Event).to_dict()
    # Pad with bin chunks (each below max_bin_len) up to exactly MAX_PAYLOAD_BYTES.
    d["padding"] = [b"\x00" * 60_000 for _ in range(W.MAX_PAYLOAD_BYTES // 60_000 + 1)]
    payload = msgpack.packb(d, use_bin_type=True)
    while len(payload) != W.MAX_PAYLOAD_BYTES:
        over = len(payload) - W.MAX_PAYLOAD_BYTES
        last = d["padding"][-1]
        d["padding"][-1] = last[: max(0, len(last) - over)]
        if not d["padding"][-1]:
            d["padding"].pop()
        payload = msgpack.packb(d, use_bin_type=True)
    assert W.decode(W.Event, payload) == sample(W.Event)
    with pytest.raises(W.WireError, match="exceeds"):
        W.decode(W.Event, payload + b"\xc0")


@pytest.mark.parametrize("payload", [b"", b"\xc0", b"\x80", b"\x90", b"\xa0"])
def test_empty_and_trivial_payloads(payload):
    for cls in MESSAGE_CLASSES:
        with pytest.raises(W.WireError):
            W.decode(cls, payload)


def test_wire_error_is_a_value_error():
    assert issubclass(W.WireError, ValueError)


# --- RejectCounter ---------------------------------------------------------------------------


def test_reject_counter_counts_per_key_and_logs_once_per_sender(caplog):
    counter = W.RejectCounter()
    err = W.WireError("Act.tick: missing")
    with caplog.at_level(logging.WARNING, logger="twin.wire"):
        for _ in range(3):
            counter.reject("k/robot/1/act", "agent-a", err)
        counter.reject("k/robot/2/act", "agent-a", err)
        counter.reject("k/robot/2/act", "agent-b", err)
        counter.reject("k/robot/2/act", "agent-b", err)
    snap = counter.snapshot()
    assert snap == {"total": 6, "by_key": {"k/robot/1/act": 3, "k/robot/2/act": 3}}
    records = [r for r in caplog.records if r.name == "twin.wire"]
    assert len(records) == 2
    assert all(r.levelno == logging.WARNING for r in records)
    assert "agent-a" in records[0].getMessage() and "k/robot/1/act" in records[0].getMessage()
    assert "agent-b" in records[1].getMessage()
    assert "Act.tick: missing" in records[0].getMessage()


def test_reject_counter_uses_the_given_logger(caplog):
    logger = logging.getLogger("test.rejects")
    counter = W.RejectCounter(logger)
    with caplog.at_level(logging.WARNING, logger="test.rejects"):
        counter.reject("key", "s", W.WireError("x"))
        counter.reject("key", "s", W.WireError("y"))
    assert [r.name for r in caplog.records] == ["test.rejects"]


def test_reject_counter_snapshot_is_a_copy():
    counter = W.RejectCounter()
    counter.reject("a", "s", W.WireError("x"))
    snap = counter.snapshot()
    snap["by_key"]["a"] = 99
    assert counter.snapshot() == {"total": 1, "by_key": {"a": 1}}
    assert W.RejectCounter().snapshot() == {"total": 0, "by_key": {}}


def test_reject_counter_is_thread_safe(caplog):
    counter = W.RejectCounter(logging.getLogger("test.rejects.threads"))
    n_threads, n_each = 8, 2000

    def work(i: int) -> None:
        for j in range(n_each):
            counter.reject(f"key{j % 3}", f"sender{i}", W.WireError("x"))

    with caplog.at_level(logging.WARNING, logger="test.rejects.threads"):
        threads = [threading.Thread(target=work, args=(i,)) for i in range(n_threads)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    snap = counter.snapshot()
    assert snap["total"] == n_threads * n_each
    assert sum(snap["by_key"].values()) == n_threads * n_each
    assert len(caplog.records) == n_threads


# --- helpers --------------------------------------------------------------------------------


@FAST
@given(st.floats(-1e6, 1e6))
def test_wrap_angle(a):
    w = W.wrap_angle(a)
    assert -math.pi <= w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-6)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-6)
