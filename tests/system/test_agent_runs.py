"""Whole lockstep runs of the detectors and the traffic rules (moved from the unit files of
robot_agent: they run the world and five agents for minutes of simulated time).

The unit tests of the same parts, on scripted frames, stay in tests/robot_agent/.
"""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.agent import RobotAgent
from robot_agent.controller import EXCAVATE, RECHARGE
from robot_agent.diagnostics import CHECK_STEPS
from twin.experiments.lockstep import run_direct
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.world.world import World

# --- periodic self-diagnosis (robot_agent.diagnostics) ----------------------------------------


def _tool_use(config: RunConfig) -> dict[str, int]:
    """Lockstep run (run_direct's schedule) counting the steps each state commanded the tool."""
    world = World(config)
    ids = list(range(1, config.robots + 1))
    agents = {r: RobotAgent(r, config) for r in ids}
    frames = world.reset()
    last: dict = {}
    expected: list[int] = []
    uses: dict[str, int] = {}
    while not world.done:
        acts, fresh = {}, {}
        for r in ids:
            frames[r].peers_expected = expected
            out = agents[r].step(frames[r], {j: p for j, p in last.items() if j != r})
            acts[r] = out.act
            if out.peer is not None:
                fresh[r] = out.peer
            if out.act.excavate:
                uses[out.act.state] = uses.get(out.act.state, 0) + 1
        if world.tick % P.PEER_EVERY == 0:
            last, expected = fresh, sorted(acts)
        else:
            expected = []
        frames = world.step(acts)
    return uses


def test_tool_runs_at_the_slot_only_with_periodic_diagnostics():
    kw = dict(scenario="ideal", robots=2, duration=120.0, seed=3)
    off = _tool_use(RunConfig(**kw))
    on = _tool_use(RunConfig(diagnostics="periodic", **kw))
    assert set(off) <= {EXCAVATE}
    assert on.get(RECHARGE, 0) >= CHECK_STEPS  # at least one full check per robot pair
    assert set(on) <= {EXCAVATE, RECHARGE}


# Whether the checks catch excavation faults earlier is a measurement over many runs, not a
# test: docs/results/beyond.md, section 2, from the detectors campaign (its target stated
# there, met or not). A two-seed strict xfail of it cost 71 s of every suite run.


def test_ideal_run_with_checks_raises_nothing():
    ideal = run_direct(RunConfig(scenario="ideal", diagnostics="periodic", duration=200.0, seed=7))
    assert ideal["detections"] == []
    assert ideal["blocks_excavated"] > 0


# --- the trend predictor (robot_agent.detectors.trend) --------------------------------------


def _mean_dc(result, subsystem):
    dcs = [d["dc"] for d in result["detections"] if d["subsystem"] == subsystem]
    return (sum(dcs) / len(dcs) if dcs else None), len(dcs)


def test_real_run_trend_detects_motor_faults_earlier_than_median():
    base = dict(scenario="motor", faulty=2, seed=3, duration=300.0)
    trend = run_direct(RunConfig(detector="trend", **base))
    median = run_direct(RunConfig(detector="median", **base))
    t_dc, t_n = _mean_dc(trend, "motor")
    m_dc, m_n = _mean_dc(median, "motor")
    assert t_n >= 2 and m_n >= 1, (trend["detections"], median["detections"])
    assert t_dc < m_dc, (t_dc, m_dc)
    assert not any(d["false_alarm"] for d in trend["detections"])
    assert trend["robots_depleted"] == 0


def test_real_ideal_run_raises_no_flag():
    result = run_direct(RunConfig(scenario="ideal", detector="trend", seed=4, duration=150.0))
    assert result["detections"] == []
    assert result["blocks_excavated"] > 0


def test_real_runs_are_deterministic():
    cfg = RunConfig(scenario="combined", detector="trend", seed=11, duration=50.0)
    a, b = run_direct(cfg), run_direct(cfg)
    assert a == b


# --- the reactive baseline (robot_agent.detectors.reactive) ---------------------------------


def _first(result, subsystem):
    """dc at the first detection of ``subsystem`` by each robot."""
    out = {}
    for d in result["detections"]:
        if d["subsystem"] == subsystem and d["robot"] not in out:
            out[d["robot"]] = d["dc"]
    return out


def test_motor_run_reactive_flags_late_and_median_early():
    kw = dict(scenario="motor", faulty=2, fault_rate=0.5, duration=240.0, seed=11)
    reactive = run_direct(RunConfig(detector="reactive", **kw))
    median = run_direct(RunConfig(detector="median", **kw))
    r_dc, m_dc = _first(reactive, "motor"), _first(median, "motor")
    assert r_dc and m_dc
    assert set(r_dc) <= {1, 2} and set(m_dc) <= {1, 2}  # only the faulty robots
    assert min(r_dc.values()) > 0.35  # the wheels must be visibly slow first
    assert np.mean(list(r_dc.values())) > np.mean(list(m_dc.values())) + 0.15
    assert not any(d["false_alarm"] for d in reactive["detections"])


def test_ideal_run_reactive_raises_nothing():
    r = run_direct(RunConfig(detector="reactive", scenario="ideal", duration=200.0, seed=5))
    assert r["detections"] == []
    assert r["blocks_excavated"] > 0


# --- traffic (robot_agent.traffic) -----------------------------------------------------------


@pytest.mark.parametrize(
    "config",
    [
        RunConfig(scenario="ideal", seed=3, duration=600.0),
        RunConfig(scenario="sensor", faulty=5, pfddr=False, seed=1, duration=900.0),
    ],
    ids=["ideal", "sensor5"],
)
def test_whole_runs_have_no_deadlock(config):
    result = run_direct(config)
    assert result["deadlocks"] == 0, result["deadlocked_s"]
    assert result["blocks_excavated"] > 0


def test_the_swarm_goes_on_with_a_tunnel_found_dug():
    """``tunnel_dug_m``: the robots drive through the dug tunnel to its face (here 1 m beyond
    the excavation zone's start, 2.5 m from the beacon) and dig on from there."""
    r = run_direct(RunConfig(scenario="ideal", seed=2, duration=150.0, tunnel_dug_m=1.0))
    assert r["blocks_excavated"] >= 2, r["blocks_excavated"]
    assert r["tunnel_max_depth_m"] >= 0.2 and r["deadlocks"] == 0


def test_in_a_long_tunnel_a_chain_of_staying_links_holds():
    """A face 7.5 m from the beacon: with the paper's chain rule a robot that came out to one
    digging there loses its fix once that one heads home; counting only robots that stay as
    links (``chain_links = "staying"``), the relay chain never breaks."""
    base = dict(scenario="ideal", duration=300.0, seed=1, tunnel_dug_m=6.0, soil_length_m=8.0)
    paper = run_direct(RunConfig(**base))
    staying = run_direct(RunConfig(chain_links="staying", **base))
    assert paper["comm_chain_breaks"] > 0 and paper["localisation_losses"] > 0
    assert staying["comm_chain_breaks"] == 0 and staying["localisation_losses"] == 0
    assert staying["blocks_excavated"] >= 1 and staying["deadlocks"] == 0
