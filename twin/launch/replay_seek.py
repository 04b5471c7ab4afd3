"""What a subscriber had seen at an instant of a recording: the replay's seek.

A seek cannot publish the whole past again, and need not: the bus's state messages
(``WorldState``, each ``AgentState``, ``RunInfo``) each hold the whole of what their topic
says, so the newest of each before the instant is the state there; the event log is a list,
so the latest events before it (as many as a dashboard keeps) are its state; a liveliness
token is up at the instant if its last record before it says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from twin.launch.record_channels import LIVELINESS, PUT, wire_class
from twin.launch.recording import Recording
from twin.protocol import wire

#: The messages whose newest copy is their topic's state (one per robot for agents)
STATE_CLASSES = (wire.WorldState, wire.AgentState, wire.RunInfo)
#: How far back the state messages are looked for: the world and the agents send at 10 Hz, so
#: a second holds the newest of each; an agent silent for longer (lost, not yet joined) is not
#: part of the state at the instant
STATE_WINDOW_S = 2.0
#: Events sent again after a seek: the dashboard's log holds as many (dashboard.bus)
EVENTS_KEPT = 500


@dataclass
class Instant:
    """The recording as a subscriber had it at ``at_ns``: what to publish, in order, and the
    liveliness keys that are up there."""

    at_ns: int
    messages: list[tuple[Any, Any]] = field(default_factory=list)  # (channel, message)
    alive: set[str] = field(default_factory=set)  # topics (keys) of tokens up


def _kinds(rec: Recording) -> tuple[list[str], list[str], list[str], list[str]]:
    """The recording's topics: (states sent at 10 Hz, RunInfo, events, liveliness)."""
    frequent, run, events, tokens = set(), set(), set(), set()
    for c in rec.summary.channels.values():
        kind = c.metadata.get("kind")
        if kind == LIVELINESS:
            tokens.add(c.topic)
        elif kind == PUT:
            cls = wire_class(rec.root, c.topic)
            if cls is wire.RunInfo:
                run.add(c.topic)
            elif cls is wire.Event:
                events.add(c.topic)
            elif cls in STATE_CLASSES:
                frequent.add(c.topic)
    return sorted(frequent), sorted(run), sorted(events), sorted(tokens)


def instant(rec: Recording, at_ns: int) -> Instant:
    """What a subscriber of the whole bus had at ``at_ns`` (recording time, ns)."""
    frequent, run, events, tokens = _kinds(rec)
    out = Instant(at_ns)
    picked: list[tuple[Any, Any]] = []
    if run:  # (sent on change: its newest may be the run's first)
        picked += rec.latest(run, at_ns).values()
    if frequent:
        since = max(rec.start_ns, at_ns - int(STATE_WINDOW_S * 1e9))
        picked += rec.latest(frequent, at_ns, since).values()
    if events:
        recent = list(rec.messages(events, None, at_ns))[-EVENTS_KEPT:]
        picked += recent
    picked.sort(key=lambda cm: cm[1].log_time)
    out.messages = picked
    for channel, message in rec.latest(tokens, at_ns).values() if tokens else ():
        try:
            up = bool(json.loads(message.data)["alive"])
        except (ValueError, KeyError, TypeError):
            continue  # a bad record: the replay skips it too
        if up:
            out.alive.add(channel.topic)
    return out
