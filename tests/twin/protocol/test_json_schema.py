"""The wire's JSON Schemas: made from the messages' SCHEMA, complete, true to the validators, and
the copy in docs/schemas up to date."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.json_schema_check import violations
from twin.protocol import wire
from twin.protocol import wire_fields as F
from twin.protocol.config import RunConfig
from twin.protocol.json_schema import (
    DOCS_DIR,
    MESSAGE_CLASSES,
    incomplete,
    json_schema,
    main,
    stale,
    write,
)
from twin.world.world import World


def test_every_message_class_of_the_wire_has_a_schema():
    names = {c.__name__ for c in MESSAGE_CLASSES}
    of_wire = {
        n
        for n in wire.__all__
        if isinstance(getattr(wire, n), type)
        and issubclass(getattr(wire, n), wire.Message)
        and n != "Message"
    }
    assert names == of_wire


def test_docs_schemas_are_up_to_date():
    assert stale() == [], "run: python -m twin.protocol.json_schema"
    assert main(["--check"]) == 0


def test_check_finds_a_stale_a_missing_and_an_extra_file(tmp_path, capsys):
    write(tmp_path)
    assert main(["--check", str(tmp_path)]) == 0
    (tmp_path / "Act.json").write_text("{}\n")
    (tmp_path / "Peer.json").unlink()
    (tmp_path / "Old.json").write_text("{}\n")
    assert sorted(stale(tmp_path)) == ["Act.json", "Old.json", "Peer.json"]
    assert main(["--check", str(tmp_path)]) == 1
    assert "Act.json: out of date" in capsys.readouterr().err
    write(tmp_path)
    assert stale(tmp_path) == []


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_every_schema_is_complete(cls):
    s = json_schema(cls)
    assert incomplete(s) == []
    assert s["title"] == cls.__name__ and s["description"]
    assert set(s["properties"]) == {"v", *cls.SCHEMA}
    assert json.loads((DOCS_DIR / f"{cls.__name__}.json").read_text()) == s


def test_incomplete_names_each_gap():
    assert incomplete({"type": "array"}) == ["$[]"]
    assert incomplete({"type": "object"}) == ["${}"]
    assert incomplete({}) == ["$"]
    assert incomplete({"type": "object", "properties": {"a": {"type": "array", "items": {}}}}) == [
        "$.a[]"
    ]
    assert incomplete({"anyOf": [{"type": "null"}, {"type": "object"}]}) == ["$|1{}"]
    with pytest.raises(AssertionError, match="no types"):

        class Loose(wire.Message):
            SCHEMA = {"anything": F.Any_}

        json_schema(Loose)


def test_optional_fields_are_not_required():
    s = json_schema(wire.RunInfo)
    assert "demo" not in s["required"] and "recalled" not in s["required"]
    assert {"v", "status", "tick", "t", "config", "version"} <= set(s["required"])
    assert json_schema(wire.ControlCommand)["required"] == ["v", "action"]


def test_a_world_runs_messages_satisfy_their_schemas():
    """What the world sends, every field of it, is what the schemas describe (strictly: no key
    that the schema does not name)."""
    config = RunConfig(robots=3, scenario="combined", seed=3, duration=30.0)
    world = World(config)
    world.reset(seed=3)
    for _ in range(2000):
        world.step({})
    state = world.world_state()
    assert violations(state.to_dict(), json_schema(wire.WorldState)) == []
    results = world.results()
    results["rejected_messages"] = 0
    body = wire.RunResults(results=results).to_dict()
    assert violations(body, json_schema(wire.RunResults)) == []
    info = wire.RunInfo(status="running", tick=1, t=0.01, config=config.to_dict(), version="0")
    assert violations(info.to_dict(), json_schema(wire.RunInfo)) == []
    # and the checker does find a key the schema does not name, or a value out of bounds
    body["results"]["robots"][0]["new_field"] = 1
    body["results"]["seed"] = -1
    got = violations(body, json_schema(wire.RunResults))
    assert any("new_field: not in the schema" in g for g in got), got
    assert any("seed: -1 outside" in g for g in got), got


FIELDS = st.sampled_from(
    [
        F.Int(-3, 7),
        F.Float(0.0, 1.0),
        F.Str(4, ("a", "bb")),
        F.Str(3),
        F.ListOf(F.Int(0, 2), 3),
        F.ListOf(F.Float(-1.0, 1.0), 2, exact=2),
        F.Tuple(F.Int(0, 9), F.Float(0.0, 1.0)),
        F.MapOf(F.Optional(F.Float(0.0, 1.0)), 2),
        F.Record({"a": F.Int(0, 1), "b": F.Bool}, required=("a",)),
        F.Bool,
    ]
)
VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-10, 10)
    | st.floats(-2.0, 2.0)
    | st.sampled_from(["a", "bb", "ccc", "dddd"]),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.sampled_from(["a", "b", "c"]), inner, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=600, derandomize=True, deadline=None)
@given(check=FIELDS, value=VALUES)
def test_a_schema_accepts_what_its_validator_accepts(check, value):
    try:
        check(value)
        accepted = True
    except F.WireError:
        accepted = False
    schema = F.describe(check)
    if schema.get("type") == "object" and "properties" in schema:
        schema = {**schema, "additionalProperties": {}}  # a Record passes other keys
    if accepted:
        assert violations(value, schema) == [], (value, schema)
    elif not (isinstance(value, float) and value != value):  # (NaN: no JSON value)
        assert violations(value, schema) != [], (value, schema)
