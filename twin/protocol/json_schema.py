"""JSON Schemas of the wire's messages, made from their ``SCHEMA`` definitions.

Every field has its type, its bounds (numbers' range, strings' length and choices, lists' length)
and, for lists and maps, the schema of their items, down to the maps of
``twin.protocol.wire_records``. Recordings carry them (``twin.launch.record``: schema encoding
``jsonschema``), and ``docs/schemas/<Message>.json`` holds a copy for readers of the protocol,
beside ``RunConfig.json``, the schema of a run's configuration (msgspec's, from RunConfig's field
types: the rules of ``twin.protocol.config``)::

    python -m twin.protocol.json_schema            # write docs/schemas/
    python -m twin.protocol.json_schema --check    # exit 1 if docs/schemas/ is out of date

The schemas follow JSON Schema 2020-12 (a tuple is ``prefixItems``, with ``items`` too for the
readers of older drafts).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import msgspec

from twin.protocol import wire
from twin.protocol.config import RunConfig
from twin.protocol.message import optional_fields
from twin.protocol.wire_fields import describe

#: Every message of the wire, in the order of docs/protocol.md
MESSAGE_CLASSES: tuple[type[wire.Message], ...] = (
    wire.SenseFrame,
    wire.Act,
    wire.Peer,
    wire.AgentState,
    wire.WorldState,
    wire.Event,
    wire.RunInfo,
    wire.RunResults,
    wire.MaintainCommand,
    wire.ControlCommand,
    wire.CommandReply,
    wire.ReplayCommand,
    wire.ReplayStatus,
)
DOCS_DIR = Path(__file__).resolve().parents[2] / "docs" / "schemas"
DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema(cls: type[wire.Message]) -> dict[str, Any]:
    """The JSON Schema of ``cls``'s payload (a map of its fields and the schema version ``v``).

    Fields with a default may be left out by a sender; every other one is required.
    """
    optional = optional_fields(cls)
    props: dict[str, Any] = {"v": {"type": "integer", "const": wire.SCHEMA_VERSION}}
    for name, check in cls.SCHEMA.items():
        props[name] = describe(check)
    doc = (cls.__doc__ or "").strip().splitlines()
    schema = {
        "$schema": DIALECT,
        "title": cls.__name__,
        "description": doc[0] if doc else "",
        "type": "object",
        "properties": props,
        "required": ["v", *(n for n in cls.SCHEMA if n not in optional)],
    }
    gaps = incomplete(schema)
    assert not gaps, f"{cls.__name__}: no types at {', '.join(gaps)}"
    return schema


def incomplete(schema: Any, path: str = "$") -> list[str]:
    """Where ``schema`` says nothing of a value's type: a schema without ``type`` or
    alternatives, a list without ``items``, a map with neither ``properties`` nor a schema of
    its values. Empty for a complete schema."""
    if not isinstance(schema, dict):
        return [path]
    alts = schema.get("anyOf", schema.get("oneOf"))
    if alts is not None:
        return [g for i, s in enumerate(alts) for g in incomplete(s, f"{path}|{i}")]
    if "type" not in schema and "const" not in schema and "enum" not in schema:
        return [path]
    out: list[str] = []
    if schema.get("type") == "array":
        if not isinstance(schema.get("items"), dict):
            return [f"{path}[]"]
        out += incomplete(schema["items"], f"{path}[]")
        for i, s in enumerate(schema.get("prefixItems", ())):
            out += incomplete(s, f"{path}[{i}]")
    if schema.get("type") == "object":
        props, extra = schema.get("properties"), schema.get("additionalProperties")
        if not props and not isinstance(extra, dict):
            return [f"{path}{{}}"]
        for name, s in (props or {}).items():
            out += incomplete(s, f"{path}.{name}")
        if isinstance(extra, dict):
            out += incomplete(extra, f"{path}.*")
    return out


def run_config_schema() -> dict[str, Any]:
    """The JSON Schema of a run's configuration, from RunConfig's msgspec field types."""
    _, components = msgspec.json.schema_components([RunConfig])
    body = dict(components["RunConfig"])
    body.pop("title", None)
    doc = (RunConfig.__doc__ or "").strip().splitlines()
    body["description"] = doc[0] if doc else ""
    schema = {"$schema": DIALECT, "title": "RunConfig", **body}
    gaps = incomplete(schema)
    assert not gaps, f"RunConfig: no types at {', '.join(gaps)}"
    return schema


def text(cls: type[wire.Message]) -> str:
    """``cls``'s schema as docs/schemas holds it."""
    return json.dumps(json_schema(cls), indent=2) + "\n"


def documents() -> dict[str, str]:
    """Every file of docs/schemas, by name: each message's schema, and RunConfig's."""
    out = {f"{cls.__name__}.json": text(cls) for cls in MESSAGE_CLASSES}
    out["RunConfig.json"] = json.dumps(run_config_schema(), indent=2) + "\n"
    return out


def stale(directory: Path = DOCS_DIR) -> list[str]:
    """The files of ``directory`` that differ from the schemas (or are missing, or extra)."""
    want = documents()
    have = {p.name for p in directory.glob("*.json")} if directory.is_dir() else set()
    out = sorted(have - set(want))
    for name, body in want.items():
        path = directory / name
        if not path.is_file() or path.read_text() != body:
            out.append(name)
    return out


def write(directory: Path = DOCS_DIR) -> list[str]:
    """Write every schema into ``directory``; the files written."""
    directory.mkdir(parents=True, exist_ok=True)
    want = documents()
    for old in set(stale(directory)) - set(want):
        (directory / old).unlink()
    for name, body in want.items():
        (directory / name).write_text(body)
    return list(want)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m twin.protocol.json_schema", description=(__doc__ or "").splitlines()[0]
    )
    ap.add_argument("directory", nargs="?", type=Path, default=DOCS_DIR)
    ap.add_argument("--check", action="store_true", help="only say whether it is up to date")
    args = ap.parse_args(argv)
    if args.check:
        old = stale(args.directory)
        for name in old:
            print(f"{args.directory / name}: out of date", file=sys.stderr)
        return 1 if old else 0
    written = write(args.directory)
    print(f"wrote {len(written)} schemas into {args.directory}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
