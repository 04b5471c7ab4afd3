"""The lockstep loop: world and agents in one thread, messages handed over as objects on the
schedule of the bus (:class:`~twin.world.node.WorldNode` and ``AgentNode``); no transport at all,
for campaigns. Same results as the runs over zenoh (:mod:`twin.launch.runner`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from robot_agent.agent import RobotAgent
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.world.world import World

Progress = Callable[[float, float], None]


def run_direct(config: RunConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Lockstep run with no transport: the schedule of :class:`WorldNode` and ``AgentNode``."""
    world = World(config)
    ids = list(range(1, config.robots + 1))
    agents = {r: RobotAgent(r, config) for r in ids}
    frames = world.reset()
    # each robot's view of the others' peer messages of the last peer tick: it changes only at
    # peer ticks, so it is built then, not every step (agents only read it)
    others: dict[int, dict[int, Any]] = {r: {} for r in ids}
    peers_expected: list[int] = []
    while not world.done:
        tick = world.tick
        acts = {}
        fresh = {}
        for r in ids:
            frame = frames[r]
            frame.peers_expected = peers_expected
            out = agents[r].step(frame, others[r])
            acts[r] = out.act
            if out.peer is not None:
                fresh[r] = out.peer
        if tick % P.PEER_EVERY == 0:
            others = {r: {j: p for j, p in fresh.items() if j != r} for r in ids}
            peers_expected = sorted(acts)
        else:
            peers_expected = []
        frames = world.step(acts)
        if progress is not None and world.tick % 100 == 0:
            progress(world.t, config.duration)
    result = world.results()
    result["rejected_messages"] = 0
    return result
