"""Synthetic sensor frames for the agent's unit tests: a robot that senses nothing unless told."""

from __future__ import annotations

from twin.protocol import params as P
from twin.protocol.wire import SenseFrame


def sense_frame(tick: int = 0, **fields) -> SenseFrame:
    """Robot 1's frame at ``tick``: alive, idle, full battery, no contact, nobody heard;
    ``fields`` override any of it."""
    d = dict(
        tick=tick,
        t=tick * P.DT,
        robot=1,
        alive=True,
        proximity_m=[1.0] * 7,
        heading_rad=0.0,
        wheel_mps=[0.0, 0.0],
        battery=1.0,
        payload=0.0,
        tool_contact=False,
        excavating=False,
        power=[0.0, 0.0, P.SENSING_POWER, 0.0],
        rb=[],
        charging=False,
        maintenance=[],
        serviced=[],
        waiting_operator=False,
        recall=False,
        peers_expected=[],
    )
    d.update(fields)
    return SenseFrame(**d)
