"""The agent's process shell over a real (in-memory) zenoh session: what it keeps of the bus."""

from __future__ import annotations

import threading
import time

import zenoh

from robot_agent.host import stop_agents
from robot_agent.node import PEER_TICKS_KEPT, AgentNode
from tests.helpers import sense_frame
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config, subscriber_callback
from twin.protocol.wire import Act, Keys, Peer, decode
from twin.world.node import WorldNode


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


def _peer(robot: int, tick: int) -> Peer:
    return Peer(tick, robot, 0.4, 0.0, 0.0, True, 1, [], "to_face", [], 1.0)


def test_an_inline_agent_steps_in_the_callback_only_once_the_step_has_all_it_needs(run_id):
    """Inline (one in-memory session): a frame is stepped inside its own delivery when nothing
    is missing; a frame whose peer messages are not all in goes to the agent's thread, which
    steps it once they come, and the answers are the same Acts either way, in tick order."""
    config = RunConfig(robots=2, run_id=run_id)
    keys = Keys(run_id)
    with zenoh.open(in_memory_config()) as session:
        acts: list[Act] = []
        on_act = subscriber_callback(lambda s: acts.append(decode(Act, s.payload.to_bytes())), True)
        session.declare_subscriber(keys.act(1), on_act)
        node = AgentNode(session, 1, config, inline=True)
        thread = threading.Thread(target=node.run, daemon=True)
        thread.start()
        try:
            sense = session.declare_publisher(keys.sense(1))
            peer2 = session.declare_publisher(keys.peer(2))
            deadline = time.monotonic() + 10.0
            while not node._entities:
                assert time.monotonic() < deadline
                time.sleep(0.01)
            for tick in range(0, 11):  # ticks 0-10: no peer messages expected
                sense.put(sense_frame(tick).to_msgpack())
            assert node.steps_inline == 11  # each answered within its put
            assert [a.tick for a in acts] == list(range(11))
            # tick 11 expects robot 2's message of peer tick 10, not sent yet: the thread waits
            sense.put(sense_frame(11, peers_expected=[1, 2]).to_msgpack())
            time.sleep(0.2)
            assert node.steps_inline == 11 and len(acts) == 11
            peer2.put(_peer(2, 10).to_msgpack())
            while len(acts) < 12:
                assert time.monotonic() < deadline, "the thread never stepped tick 11"
                time.sleep(0.01)
            assert node.steps_inline == 11 and acts[-1].tick == 11
            # and once the thread is idle again, the next frame is stepped inline once more
            sense.put(sense_frame(12).to_msgpack())
            assert node.steps_inline == 12 and acts[-1].tick == 12
        finally:
            node.close()
            thread.join(5.0)


def test_in_process_lockstep_steps_every_agent_inline_and_equals_direct(run_id):
    """``run_in_process``'s wiring: on one in-memory session every lockstep step is taken in
    the frame's delivery (no thread hand-over), with the direct loop's results bit for bit."""
    config = RunConfig(scenario="combined", seed=7, duration=2.0, run_id=run_id)
    with zenoh.open(in_memory_config()) as session:
        world = WorldNode(session, config, inline=True)
        agents = [AgentNode(session, r, config, inline=True) for r in range(1, config.robots + 1)]
        threads = [threading.Thread(target=a.run, daemon=True) for a in agents]
        try:
            for t in threads:
                t.start()
            result = world.run()
        finally:
            world.close()
            stop_agents(agents, threads)
    assert [a.steps_inline for a in agents] == [200] * config.robots
    assert dumps_result(result) == dumps_result(run_direct(config))


def test_a_peer_message_is_sent_again_only_while_it_is_still_the_newest(run_id):
    """The agent's thread, idle, sends its last peer message again (a lossy link may have lost
    it), but an inline step in a frame's delivery may meanwhile have published a newer one: a
    copy sent after it would take the channel back in time (a recording once held robot 1's
    peer message of tick 40 after that of tick 50)."""
    config = RunConfig(robots=1, run_id=run_id)
    keys = Keys(run_id)
    with zenoh.open(in_memory_config()) as session:
        ticks: list[int] = []
        on_peer = subscriber_callback(
            lambda s: ticks.append(decode(Peer, s.payload.to_bytes()).tick), True
        )
        session.declare_subscriber(keys.peer(1), on_peer)
        node = AgentNode(session, 1, config, inline=True)
        node._declare()
        try:
            sense = session.declare_publisher(keys.sense(1))
            sense.put(sense_frame(0).to_msgpack())
            read_before = node._last_peer  # what the idle thread read, before the next step
            for tick in range(1, 11):
                sense.put(sense_frame(tick).to_msgpack())
            assert node.steps_inline == 11 and ticks == [0, 10]
            node._resend_peer(read_before)
            assert ticks == [0, 10]  # stale: not sent
            with node._step_lock:  # a step in progress will publish its own
                node._resend_peer(node._last_peer)
            assert ticks == [0, 10]
            node._resend_peer(node._last_peer)
            assert ticks == [0, 10, 10]
        finally:
            node.close()
