"""Periodic self-diagnosis: the check's schedule, its recording, and real lockstep runs."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.agent import RobotAgent
from robot_agent.controller import EXCAVATE, RECHARGE
from robot_agent.detectors.pfddr import EXCAVATION_ARRAY, Pfddr
from robot_agent.diagnostics import CHECK_STEPS, PERIOD_STEPS, ToolCheck
from tests.helpers import sense_frame as frame
from twin.experiments.lockstep import run_direct
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.world.world import World


def test_check_runs_check_steps_then_waits_a_period():
    c = ToolCheck()
    assert c.due(0)
    digs = [c.dig(t) for t in range(PERIOD_STEPS + CHECK_STEPS)]
    assert digs[:CHECK_STEPS] == [True] * CHECK_STEPS
    assert not any(digs[CHECK_STEPS:PERIOD_STEPS])
    assert all(digs[PERIOD_STEPS:])  # the next check, a period after the first began


def test_a_check_cut_by_maintenance_runs_again():
    c = ToolCheck()
    c.dig(0)
    c.abort()
    assert not c.running and c.due(1) and c.dig(1)
    done = ToolCheck()
    for t in range(CHECK_STEPS):
        done.dig(t)
    done.abort()  # a completed check: the period is kept
    assert not done.due(CHECK_STEPS)


def _check(pf: Pfddr, rng, steps: int, dc: float) -> None:
    for k in range(steps):
        pe = equations.excavation_power(dc, float(rng.standard_normal()))
        pf.tool_check(frame(k, power=[0.0, 0.0, P.SENSING_POWER, pe]))


def test_check_draws_go_into_the_excavation_array():
    pf = Pfddr(1, RunConfig(diagnostics="periodic"))
    rng = np.random.default_rng(1)
    _check(pf, rng, 500, 0.0)
    assert len(pf.arrays[EXCAVATION_ARRAY]) == 50 and pf.flags == []
    _check(pf, rng, CHECK_STEPS, 0.3)  # one check of a degraded tool turns the median
    assert pf.flags == ["excavation"]


def test_a_draw_the_world_did_not_make_is_skipped():
    pf = Pfddr(1, RunConfig())
    for k in range(100):
        pf.tool_check(frame(k, power=[0.0, 0.0, P.SENSING_POWER, 0.0]))
    assert len(pf.arrays[EXCAVATION_ARRAY]) == 0


def _tool_use(config: RunConfig) -> dict[str, int]:
    """Lockstep run (run_direct's schedule) counting the steps each state commanded the tool."""
    world = World(config)
    ids = list(range(1, config.robots + 1))
    agents = {r: RobotAgent(r, config) for r in ids}
    frames = world.reset(config.seed)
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


def _excavation_dcs(config: RunConfig) -> list[float]:
    return [d["dc"] for d in run_direct(config)["detections"] if d["subsystem"] == "excavation"]


@pytest.mark.xfail(strict=True, reason="issue 11's calibrated model (MODEL_VERSION 2): at "
                   "fault_rate 0.3 the checks every 120 s no longer raise the share caught "
                   "before dc 0.3 (pooled seeds 7, 8: 4 of 33 against 4 of 29); to re-measure "
                   "and re-tune")
def test_checks_catch_more_excavation_faults_before_dc_03():
    on, off = [], []
    for seed in (7, 8):  # pooled: a share over ~15 detections a run swings by a detection or two
        kw = dict(scenario="excavation", faulty=5, fault_rate=0.3, duration=600.0, seed=seed)
        off += _excavation_dcs(RunConfig(**kw))
        on += _excavation_dcs(RunConfig(diagnostics="periodic", **kw))
    assert len(on) >= len(off) >= 20
    # the share caught before dc 0.3, not the count: the checks also catch more in all
    assert sum(dc <= 0.3 for dc in on) / len(on) > sum(dc <= 0.3 for dc in off) / len(off)


def test_ideal_run_with_checks_raises_nothing():
    ideal = run_direct(RunConfig(scenario="ideal", diagnostics="periodic", duration=200.0, seed=7))
    assert ideal["detections"] == []
    assert ideal["blocks_excavated"] > 0
