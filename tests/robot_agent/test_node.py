"""The agent's process shell over a real (in-memory) zenoh session: what it keeps of the bus."""

from __future__ import annotations

import time

import zenoh

from robot_agent.node import PEER_TICKS_KEPT, AgentNode
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config
from twin.protocol.wire import Keys, Peer


def test_a_realtime_agent_keeps_a_bounded_number_of_peer_ticks(run_id):
    """Issue 12's soak found each realtime agent growing by about 20 kB per simulated second:
    every peer message was filed by tick, and only lockstep's snapshots pruned the file."""
    config = RunConfig(clock="realtime", run_id=run_id)
    keys = Keys(run_id)
    with zenoh.open(in_memory_config()) as session:
        node = AgentNode(session, 1, config)
        node._declare()
        try:
            pub = session.declare_publisher(keys.peer(2))
            n = 10 * PEER_TICKS_KEPT
            for tick in range(0, n):
                pub.put(
                    Peer(
                        tick=tick,
                        robot=2,
                        x=0.1,
                        y=0.0,
                        heading_rad=0.0,
                        localised=True,
                        hops=1,
                        heard=[1],
                        state="to_face",
                        flags=[],
                        battery=1.0,
                    ).to_msgpack()
                )
            deadline = time.monotonic() + 10.0
            while node._latest_peers.get(2) is None or node._latest_peers[2].tick < n - 1:
                assert time.monotonic() < deadline, "the peer messages never arrived"
                time.sleep(0.01)
            assert len(node._peers) <= PEER_TICKS_KEPT
            assert max(node._peers) == n - 1  # the newest are the ones kept
        finally:
            node.close()
