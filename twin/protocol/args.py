"""argparse types checked by the contract's own rules (a run's config fields, robot ids)."""

from __future__ import annotations

import argparse
from typing import Any

from twin.protocol.config import _RULES, ConfigError, _check, allowed
from twin.protocol.wire import MAX_ROBOT_ID


def typed(name: str):
    """argparse type for config field ``name``: validates with the config's own rule."""
    kind, _ = _RULES[name]

    def parse(text: str) -> Any:
        try:
            value: Any = int(text) if kind == "int" else float(text) if kind == "float" else text
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {kind} in {allowed(name)}, got {text!r}"
            ) from None
        try:
            _check(name, value)
        except ConfigError as e:
            raise argparse.ArgumentTypeError(str(e).split(": ", 1)[1]) from None
        return value

    parse.__name__ = kind
    return parse


def robot_id(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f"must be an integer in [1, {MAX_ROBOT_ID}], got {text!r}")
    return int(text)


def robot_ids(text: str) -> list[int]:
    """Robot ids as ``1-10,12``: ranges and single ids, comma-separated (sorted, no repeats)."""
    why = f"must be robot ids in [1, {MAX_ROBOT_ID}] like 1-10,12, got {text!r}"
    ids: set[int] = set()
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise argparse.ArgumentTypeError(why)
        a, b = int(lo), int(hi) if sep else int(lo)
        if not 1 <= a <= b <= MAX_ROBOT_ID:
            raise argparse.ArgumentTypeError(why)
        ids.update(range(a, b + 1))
    return sorted(ids)
