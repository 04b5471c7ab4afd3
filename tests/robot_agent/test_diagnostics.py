"""Periodic self-diagnosis: the check's schedule and its recording.

Whole runs: tests/system/test_agent_runs.py."""

from __future__ import annotations

import numpy as np

from robot_agent.detectors.pfddr import EXCAVATION_ARRAY, Pfddr
from robot_agent.diagnostics import CHECK_STEPS, PERIOD_STEPS, ToolCheck
from tests.helpers import sense_frame as frame
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig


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
