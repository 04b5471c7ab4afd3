"""A strict checker of values against the JSON Schemas ``twin.protocol.json_schema`` writes (and
the few keywords Foxglove's schemas use), for the tests: the project has no jsonschema package.

Strict: a map key that its schema neither lists nor allows (``additionalProperties``) is a
violation too, so a field the world sends that the schema does not describe is found.
"""

from __future__ import annotations

from typing import Any

_TYPES = {
    "integer": lambda v: type(v) is int,
    "number": lambda v: type(v) in (int, float),
    "boolean": lambda v: type(v) is bool,
    "string": lambda v: type(v) is str,
    "array": lambda v: type(v) is list,
    "object": lambda v: type(v) is dict,
    "null": lambda v: v is None,
}


def _type_ok(v: Any, t: str | list[str]) -> bool:
    return any(_TYPES[x](v) for x in ([t] if isinstance(t, str) else t))


def _bounds(v: Any, s: dict, path: str) -> list[str]:
    out = []
    if "minimum" in s and v < s["minimum"] or "maximum" in s and v > s["maximum"]:
        out.append(f"{path}: {v!r} outside [{s.get('minimum')}, {s.get('maximum')}]")
    if "const" in s and (v != s["const"] or type(v) is not type(s["const"])):
        out.append(f"{path}: {v!r} is not {s['const']!r}")
    if "enum" in s and v not in s["enum"]:
        out.append(f"{path}: {v!r} not one of {s['enum']}")
    if isinstance(v, str) and len(v) > s.get("maxLength", len(v)):
        out.append(f"{path}: longer than {s['maxLength']}")
    return out


def _array(v: list, s: dict, path: str) -> list[str]:
    out = []
    if not s.get("minItems", 0) <= len(v) <= s.get("maxItems", len(v)):
        out.append(f"{path}: {len(v)} items, not in [{s.get('minItems')}, {s.get('maxItems')}]")
    prefix = s.get("prefixItems", [])
    for i, x in enumerate(v):
        out += violations(x, prefix[i] if i < len(prefix) else s.get("items", {}), f"{path}[{i}]")
    return out


def _object(v: dict, s: dict, path: str) -> list[str]:
    out = [f"{path}.{k}: missing" for k in s.get("required", ()) if k not in v]
    props, extra = s.get("properties", {}), s.get("additionalProperties")
    if len(v) > s.get("maxProperties", len(v)):
        out.append(f"{path}: more than {s['maxProperties']} keys")
    for k, x in v.items():
        if k in props:
            out += violations(x, props[k], f"{path}.{k}")
        elif isinstance(extra, dict):
            out += violations(x, extra, f"{path}.{k}")
        else:
            out.append(f"{path}.{k}: not in the schema")
    return out


def violations(v: Any, s: dict, path: str = "$") -> list[str]:
    """Every way ``v`` breaks schema ``s``; empty if it satisfies it."""
    for key in ("anyOf", "oneOf"):
        if key in s:
            if any(not violations(v, alt, path) for alt in s[key]):
                return []
            return [f"{path}: {v!r} matches none of {key}"]
    if "type" in s and not _type_ok(v, s["type"]):
        return [f"{path}: {v!r} is not {s['type']}"]
    out = _bounds(v, s, path)
    if type(v) is list:
        out += _array(v, s, path)
    elif type(v) is dict:
        out += _object(v, s, path)
    return out
