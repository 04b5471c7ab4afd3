"""The agent processes the launcher starts run at its priority, or ``niceness`` below it when
asked (``twin.launch.runner.AGENT_NICENESS``: a large realtime swarm on few cores)."""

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
@pytest.mark.parametrize("niceness", [0, runner.AGENT_NICENESS])
def test_agent_processes_run_at_the_launchers_priority_or_below_it_when_asked(run_id, niceness):
    config = RunConfig(robots=3, duration=1.0, clock="realtime", run_id=run_id)
    # nobody listens on the endpoint: the agents only have to exist to be looked at
    procs = runner.spawn_agents(config, free_tcp_endpoint(), per_process=2, niceness=niceness)
    try:
        assert len(procs) == 2  # robots 1-2 in one process, 3 in another
        mine = _niceness(os.getpid())
        want = min(19, mine + niceness)
        assert [_niceness(p.pid) for p in procs] == [want, want]
    finally:
        runner.stop_processes(procs)
    assert all(p.returncode is not None for p in procs)
