"""Process faults: a killed agent is noticed at once and the lockstep world goes on without it."""

from __future__ import annotations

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


@pytest.mark.slow
def test_sigkilled_agent_is_marked_lost_and_the_run_goes_on(run_id):
    config = RunConfig(scenario="ideal", duration=60.0, seed=2, run_id=run_id)
    endpoint = free_tcp_endpoint()
    procs = spawn_agents(config, endpoint)
    lost_at: dict[int, float] = {}
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(session, config)

            def on_event(sample):
                ev = decode(Event, sample.payload.to_bytes())
                if ev.kind == "agent_lost":
                    lost_at.setdefault(ev.robot, time.monotonic())

            sub = session.declare_subscriber(Keys(run_id).world_events, on_event)
            box: dict = {}
            t = threading.Thread(target=lambda: box.update(result=node.run()), daemon=True)
            t.start()
            while node.world.tick < 500:  # 5 simulated seconds into the run
                time.sleep(0.01)
            victim = procs[2]  # robot 3
            killed_at = time.monotonic()
            os.kill(victim.pid, signal.SIGKILL)
            t.join(timeout=120)
            node.close()
            sub.undeclare()
        assert "result" in box, "the world stalled after an agent was killed"
        assert 3 in lost_at
        detect_ms = 1000 * (lost_at[3] - killed_at)
        print(f"killed agent noticed after {detect_ms:.0f} ms")
        assert detect_ms < 100  # the link closes with the process: no need to wait for the lease
        result = box["result"]
        assert result["ticks"] == 6000
        others = [r for r in result["robots"] if r["id"] != 3]
        assert sum(r["blocks"] for r in others) > 0  # the others carried on
    finally:
        stop_processes(procs)



@pytest.mark.slow
def test_frozen_agent_is_lost_within_the_lease_and_rejoins(run_id):
    """SIGSTOP: lost within the 1 s lease, the world goes on; SIGCONT: it rejoins and acts."""
    config = RunConfig(scenario="ideal", duration=30.0, seed=2, run_id=run_id)
    endpoint = free_tcp_endpoint()
    procs = spawn_agents(config, endpoint)
    seen: dict[str, float] = {}
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(session, config)

            def on_event(sample):
                ev = decode(Event, sample.payload.to_bytes())
                if ev.robot == 2 and ev.kind in ("agent_lost", "agent_rejoined"):
                    seen.setdefault(ev.kind, time.monotonic())

            sub = session.declare_subscriber(Keys(run_id).world_events, on_event)
            box: dict = {}
            t = threading.Thread(target=lambda: box.update(result=node.run()), daemon=True)
            t.start()
            while node.world.tick < 300:
                time.sleep(0.01)
            os.kill(procs[1].pid, signal.SIGSTOP)
            stopped_at = time.monotonic()
            while "agent_lost" not in seen and time.monotonic() - stopped_at < 10:
                time.sleep(0.01)
            time.sleep(0.5)
            tick_when_lost = node.world.tick
            os.kill(procs[1].pid, signal.SIGCONT)
            t.join(timeout=120)
            node.close()
            sub.undeclare()
        lost_ms = 1000 * (seen["agent_lost"] - stopped_at)
        print(f"frozen agent lost after {lost_ms:.0f} ms")
        assert lost_ms < 2500  # lease 1 s, plus the keep-alive period and scheduling
        assert "agent_rejoined" in seen
        assert "result" in box and box["result"]["ticks"] == 3000
        assert tick_when_lost > 310  # the world went on while the agent was frozen
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(procs)
