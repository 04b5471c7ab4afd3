"""PFDDR detection arrays, thresholds, handshake and recovery, fed with synthetic frames."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.detectors.pfddr import (
    ARRAY_NAMES,
    MOTOR_ARRAYS,
    DetectionArray,
    Pfddr,
    thresholds,
)
from tests.helpers import heard_peer as peer
from tests.helpers import sense_frame
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import SenseFrame

VMAX = P.V_MAX


def frame(tick: int = 0, **kw) -> SenseFrame:
    return sense_frame(tick, **kw)


def drive(pf: Pfddr, rng, steps: int, cmd, dc=(0.0, 0.0), load=0.0, tick0=0, stop=True) -> int:
    """Feed ``steps`` frames whose wheel draws follow the model for commands ``cmd``.

    Returns the number of steps after which a flag first appeared (or -1).
    """
    for k in range(steps):
        power = [
            equations.wheel_power(abs(cmd[0]) / VMAX, load, dc[0], float(rng.standard_normal())),
            equations.wheel_power(abs(cmd[1]) / VMAX, load, dc[1], float(rng.standard_normal())),
            P.SENSING_POWER,
            0.0,
        ]
        pf.observe(frame(tick0 + k, power=power, payload=load), cmd)
        if pf.flags and stop:
            return k + 1
    return -1


def dig(pf: Pfddr, rng, steps: int, dc: float = 0.0, stop=True) -> int:
    for k in range(steps):
        pe = equations.excavation_power(dc, float(rng.standard_normal()))
        pf.observe(frame(k, power=[0.0, 0.0, P.SENSING_POWER, pe], excavating=True), (0.0, 0.0))
        if pf.flags and stop:
            return k + 1
    return -1


def test_thresholds_are_the_model_draw_at_threshold_dc():
    th = thresholds(RunConfig())
    p = equations.power_multiplier(P.THRESHOLD_DC)
    assert set(th) == set(ARRAY_NAMES)
    assert th["sensor"] == 0.0
    assert th["excavation"] == pytest.approx(P.EXCAVATION_POWER * p)
    for name in MOTOR_ARRAYS:
        assert th[name] == pytest.approx(P.WHEEL_POWER * p)
    assert thresholds(RunConfig(threshold_dc=0.3))["excavation"] > th["excavation"]


def test_detection_array_keeps_the_last_50_and_their_median():
    a = DetectionArray("x", 0.5)
    assert a.median() is None and not a.fault()
    for v in range(100):
        a.record(float(v))
    assert len(a) == P.ARRAY_LENGTH
    assert a.median() == pytest.approx(74.5)  # median of 50..99
    assert a.fault()
    a.clear()
    assert len(a) == 0 and a.median() is None


def test_ideal_power_never_flags():
    """Thousands of steps of every kind of motion and digging at dc = 0, with the model's noise."""
    rng = np.random.default_rng(1)
    pf = Pfddr(1, RunConfig())
    cmds = [(VMAX, VMAX), (0.5 * VMAX, 0.7 * VMAX), (0.0, 0.6 * VMAX), (-0.5 * VMAX, 0.5 * VMAX)]
    for rep in range(20):
        for cmd in cmds:
            for load in (0.0, 1.0, 0.3, 0.7):
                assert drive(pf, rng, 60, cmd, load=load, tick0=rep) == -1
        assert dig(pf, rng, 200) == -1
    assert all(len(pf.arrays[n]) == P.ARRAY_LENGTH for n in ARRAY_NAMES if n != "sensor")
    assert pf.flags == []


def test_categories_one_or_both_wheels_empty_or_loaded():
    rng = np.random.default_rng(2)
    pf = Pfddr(1, RunConfig())
    drive(pf, rng, 10, (0.0, VMAX))
    drive(pf, rng, 20, (VMAX, VMAX), load=1.0)
    drive(pf, rng, 30, (0.01 * VMAX, VMAX), load=0.6)  # left below the in-use share: one wheel
    drive(pf, rng, 10, (0.0, 0.0))  # idle: nothing recorded
    fill = pf.fill()
    assert fill["motor_single_empty"] == 1
    assert fill["motor_both_loaded"] == 2
    assert fill["motor_single_loaded"] == 3
    assert fill["motor_both_empty"] == 0
    # normalised to full command and no load: the ideal value is WHEEL_POWER
    assert pf.medians()["motor_both_loaded"] == pytest.approx(P.WHEEL_POWER, rel=0.1)


