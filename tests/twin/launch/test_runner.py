"""The agent processes the launcher starts for a realtime run run below the world's priority
(the world is the clock: ``twin.launch.runner.AGENT_NICENESS``); a lockstep run's at its own."""

from __future__ import annotations

import os
import sys

import pytest

from twin.launch import runner
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint


def _niceness(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[16])  # field 19: nice


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_realtime_agent_processes_run_below_the_worlds_priority(run_id, clock):
    config = RunConfig(robots=3, duration=1.0, clock=clock, run_id=run_id)
    # nobody listens on the endpoint: the agents only have to exist to be looked at
    procs = runner.spawn_agents(config, free_tcp_endpoint(), per_process=2)
    try:
        assert len(procs) == 2  # robots 1-2 in one process, 3 in another
        mine = _niceness(os.getpid())
        want = min(19, mine + runner.AGENT_NICENESS) if clock == "realtime" else mine
        assert [_niceness(p.pid) for p in procs] == [want, want]
    finally:
        runner.stop_processes(procs)
    assert all(p.returncode is not None for p in procs)
