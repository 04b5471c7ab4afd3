"""The world node's lockstep wait (twin.world.node_lockstep) on a real in-memory zenoh session:
an agent lost less than LOST_HOLD_S ago keeps its robot's state in the world, whether or not it
had answered the tick it was lost in, so a starved agent whose lease ran out and that came back
leaves the results those of a clean run (found under load: an agent that answered and then lost
its lease before the others answered was made unresponsive at once, and its robot held still)."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from tests.helpers import act
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config
from twin.world.node import WorldNode
from twin.world.node_lockstep import LOST_HOLD_S


@pytest.fixture
def node(run_id):
    session = zenoh.open(in_memory_config())
    n = WorldNode(session, RunConfig(robots=2, run_id=run_id), agent_wait_s=0.1)
    n.world.reset()
    n._declare()
    with n._cond:
        n._live |= {1, 2}
        n._joined |= {1, 2}
    yield n
    n.stop()
    n.close()
    session.close()


def _start_tick(n: WorldNode, tick: int) -> None:
    with n._cond:
        n._waiting_tick = tick
        n._sent = frozenset({1, 2})
        n._frame_bytes = {1: b"", 2: b""}


def _answer(n: WorldNode, robot: int, tick: int) -> None:
    a = act(robot)
    a.tick = tick
    with n._cond:
        n._acts[robot] = a
        n._cond.notify_all()


def _lose(n: WorldNode, robot: int) -> None:
    with n._cond:
        n._live.discard(robot)
        n._lost_at[robot] = time.monotonic()
        n._cond.notify_all()


def _collect_in_thread(n: WorldNode, tick: int) -> tuple[threading.Thread, dict]:
    out: dict = {}
    t = threading.Thread(target=lambda: out.update(acts=n._collect(tick)), daemon=True)
    t.start()
    return t, out


def test_an_agent_lost_after_it_answered_keeps_its_robot_and_is_waited_for_next_tick(node):
    _start_tick(node, 0)
    _answer(node, 1, 0)
    _lose(node, 1)  # its lease ran out after its Act arrived, before robot 2 answered
    t, out = _collect_in_thread(node, 0)
    time.sleep(0.2)
    assert t.is_alive(), "the world went on without robot 2's Act"
    _answer(node, 2, 0)
    t.join(5.0)
    assert sorted(out["acts"]) == [1, 2]
    assert node._responsive[1] and node.world.responsive[0], "robot 1 made unresponsive"

    # the next tick: robot 1 is still lost (within the hold), so the world waits for it
    _start_tick(node, 1)
    _answer(node, 2, 1)
    t, out = _collect_in_thread(node, 1)
    time.sleep(0.3)
    assert t.is_alive(), "the world did not wait for robot 1, lost under LOST_HOLD_S ago"
    with node._cond:
        node._live.add(1)  # back: answers the frame (sent again) as a clean run would
    _answer(node, 1, 1)
    t.join(5.0)
    assert sorted(out["acts"]) == [1, 2]
    assert node._responsive[1] and node.world.responsive[0]


def test_an_agent_lost_longer_than_the_hold_is_gone_from_the_world(node, monkeypatch):
    import twin.world.node_lockstep as lockstep

    monkeypatch.setattr(lockstep, "LOST_HOLD_S", 0.3)
    _start_tick(node, 0)
    _answer(node, 1, 0)
    _lose(node, 1)
    t, out = _collect_in_thread(node, 0)
    _answer(node, 2, 0)
    t.join(5.0)
    _start_tick(node, 1)
    _answer(node, 2, 1)
    t0 = time.monotonic()
    node._collect(1)  # robot 1 never comes back: the hold runs out and the world goes on
    assert 0.2 < time.monotonic() - t0 < 0.3 + 2.0
    assert not node._responsive[1] and not node.world.responsive[0]
    assert LOST_HOLD_S == 5.0  # (the module's own value, restored after the test)