def test_category_change_restarts_the_average():
    rng = np.random.default_rng(3)
    pf = Pfddr(1, RunConfig())
    for _ in range(10):  # alternating every 5 steps: never 10 consecutive steps of one kind
        drive(pf, rng, 5, (VMAX, VMAX))
        drive(pf, rng, 5, (0.0, VMAX))
    assert sum(pf.fill().values()) == 0


def test_wheels_at_dc_025_flag_motor_within_50_records():
    rng = np.random.default_rng(4)
    pf = Pfddr(1, RunConfig())
    assert drive(pf, rng, 50 * P.RECORD_EVERY, (VMAX, VMAX)) == -1  # a full array of ideal states
    steps = drive(pf, rng, 100 * P.RECORD_EVERY, (VMAX, VMAX), dc=(0.25, 0.25))
    assert steps > 0, "motor degradation at dc 0.25 was not detected"
    assert steps <= 50 * P.RECORD_EVERY
    assert pf.flags == ["motor"]


def test_one_degraded_wheel_shows_in_the_one_wheel_arrays():
    """Both wheels' arrays record the mean draw of the wheels in use (unbiased); a wheel that
    degrades alone is caught when it turns the robot by itself (a pivot)."""
    rng = np.random.default_rng(5)
    pf = Pfddr(1, RunConfig())
    assert drive(pf, rng, 100 * P.RECORD_EVERY, (VMAX, VMAX), dc=(0.25, 0.0)) == -1
    steps = drive(pf, rng, 100 * P.RECORD_EVERY, (VMAX, 0.0), dc=(0.25, 0.0))
    assert 0 < steps <= 50 * P.RECORD_EVERY
    assert pf.flags == ["motor"]


def test_the_both_wheels_state_is_unbiased():
    """The larger of two noisy wheel draws sat ~0.56 sigma above the model; the mean does not."""
    rng = np.random.default_rng(6)
    pf = Pfddr(1, RunConfig())
    pf.enabled = False
    drive(pf, rng, 50 * P.RECORD_EVERY, (VMAX, VMAX))
    states = list(pf.arrays["motor_both_empty"].states)
    mean = sum(states) / len(states)
    assert abs(mean - P.WHEEL_POWER) < 3e-5  # one state's noise is ~5e-5; 50 of them: ~7e-6


def test_single_wheel_pivots_detect_too():
    rng = np.random.default_rng(5)
    pf = Pfddr(1, RunConfig())
    assert drive(pf, rng, 50 * P.RECORD_EVERY, (0.6 * VMAX, 0.0), load=1.0) == -1
    steps = drive(pf, rng, 100 * P.RECORD_EVERY, (0.6 * VMAX, 0.0), dc=(0.2, 0.0), load=1.0)
    assert 0 < steps <= 50 * P.RECORD_EVERY


def test_excavation_power_at_dc_02_flags_excavation():
    rng = np.random.default_rng(6)
    pf = Pfddr(1, RunConfig())
    assert dig(pf, rng, 50 * P.RECORD_EVERY) == -1
    steps = dig(pf, rng, 100 * P.RECORD_EVERY, dc=0.2)
    assert 0 < steps <= 50 * P.RECORD_EVERY
    assert pf.flags == ["excavation"]


def test_power_just_below_threshold_dc_does_not_flag():
    rng = np.random.default_rng(7)
    pf = Pfddr(1, RunConfig())
    assert drive(pf, rng, 3000, (VMAX, VMAX), dc=(0.1, 0.1)) == -1
    assert dig(pf, rng, 3000, dc=0.1) == -1


#: one handshake per peer tick, the sensing array of model version 9 and before
PEER_TICK = RunConfig(handshake_states="peer_tick")


