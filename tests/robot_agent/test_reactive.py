"""Reactive FDDR: synthetic frames for each failure signal.

Whole runs: tests/system/test_agent_runs.py."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.detectors.factory import make_detector
from robot_agent.detectors.reactive import (
    DIG_ARRAY,
    LOST,
    LOST_STEPS,
    SPEED_ARRAY,
    ReactiveFddr,
)
from tests.helpers import heard_peer as peer
from tests.helpers import sense_frame as frame
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig

VMAX = P.V_MAX


def _drive(rf: ReactiveFddr, rng, steps: int, cmd, dc: float, load: float) -> int:
    """Frames whose delivered wheel speeds follow the model; steps until a flag, or -1."""
    for k in range(steps):
        got = [
            c * equations.wheel_speed_factor(dc, load, float(rng.standard_normal())) for c in cmd
        ]
        rf.observe(frame(k, wheel_mps=got, payload=load), cmd)
        if rf.flags:
            return k + 1
    return -1


def _dig(rf: ReactiveFddr, rng, steps: int, dc: float) -> int:
    payload = 0.0
    for k in range(steps):
        rate = equations.excavation_rate(dc, float(rng.standard_normal()))
        payload = min(1.0, payload + rate * P.DT)
        rf.observe(frame(k, payload=payload, excavating=True), (0.0, 0.0))
        if rf.flags:
            return k + 1
        if payload >= 1.0:
            payload = 0.0
            rf.observe(frame(k, payload=0.0), (0.0, 0.0))  # deposited
    return -1


def test_make_detector_picks_reactive():
    rf = make_detector(1, RunConfig(detector="reactive"))
    assert isinstance(rf, ReactiveFddr)
    assert all(isinstance(v, float) for v in rf.thresholds.values())


@pytest.mark.parametrize("load", [0.0, 1.0])
def test_motor_power_rise_alone_is_not_a_failure(load):
    """dc 0.3 doubles the draw (PFDDR flags it) but the wheels still deliver: no flag."""
    rf = ReactiveFddr(1, RunConfig())
    assert _drive(rf, np.random.default_rng(1), 2000, (VMAX, VMAX), 0.3, load) == -1
    assert rf.medians()[SPEED_ARRAY] < 0.15  # loaded: D = s(2) = 0.88


def test_motor_flags_once_a_loaded_robot_is_slowed():
    rf = ReactiveFddr(1, RunConfig())
    # loaded at dc 0.6: D = s(-1) = 0.27, a shortfall of 0.73
    k = _drive(rf, np.random.default_rng(2), 2000, (0.5 * VMAX, VMAX), 0.6, 1.0)
    assert 0 < k <= 26 * P.RECORD_EVERY  # the median of the states turns after 26 of them
    assert rf.flags == ["motor"]


def test_idle_wheels_record_nothing():
    rf = ReactiveFddr(1, RunConfig())
    for k in range(500):
        rf.observe(frame(k, wheel_mps=[0.0, 0.0]), (0.001, -0.001))
    assert rf.fill()[SPEED_ARRAY] == 0


def test_excavation_flags_only_when_digging_is_slow():
    ok = ReactiveFddr(1, RunConfig())
    assert _dig(ok, np.random.default_rng(3), 3000, 0.3) == -1  # D_E 0.88: still digging
    slow = ReactiveFddr(1, RunConfig())
    assert _dig(slow, np.random.default_rng(3), 3000, 0.6) > 0  # D_E 0.27
    assert slow.flags == ["excavation"]
    assert slow.medians()[DIG_ARRAY] > 0.5


class _Loc:
    def __init__(self, localised: bool):
        self.localised = localised


def test_localisation_lost_for_lost_s_flags_sensor_and_service_clears():
    rf = ReactiveFddr(1, RunConfig())
    for _ in range(LOST_STEPS - 1):
        rf.after_localisation(_Loc(False))
    rf.after_localisation(_Loc(True))  # a fix in between: the run restarts
    for _ in range(LOST_STEPS - 1):
        rf.after_localisation(_Loc(False))
    assert rf.flags == []
    assert rf.medians()[LOST] == pytest.approx((LOST_STEPS - 1) * P.DT)
    rf.after_localisation(_Loc(False))
    assert rf.flags == ["sensor"]
    rf.serviced(["sensor"], tick=100)
    assert rf.flags == [] and rf.fill()[LOST] == 0


def test_unheard_by_a_close_neighbour_flags_sensor_far_ones_do_not():
    rf = ReactiveFddr(1, RunConfig())
    for k in range(100):  # a neighbour 1.5 m away does not hear me: a weak emitter, no failure
        rf.handshake(frame(k * 10, rb=[[2, 1.5, 0.0]]), {2: peer(2, [])})
    assert rf.flags == []
    for k in range(100):
        rf.handshake(frame(k * 10, rb=[[2, 0.8, 0.0]]), {2: peer(2, [])})
    assert rf.flags == ["sensor"]


def test_pfddr_off_records_but_never_flags():
    rf = ReactiveFddr(1, RunConfig(pfddr=False))
    _drive(rf, np.random.default_rng(4), 1000, (VMAX, VMAX), 0.8, 1.0)
    for _ in range(LOST_STEPS + 10):
        rf.after_localisation(_Loc(False))
    assert rf.flags == [] and rf.fill()[SPEED_ARRAY] > 0
