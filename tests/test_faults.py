"""Process faults: a killed agent is noticed at once, a frozen one within the lease; the lockstep
world goes on without them, and a thawed agent rejoins."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import pytest
import zenoh

from twin.config import RunConfig
from twin.runner import spawn_agents, stop_processes
from twin.transport import free_tcp_endpoint, zenoh_config
from twin.wire import Event, Keys, decode
from twin.world_node import WorldNode


@contextlib.contextmanager
def live_run(config: RunConfig, start_tick: int):
    """World here, agents as processes; yields once the run reaches ``start_tick``.

    Yields ``(procs, events, finish, node)``: ``events[(kind, robot)]`` is the monotonic time
    the world first announced it; ``finish()`` waits for the run's end and returns its results
    (or None).
    """
    endpoint = free_tcp_endpoint()
    procs = spawn_agents(config, endpoint)
    events: dict[tuple[str, int], float] = {}
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(session, config)

            def on_event(sample):
                ev = decode(Event, sample.payload.to_bytes())
                events.setdefault((ev.kind, ev.robot), time.monotonic())

            sub = session.declare_subscriber(Keys(config.run_id).world_events, on_event)
            box: dict = {}
            t = threading.Thread(target=lambda: box.update(result=node.run()), daemon=True)
            t.start()

            def finish():
                t.join(timeout=120)
                return box.get("result")

            try:
                while node.world.tick < start_tick:
                    time.sleep(0.01)
                yield procs, events, finish, node
            finally:
                node.close()
                sub.undeclare()
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(procs)


@pytest.mark.slow
def test_sigkilled_agent_is_marked_lost_and_the_run_goes_on(run_id):
    config = RunConfig(scenario="ideal", duration=60.0, seed=2, run_id=run_id)
    with live_run(config, start_tick=500) as (procs, events, finish, _):
        killed_at = time.monotonic()
        os.kill(procs[2].pid, signal.SIGKILL)  # robot 3
        result = finish()
    assert result is not None, "the world stalled after an agent was killed"
    detect_ms = 1000 * (events[("agent_lost", 3)] - killed_at)
    print(f"killed agent noticed after {detect_ms:.0f} ms")
    assert detect_ms < 100  # the link closes with the process: no need to wait for the lease
    assert result["ticks"] == 6000
    others = [r for r in result["robots"] if r["id"] != 3]
    assert sum(r["blocks"] for r in others) > 0  # the others carried on


@pytest.mark.slow
def test_frozen_agent_is_lost_within_the_lease_and_rejoins(run_id):
    """SIGSTOP: lost within the 1 s lease, the world goes on; SIGCONT: it rejoins and acts."""
    config = RunConfig(scenario="ideal", duration=30.0, seed=2, run_id=run_id)
    with live_run(config, start_tick=300) as (procs, events, finish, node):
        os.kill(procs[1].pid, signal.SIGSTOP)  # robot 2
        stopped_at = time.monotonic()
        while ("agent_lost", 2) not in events and time.monotonic() - stopped_at < 10:
            time.sleep(0.01)
        time.sleep(0.5)
        tick_when_lost = node.world.tick
        os.kill(procs[1].pid, signal.SIGCONT)
        result = finish()
    lost_ms = 1000 * (events[("agent_lost", 2)] - stopped_at)
    print(f"frozen agent lost after {lost_ms:.0f} ms")
    assert lost_ms < 2500  # lease 1 s, plus the keep-alive period and scheduling
    assert ("agent_rejoined", 2) in events
    assert result is not None and result["ticks"] == 3000
    assert tick_when_lost > 310  # the world went on while the agent was frozen