def test_handshake_unconfirmed_neighbour_within_2m_flags_sensor():
    pf = Pfddr(1, PEER_TICK)
    peers = {2: peer(2, heard=[3]), 3: peer(3, heard=[1, 2])}
    rb = [[0, 1.0, 0.0], [2, 1.5, 0.3], [3, 0.8, -0.2]]
    pf.handshake(frame(10, rb=rb), peers)
    assert list(pf.arrays["sensor"].states) == [1.0]
    assert pf.flags == ["sensor"]


def test_handshake_confirmed_or_far_neighbours_never_flag():
    pf = Pfddr(1, PEER_TICK)
    peers = {2: peer(2, heard=[1]), 3: peer(3, heard=[])}
    for k in range(200):
        # 2 confirms; 3 does not, but is beyond 2 m; 4 has no peer message; 0 is the beacon
        rb = [[0, 1.0, 0.0], [2, 1.9, 0.3], [3, 2.2, 0.1], [4, 0.5, 0.0]]
        pf.handshake(frame(10 * k, rb=rb), peers)
    assert len(pf.arrays["sensor"]) == P.ARRAY_LENGTH
    assert pf.arrays["sensor"].median() == 0.0
    assert pf.flags == []
    pf.handshake(frame(0, rb=[[0, 1.0, 0.0], [3, 2.2, 0.0]]), peers)  # nobody within 2 m
    assert len(pf.arrays["sensor"]) == P.ARRAY_LENGTH and list(pf.arrays["sensor"].states)[-1] == 0


def test_handshake_needs_a_majority_of_failures():
    pf = Pfddr(1, PEER_TICK)
    good, bad = {2: peer(2, heard=[1])}, {2: peer(2, heard=[])}
    rb = [[2, 1.0, 0.0]]
    for k in range(50):
        pf.handshake(frame(10 * k, rb=rb), good)
    for k in range(24):
        pf.handshake(frame(10 * k, rb=rb), bad)
    assert pf.flags == []
    pf.handshake(frame(0, rb=rb), bad)  # 25 of 50: the median is 0.5 > 0
    assert pf.flags == ["sensor"]


# --- averaged handshake states (RunConfig.handshake_states = "averaged") ------------------------

AVERAGED = RunConfig(handshake_states="averaged")  # the default since model version 10


def test_averaged_a_state_is_the_mean_of_ten_handshakes():
    """One failed handshake in ten steps is a state of 0.1, above the sensing array's 0: a
    neighbour that fails to confirm now and then counts where one peer tick's check can miss."""
    pf = Pfddr(1, AVERAGED)
    good, bad = {2: peer(2, heard=[1])}, {2: peer(2, heard=[])}
    rb = [[2, 1.0, 0.0]]
    for k in range(9):
        pf.handshake(frame(k, rb=rb), good)
    assert len(pf.arrays["sensor"]) == 0  # nine steps are no state yet
    pf.handshake(frame(9, rb=rb), bad)
    assert list(pf.arrays["sensor"].states) == [pytest.approx(0.1)]
    assert pf.flags == ["sensor"]  # the median of one state 0.1 > 0
    pf.handshake(frame(10, rb=rb), good)
    assert len(pf.arrays["sensor"]) == 1


def test_averaged_a_step_with_no_neighbour_near_begins_a_state_afresh():
    pf = Pfddr(1, AVERAGED)
    bad = {2: peer(2, heard=[])}
    for k in range(9):
        pf.handshake(frame(k, rb=[[2, 1.0, 0.0]]), bad)
    pf.handshake(frame(9, rb=[[2, 2.3, 0.0]]), bad)  # beyond 2 m: no handshake this step
    for k in range(10, 19):
        pf.handshake(frame(k, rb=[[2, 1.0, 0.0]]), bad)
    assert len(pf.arrays["sensor"]) == 0  # 9 + 9 steps, neither run ten long
    pf.handshake(frame(19, rb=[[2, 1.0, 0.0]]), bad)
    assert list(pf.arrays["sensor"].states) == [1.0]


