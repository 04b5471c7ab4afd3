"""Traffic rules (robot_agent.traffic) and the controller applying them, case by case:
head-on in the corridor, the zone's mouth, a dead robot in a lane; and whole runs with no
deadlock (twin.stalls)."""

from __future__ import annotations

import pytest

from robot_agent.traffic import chain_gap_m, homeward_ahead, passing_y, rear_clear
from tests.test_controller import agent_at, forward, peer, run
from twin.config import RunConfig
from twin.runner import run_direct


class _Loc:
    def __init__(self, x, y):
        self.x, self.y = x, y


def test_head_on_in_the_corridor_the_outgoing_robot_reverses_out_of_the_way():
    xy = (1.2, 0.0)
    a = agent_at(xy)
    run(a, xy, 3)
    home = {2: peer(2, (1.5, 0.05), state="return")}
    out = run(a, xy, 20, tick0=3, others={2: (0.3, 0.05)}, peers=home)
    assert a.controller.hold == "yield"
    assert forward(out.act) < 0.0  # backing away
    # with a robot right behind it, it holds instead of reversing into it
    b = agent_at(xy)
    run(b, xy, 3)
    crowded = home | {3: peer(3, (1.0, 0.0))}
    out = run(b, xy, 20, tick0=3, others={2: (0.3, 0.05)}, peers=crowded)
    assert b.controller.hold == "yield" and forward(out.act) == 0.0


def test_a_robot_coming_home_in_the_other_lane_is_not_in_the_way():
    assert homeward_ahead(_Loc(1.2, -0.2), {2: peer(2, (1.5, 0.2), state="return")}) is None
    assert homeward_ahead(_Loc(1.2, -0.2), {2: peer(2, (1.5, -0.1), state="return")}) is not None
    assert homeward_ahead(_Loc(1.2, -0.2), {2: peer(2, (1.5, -0.1), state="to_face")}) is None


def test_the_zone_mouth_at_its_busiest_a_yielding_robot_goes_no_deeper_than_the_mouth():
    xy = (-0.11, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    a.controller.task = "to_face"
    a.controller._goal = 1  # already on its way out, in the mouth
    a.controller._wps = None
    home = {2: peer(2, (0.25, -0.1), state="return")}
    out = run(a, xy, 20, tick0=3, others={2: (0.33, 0.1)}, peers=home)
    assert forward(out.act) == 0.0  # at the mouth's limit: holds, does not back into the aisle


def test_a_dead_robot_in_a_lane_is_passed_at_the_corridors_edge():
    dead = {3: peer(3, (1.3, -0.2), state="dead")}
    assert passing_y(0.8, -0.2, 1.0, 0.275, dead) == 0.275
    assert passing_y(0.8, -0.2, 1.0, 0.275, {}) == -0.2
    # behind the robot, or beyond a metre ahead: no detour yet
    assert passing_y(1.5, -0.2, 1.0, 0.275, dead) == -0.2
    assert passing_y(0.2, -0.2, 1.0, 0.275, dead) == -0.2
    # one in the middle: round it on the roomier side; coming home, the same from the other end
    mid = {3: peer(3, (1.3, 0.02), state="dead")}
    assert passing_y(0.8, 0.0, 1.0, 0.275, mid) == -0.275
    assert passing_y(1.8, 0.2, -1.0, 0.275, mid) == -0.275


def test_an_outgoing_robot_steers_round_a_dead_robot_in_its_lane():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    dead = {3: peer(3, (1.3, -0.2), state="dead")}
    out = run(a, xy, 5, tick0=3, peers=dead)
    left, right = out.act.wheel_mps
    assert right > left  # turning towards +y, the free side


def test_the_chain_rule_is_judged_on_shared_positions_not_on_what_is_heard():
    # robot 2 at 1.5 m is localised and upstream: robot 1 at 3.3 m is 1.8 m from it, heard or not
    peers = {2: peer(2, (1.5, 0.0))}
    assert chain_gap_m(_Loc(3.3, 0.0), peers) == pytest.approx(1.8)
    lost = peer(2, (1.5, 0.0))
    lost.localised = False
    unlinked = {2: lost}
    assert chain_gap_m(_Loc(3.3, 0.0), unlinked) == pytest.approx(3.3)  # only the beacon
    assert rear_clear(_Loc(1.0, 0.0), {2: peer(2, (0.8, 0.05))}) is False
    assert rear_clear(_Loc(1.0, 0.0), {2: peer(2, (0.5, 0.05))}) is True


@pytest.mark.parametrize("config", [
    RunConfig(scenario="ideal", seed=3, duration=600.0),
    RunConfig(scenario="sensor", faulty=5, pfddr=False, seed=1, duration=900.0),
], ids=["ideal", "sensor5"])
def test_whole_runs_have_no_deadlock(config):
    result = run_direct(config)
    assert result["deadlocks"] == 0, result["deadlocked_s"]
    assert result["blocks_excavated"] > 0
