"""Messages as msgspec Structs typed by their own schemas: one definition, decoded in C.

A message class is written once, with its fields and its ``SCHEMA`` of
``twin.protocol.wire_fields`` validators (each carrying the JSON Schema of what it accepts).
:func:`typed_by_schema` rebuilds the class as a msgspec ``Struct`` whose field types are the
schema's bounds (``Annotated[float, Meta(ge=0.0, le=1.0)]``, ``Literal`` choices, list lengths),
so that msgspec checks a payload while it decodes it, six to seven times faster than unpacking it
and walking the validators (``python -m bench.wire``).

msgspec's verdict is not the last word. What it accepts the validators accept too, with the
same values; anything it refuses (including an unknown field, or a payload whose first entry
is not the schema version) goes to the validators, which decide and word the error:
:class:`~twin.protocol.wire_fields.WireError` names the message and field, as it always did. A
schema with a validator that has no exact msgspec form (a record that lets unknown keys
through, an untyped field) keeps its plain field types and is always decoded by the
validators: its ``WIRE_EXACT`` is False.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, TypeVar

import msgspec

from twin.protocol.wire_fields import describe

T = TypeVar("T")


class _NoExactForm(Exception):
    """A validator whose rule msgspec cannot state exactly."""


# built at run time from the schemas: to a type checker, any type
_Annotated: Any = Annotated
_Literal: Any = Literal
_list: Any = list
_dict: Any = dict
_tuple: Any = tuple


def type_of(schema: dict[str, Any]) -> Any:
    """The msgspec type of exactly the values a validator with this JSON Schema accepts."""
    kind = schema.get("type")
    if kind == "integer":
        return _Annotated[int, msgspec.Meta(ge=schema["minimum"], le=schema["maximum"])]
    if kind == "number":  # (msgspec's bounds refuse NaN, and it makes floats of integers)
        return _Annotated[float, msgspec.Meta(ge=schema["minimum"], le=schema["maximum"])]
    if kind == "boolean":
        return bool
    if kind == "string":
        if "enum" in schema:
            if any(len(c) > schema["maxLength"] for c in schema["enum"]):
                raise _NoExactForm("a choice longer than its string's limit")  # (refused)
            return _Literal[tuple(schema["enum"])]
        return _Annotated[str, msgspec.Meta(max_length=schema["maxLength"])]
    if kind == "array" and "prefixItems" in schema:
        return _tuple[tuple(type_of(s) for s in schema["prefixItems"])]
    if kind == "array":
        bounds = msgspec.Meta(min_length=schema.get("minItems", 0), max_length=schema["maxItems"])
        return _Annotated[_list[type_of(schema["items"])], bounds]
    if kind == "object" and "additionalProperties" in schema and "properties" not in schema:
        key = _Annotated[str, msgspec.Meta(max_length=schema["propertyNames"]["maxLength"])]
        bounds = msgspec.Meta(max_length=schema["maxProperties"])
        return _Annotated[_dict[key, type_of(schema["additionalProperties"])], bounds]
    options = schema.get("anyOf") or []
    if set(schema) == {"anyOf"} and len(options) == 2 and {"type": "null"} in options:
        return type_of(next(s for s in options if s != {"type": "null"})) | None
    raise _NoExactForm(f"no msgspec form for {schema}")


def retyped(cls: type[T], types: dict[str, Any], **config: Any) -> type[T]:
    """``cls`` (a msgspec Struct) rebuilt with the field types ``types``: the same name, fields,
    order, defaults, methods (``__post_init__`` too) and class constants; ``config`` is the
    new Struct's options, beyond what it inherits from ``cls``'s bases."""
    specs: list[tuple[Any, ...]] = []
    for f in msgspec.structs.fields(cls):  # type: ignore[arg-type]
        if f.default is not msgspec.NODEFAULT:
            specs.append((f.name, types[f.name], f.default))
        elif f.default_factory is not msgspec.NODEFAULT:
            specs.append((f.name, types[f.name], msgspec.field(default_factory=f.default_factory)))
        else:
            specs.append((f.name, types[f.name]))

    def kept(k: str) -> bool:  # methods and constants, not the Struct's own machinery
        return k not in types and (k == "__post_init__" or not k.startswith("__"))

    namespace = {k: v for k, v in vars(cls).items() if kept(k)}
    namespace["__doc__"] = cls.__doc__
    return msgspec.defstruct(cls.__name__, specs, bases=cls.__bases__, module=cls.__module__,
                             namespace=namespace, **config)  # type: ignore[return-value]  # fmt: skip


def typed_by_schema(cls: type[T]) -> type[T]:
    """``cls`` (a Struct subclass of ``Message``) again, its fields typed by its ``SCHEMA``."""
    types: dict[str, Any] = {}
    exact = True
    for f in msgspec.structs.fields(cls):  # type: ignore[arg-type]
        try:
            types[f.name] = type_of(describe(cls.SCHEMA[f.name]))  # type: ignore[attr-defined]
        except _NoExactForm:
            types[f.name], exact = f.type, False
    new = retyped(cls, types)
    new.WIRE_EXACT = exact  # type: ignore[attr-defined]
    return new