def test_averaged_a_service_begins_a_state_afresh_and_peer_tick_is_one_per_peer_tick():
    pf = Pfddr(1, AVERAGED)
    bad = {2: peer(2, heard=[], tick=0)}
    for k in range(5):
        pf.handshake(frame(k, rb=[[2, 1.0, 0.0]]), bad)
    pf.serviced(["sensor"], tick=5)
    fresh = {2: peer(2, heard=[], tick=10)}  # sent after the service: it counts
    for k in range(10, 19):
        pf.handshake(frame(k, rb=[[2, 1.0, 0.0]]), fresh)
    assert len(pf.arrays["sensor"]) == 0  # the 5 steps before the service did not carry over
    pf.handshake(frame(19, rb=[[2, 1.0, 0.0]]), fresh)
    assert list(pf.arrays["sensor"].states) == [1.0]
    one = Pfddr(1, PEER_TICK)
    one.handshake(frame(10, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[])})
    assert RunConfig().handshake_states == "averaged"  # the default since model version 10
    assert not one.averaged_handshakes and list(one.arrays["sensor"].states) == [1.0]


def test_serviced_clears_flags_and_arrays():
    rng = np.random.default_rng(8)
    pf = Pfddr(1, PEER_TICK)
    drive(pf, rng, 100, (VMAX, VMAX), dc=(0.5, 0.5), stop=False)
    dig(pf, rng, 100, dc=0.6, stop=False)
    pf.handshake(frame(0, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[])})
    assert pf.flags == ["sensor", "motor", "excavation"]
    pf.serviced(["motor"], tick=500)
    assert pf.flags == ["sensor", "excavation"]
    assert all(len(pf.arrays[n]) == 0 for n in MOTOR_ARRAYS)
    assert len(pf.arrays["excavation"]) > 0
    pf.serviced(["sensor", "excavation"], tick=500)
    assert pf.flags == [] and sum(pf.fill().values()) == 0
    # heard lists sent before the sensor service describe the old emitter: ignored
    pf.handshake(frame(510, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[], tick=490)})
    assert pf.flags == [] and len(pf.arrays["sensor"]) == 0
    pf.handshake(frame(520, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[1], tick=510)})
    assert list(pf.arrays["sensor"].states) == [0.0]


def test_pfddr_off_records_but_never_flags():
    rng = np.random.default_rng(9)
    pf = Pfddr(1, RunConfig(pfddr=False, handshake_states="peer_tick"))
    drive(pf, rng, 2000, (VMAX, VMAX), dc=(0.8, 0.8), stop=False)
    dig(pf, rng, 2000, dc=0.8, stop=False)
    for k in range(60):
        pf.handshake(frame(10 * k, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[])})
    assert pf.flags == []
    assert pf.fill()["motor_both_empty"] == P.ARRAY_LENGTH
    assert pf.medians()["sensor"] == 1.0
    assert pf.medians()["excavation"] > pf.thresholds["excavation"]


def test_dead_peers_are_not_asked():
    pf = Pfddr(1, PEER_TICK)
    pf.handshake(frame(0, rb=[[2, 1.0, 0.0]]), {2: peer(2, heard=[], state="dead")})
    assert len(pf.arrays["sensor"]) == 0


def test_an_agent_with_averaged_handshake_states_handshakes_every_step():
    """Wired through the agent: ten steps beside a neighbour that does not hear this robot make
    one state (``peer_tick``: one per peer tick); other detectors keep their own handshakes."""
    from tests.helpers import agent_at, run_at

    deaf = {2: peer(2, heard=[])}
    a = agent_at((0.6, 0.0), config=AVERAGED)
    run_at(a, (0.6, 0.0), 10, peers=deaf, others={2: (1.2, 0.0)})
    assert list(a.pfddr.arrays["sensor"].states) == [1.0]
    b = agent_at((0.6, 0.0), config=PEER_TICK)
    run_at(b, (0.6, 0.0), 10, peers=deaf, others={2: (1.2, 0.0)})
    assert list(b.pfddr.arrays["sensor"].states) == [1.0]  # tick 0's, a peer tick
    run_at(b, (0.6, 0.0), 10, tick0=10, peers=deaf, others={2: (1.2, 0.0)})
    assert len(b.pfddr.arrays["sensor"]) == 2
    c = agent_at((0.6, 0.0), config=RunConfig(handshake_states="averaged", detector="trend"))
    run_at(c, (0.6, 0.0), 10, peers=deaf, others={2: (1.2, 0.0)})  # its own handshake: no error
