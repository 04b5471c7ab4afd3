"""The trend predictor (detector = trend): its estimates on synthetic frames.

Whole runs: tests/system/test_agent_runs.py."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.detectors.trend import (
    MIN_DC,
    Channel,
    SensorLikelihood,
    TrendPfddr,
    dc_of_multiplier,
)
from tests.helpers import sense_frame
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Peer, SenseFrame

VMAX = P.V_MAX


def frame(tick: int, **kw) -> SenseFrame:
    return sense_frame(tick, **kw)


def drive(tp: TrendPfddr, rng, ticks: range, dc_of_t, cmd=(VMAX, VMAX), load=0.0, **kw) -> None:
    """Frames whose wheel draws follow the model, with both wheels at ``dc_of_t(t)``."""
    for k in ticks:
        dc = dc_of_t(k * P.DT)
        power = [
            equations.wheel_power(abs(cmd[0]) / VMAX, load, dc, float(rng.standard_normal())),
            equations.wheel_power(abs(cmd[1]) / VMAX, load, dc, float(rng.standard_normal())),
            P.SENSING_POWER,
            0.0,
        ]
        tp.observe(frame(k, power=power, payload=load, **kw), cmd)


def test_dc_of_multiplier_inverts_the_model_and_clips_noise():
    for dc in (0.0, 0.05, 0.139, 0.3, 0.8):
        assert dc_of_multiplier(equations.power_multiplier(dc)) == pytest.approx(dc, abs=1e-9)
    assert dc_of_multiplier(0.9) == 0.0  # noise below the ideal draw
    assert dc_of_multiplier(2.5) > 3.0  # saturated draw: a very large dc, not an error


def test_known_multiplier_ramp_gives_dc_and_slope():
    """Wheel draws of a dc ramp of 1e-3 per second: the estimate follows dc, the slope 1e-3."""
    tp = TrendPfddr(1, RunConfig(pfddr=False))
    rng = np.random.default_rng(1)
    rate = 1e-3
    drive(tp, rng, range(0, 12000, 1), lambda t: rate * t, cmd=(VMAX, 0.6 * VMAX), load=0.5)
    dc, slope = tp.estimate("motor")
    assert dc == pytest.approx(0.12, abs=0.01)
    assert slope == pytest.approx(rate, rel=0.15)
    assert tp.flags == []  # pfddr off: record, never flag


def test_channel_slope_is_anchored_and_bounded():
    ch = Channel(recent=5, t0=100.0, max_slope=2e-3)
    for k in range(200):
        t = 100.0 + 0.5 * k
        ch.record(t, 5e-4 * (t - 100.0))
    assert ch.slope() == pytest.approx(5e-4, rel=0.05)
    assert ch.estimate() == pytest.approx(5e-4 * 99.5, abs=2e-3)
    fast = Channel(recent=5, max_slope=2e-3)
    fast.record(1.0, 0.05)
    assert fast.slope() == 2e-3  # a dc step soon after the anchor is not a runaway rate


def test_noise_at_dc_zero_never_flags():
    """Ideal draws (all four categories, digging, confirmed handshakes): estimates stay near 0
    and nothing is flagged, even at natural visits."""
    tp = TrendPfddr(1, RunConfig())
    rng = np.random.default_rng(7)
    tick = 0
    for rep in range(6):
        for cmd, load in (((VMAX, VMAX), 0.0), ((VMAX, 0.0), 0.0), ((VMAX, VMAX), 1.0),
                          ((0.0, 0.3 * VMAX), 1.0)):  # fmt: skip
            drive(tp, rng, range(tick, tick + 500), lambda t: 0.0, cmd=cmd, load=load)
            tick += 500
        for k in range(tick, tick + 500):  # a dig, ending with a full load: a natural visit
            pe = equations.excavation_power(0.0, float(rng.standard_normal()))
            load = min(1.0, (k - tick + 1) / 499)
            tp.observe(frame(k, power=[0, 0, P.SENSING_POWER, pe], excavating=True, payload=load),
                       (0.0, 0.0))  # fmt: skip
        tick += 500
        for k in range(tick, tick + 500, P.PEER_EVERY):
            rb = [[2, 1.0 + rng.uniform(0.0, 1.4), 0.0], [3, 0.8, 0.5]]
            peers = {j: Peer(k - P.PEER_EVERY, j, 1.0, 0, 0, True, 1, [1], "to_face", [], 1.0)
                     for j in (2, 3)}  # fmt: skip
            tp.handshake(frame(k, rb=rb), peers)
        tick += 500
        assert tp.flags == [], rep
    for s in P.SUBSYSTEMS:
        dc, _ = tp.estimate(s)
        assert dc is not None and dc < 0.02, (s, dc)
    assert max(tp.estimate(s)[0] for s in P.SUBSYSTEMS) < MIN_DC


@pytest.mark.parametrize("dc_s", [0.15, 0.25, 0.4])
def test_sensor_estimate_from_censored_handshakes(dc_s):
    """Neighbours at random distances confirm iff they are within this robot's emitter range:
    the likelihood recovers dc_s (within the grid and the 10 % range noise)."""
    rng = np.random.default_rng(3)
    d = equations.sensing_range(dc_s)
    ll = SensorLikelihood()
    for k in range(300):
        obs = []
        for _ in range(2):
            true = rng.uniform(0.6, 2.5)
            obs.append((true * (1.0 + P.RB_RANGE_ERROR * rng.standard_normal()), true < d))
        ll.add(0.1 * k, obs)
    assert ll.estimate() == pytest.approx(dc_s, abs=0.05)


def test_visit_schedules_what_the_next_visit_would_see_too_late():
    """Motor dc 0.1 rising 1e-3/s: no flag while the robot tunnels, a flag at the natural visit
    (the load becomes full), since the next visit would find it past PLAN_DC."""
    tp = TrendPfddr(1, RunConfig())
    rng = np.random.default_rng(5)
    drive(tp, rng, range(0, 10000), lambda t: 1e-3 * t, cmd=(VMAX, VMAX), load=0.3)
    assert tp.flags == []
    tp.observe(frame(10000, payload=1.0), (0.0, 0.0))
    assert tp.flags == ["motor"]
    tp.serviced(["motor"], 10500)
    assert tp.flags == []
    dc, slope = tp.estimate("motor")  # dc 0 again; the rate learnt in that cycle is kept
    assert dc == pytest.approx(0.0, abs=1e-9)
    assert slope == pytest.approx(1e-3, rel=0.15)


def test_tool_check_draws_feed_the_excavation_estimate():
    """Periodic self-diagnosis runs the tool without soil: its draws count like a dig's."""
    tp = TrendPfddr(1, RunConfig(pfddr=False))
    rng = np.random.default_rng(2)
    for k in range(300):
        pe = equations.excavation_power(0.2, float(rng.standard_normal()))
        tp.tool_check(frame(k, power=[0.0, 0.0, P.SENSING_POWER, pe]))
    dc, _ = tp.estimate("excavation")
    assert dc == pytest.approx(0.2, abs=0.03)
