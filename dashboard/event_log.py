"""The event log panel: the newest events, filtered by robot, kind and a search text, with an
agent's liveliness flaps folded into one line and a count (a flapping link must not push the
faults out of the panel)."""

from __future__ import annotations

from collections.abc import Iterable

from twin.protocol.wire import Event

FLAPS = ("agent_lost", "agent_rejoined")
ALL = "all"


def event_log(
    events: Iterable[Event],
    count: int,
    robot: int | None = None,
    kind: str | None = None,
    text: str = "",
) -> str:
    """The ``count`` newest matching events, newest first, as markdown list items."""
    needle = text.strip().lower()
    lines: list[str] = []
    flaps: dict[int, list] = {}  # robot -> [its line's index, how many flaps]
    for ev in reversed(list(events)):
        if robot is not None and ev.robot != robot or kind is not None and ev.kind != kind:
            continue
        who = f"R{ev.robot} " if ev.robot else ""
        if needle and needle not in f"{who}{ev.kind} {ev.detail}".lower():
            continue
        if ev.kind in FLAPS:
            if ev.robot in flaps:
                flaps[ev.robot][1] += 1
                continue
            flaps[ev.robot] = [len(lines), 1]
        if len(lines) >= count:
            continue  # (older flaps of a robot shown above still count)
        lines.append(f"- `{ev.t:7.1f}` {who}**{ev.kind}** {ev.detail}")
    for i, n in flaps.values():
        if n > 1 and i < len(lines):
            lines[i] += f" (lost and back ×{n // 2 + n % 2})"
    return "\n".join(lines) or "no events yet"


def robot_choice(value: str) -> int | None:
    """The robot a filter dropdown names (``R3``), or None for all."""
    return int(value[1:]) if value.startswith("R") and value[1:].isdigit() else None


def kind_choice(value: str) -> str | None:
    return None if value == ALL else value


def robot_options(n: int) -> tuple[str, ...]:
    return (ALL, *(f"R{r}" for r in range(1, n + 1)))


KIND_OPTIONS = (ALL, *Event.KINDS)
