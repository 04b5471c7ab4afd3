"""A recording's pieces without a bus: the exact JSON transcoding, simulated time, and the
Foxglove scene against Foxglove's own schemas (tests/system/test_record.py records real runs)."""

from __future__ import annotations

import json
import math

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.json_schema_check import violations
from twin.launch import foxglove
from twin.launch.transcode import DT_NS, SimClock, to_json, to_msgpack
from twin.protocol import wire
from twin.protocol.config import RunConfig
from twin.protocol.json_schema import incomplete
from twin.world.world import World

SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from([0.0, -0.0, 5e-324, 1.7976931348623157e308, 0.1 + 0.2, 1 / 3])
    | st.text(max_size=20)
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=6)
    ),
    max_leaves=40,
)


@settings(
    max_examples=500, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(VALUES)
def test_json_gives_back_any_msgpack_payload_byte_for_byte(value):
    data = msgpack.packb(value, use_bin_type=True)
    got = to_json(data)
    assert got is not None, value
    text, decoded = got
    assert to_msgpack(text) == data
    assert json.loads(text) == decoded
    # and what a JSON reader sees is the value, its types kept (1.0 stays a float)
    again = json.loads(text)
    assert msgpack.packb(again, use_bin_type=True) == data


def test_each_wire_message_is_json_and_back_exactly():
    world = World(RunConfig(robots=3, scenario="combined", seed=3))
    frames = world.reset(seed=3)
    for _ in range(300):
        frames = world.step({})
    payloads = [f.to_msgpack() for f in frames.values()]
    payloads.append(world.world_state().to_msgpack())
    payloads.append(wire.RunResults(results=world.results()).to_msgpack())
    for data in payloads:
        text, _ = to_json(data)
        assert to_msgpack(text) == data


@pytest.mark.parametrize(
    "data",
    [
        msgpack.packb({"x": 1.5}, use_single_float=True),  # float32: msgpack writes float64
        msgpack.packb({"x": b"\x00"}, use_bin_type=True),  # bin: no JSON type
        msgpack.packb({"x": math.nan}),  # the wire refuses NaN; JSON has none
        msgpack.packb({"x": math.inf}),
        b"\x81\xa1x\xd0\x01",  # {"x": 1} as int8: msgpack writes 1 as a fixint
        b"\x81\xd9\x01x\x01",  # a str8 key where msgpack writes a fixstr
        msgpack.packb(msgpack.ExtType(1, b"a")),
        b"\xc1",
        b"",
        b"\x00" * (wire.MAX_PAYLOAD_BYTES + 1),
    ],
    ids=["float32", "bin", "nan", "inf", "int8", "str8", "ext", "reserved", "empty", "huge"],
)
def test_payloads_json_cannot_hold_exactly_are_left_to_the_bytes(data):
    assert to_json(data) is None


def test_simulated_time_of_the_world_agents_and_the_rest():
    clock = SimClock()
    assert clock.stamp({"v": 1}, world=False) == 0  # nothing yet: time 0
    assert clock.stamp({"tick": 10}, world=True) == 10 * DT_NS
    assert clock.stamp({"tick": 7}, world=False) == 7 * DT_NS  # an agent's late message
    assert clock.stamp({"results": {}}, world=False) == 10 * DT_NS  # none: the latest instant
    assert clock.stamp({"tick": 8}, world=True) == 8 * DT_NS  # out of order, not a reset
    assert clock.stamp({"tick": 500}, world=True) == 500 * DT_NS
    assert clock.stamp({"tick": "x"}, world=True) == 500 * DT_NS
    # a reset: the world's tick back to 0 starts an epoch just after the latest instant
    assert clock.stamp({"tick": 0}, world=True) == 501 * DT_NS
    assert clock.stamp({"tick": 1}, world=False) == 502 * DT_NS
    assert clock.stamp({"tick": 499}, world=False) == 502 * DT_NS  # of the old world: latest
    assert clock.stamp({"tick": 5}, world=True) == 506 * DT_NS


def _scene_messages():
    config = RunConfig(robots=4, scenario="combined", seed=2)
    world = World(config)
    world.reset(seed=2)
    for _ in range(200):
        world.step({})
    state = world.world_state().to_dict()
    state["soil_face_x"][1] += 0.4  # a dug row, and a face block half gone
    state["soil_face_mass"][1] = 0.5
    info = wire.RunInfo(status="running", tick=1, t=0.01, config=config.to_dict(), version="0")
    event = wire.Event(tick=3, t=0.03, kind="fault_raised", robot=2, detail="motor")
    scene = foxglove.Scene()
    out = list(scene.views("RunInfo", info.to_dict(), 10))
    out += scene.views("WorldState", state, 20)
    out += scene.views("Event", event.to_dict(), 30)
    out += scene.views("WorldState", state, 40)  # the same faces: no new soil
    out += scene.views("RunInfo", info.to_dict(), 50)  # the same site: no new walls
    return out


def test_the_scene_is_in_foxglove_schemas_and_satisfies_them():
    out = _scene_messages()
    topics = [t for t, _, _ in out]
    assert topics == [
        foxglove.SITE,
        foxglove.SOIL,
        foxglove.ROBOTS,
        foxglove.TF,
        foxglove.LOG,
        foxglove.ROBOTS,
        foxglove.TF,
    ]
    for topic, name, message in out:
        schema = json.loads(foxglove.schema(name))
        assert schema["title"] == name and incomplete(schema) == []
        assert violations(message, schema) == [], topic
        json.dumps(message, allow_nan=False)


def test_the_scene_shows_the_robots_soil_walls_and_events():
    out = {t: m for t, _, m in _scene_messages()}
    robots = out[foxglove.ROBOTS]["entities"]
    assert [e["id"] for e in robots] == ["robot/1", "robot/2", "robot/3", "robot/4"]
    assert all(e["cylinders"] and e["texts"] for e in robots)
    tf = out[foxglove.TF]["transforms"]
    assert [t["child_frame_id"] for t in tf] == ["robot1", "robot2", "robot3", "robot4"]
    assert all(t["parent_frame_id"] == foxglove.WORLD_FRAME for t in tf)
    soil = out[foxglove.SOIL]["entities"][0]["cubes"]
    assert len(soil) == 4 * 25 - 2  # 4 rows of 25 blocks, two dug in row 1
    assert min(c["size"]["z"] for c in soil) == pytest.approx(0.1)  # the half-gone face block
    site = out[foxglove.SITE]["entities"][0]
    assert len(site["lines"][0]["points"]) == 16  # 8 wall segments
    entry = out[foxglove.LOG]
    assert entry["level"] == 3 and entry["message"] == "fault_raised robot 2: motor"
    assert entry["timestamp"] == {"sec": 0, "nsec": 30}
