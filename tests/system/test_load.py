"""On a busy machine (issue 12): ``tests.helpers.cpu_load`` runs 8 CPU hogs beside the test,
at its own priority, for the test's length (a load average of about 10 on this 2-core machine,
where the issue saw 20-50 with the suite running beside a campaign)."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

import twin.launch.runner as runner
from tests.helpers import cpu_load
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig

pytestmark = pytest.mark.slow
#: how many hogs (SWARM_TWIN_TEST_HOGS=24 for the issue's load average of 20-50)
HOGS = int(os.environ.get("SWARM_TWIN_TEST_HOGS", "8"))


def test_a_lockstep_run_under_load_equals_a_clean_run(run_id):
    config = RunConfig(scenario="combined", seed=7, duration=3.0, run_id=run_id)
    with cpu_load(HOGS):
        loaded = runner.run_multiprocess(config)
    assert dumps_result(loaded) == dumps_result(run_direct(config))


def test_realtime_agents_under_load_rejoin_and_nobody_sends_an_invalid_message(
    run_id, monkeypatch, caplog, capfd
):
    """Agents starved of CPU (and one frozen past its lease, 2.5 s) are marked lost and rejoin
    once they catch up; no message our processes send is rejected, by the world (its
    ``rejected_messages``) or by an agent (its log)."""
    config = RunConfig(
        scenario="combined", seed=7, duration=14.0, clock="realtime", speed=1.0, run_id=run_id
    )
    procs: list = []
    spawn = runner.spawn_agents

    def spawn_and_keep(*args, **kw):
        procs.extend(spawn(*args, **kw))
        return procs

    nodes: list = []

    class Node(runner.WorldNode):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            nodes.append(self)

    monkeypatch.setattr(runner, "spawn_agents", spawn_and_keep)
    monkeypatch.setattr(runner, "WorldNode", Node)
    out: dict = {}
    with caplog.at_level("INFO", logger="twin.world"), cpu_load(HOGS):
        run = threading.Thread(target=lambda: out.update(runner.run_multiprocess(config)))
        run.start()
        while run.is_alive() and not (nodes and nodes[0].status == "running"):
            time.sleep(0.1)
        assert not nodes[0].never_joined()  # every agent joined, late or not
        time.sleep(3.0)
        os.kill(procs[1].pid, signal.SIGSTOP)  # robot 2's agent, frozen past its 1 s lease
        time.sleep(2.5)
        os.kill(procs[1].pid, signal.SIGCONT)
        run.join(timeout=240)
    assert not run.is_alive() and out["sim_time_s"] == pytest.approx(14.0)
    events = [r.getMessage() for r in caplog.records if " agent " in r.getMessage()]
    lost = {m.split()[1] for m in events if m.endswith("agent lost")}
    assert "2" in lost, events
    for robot in lost:  # the last word of each lost agent is that it came back
        last = [m for m in events if m.startswith(f"robot {robot} agent")][-1]
        assert last.endswith("rejoined"), events
    assert out["rejected_messages"] == 0
    err = capfd.readouterr().err
    assert "dropped invalid message" not in err, err
    print(f"\nunder load: agents lost {sorted(lost)}, all rejoined; {len(events)} events")
