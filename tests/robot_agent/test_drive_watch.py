"""A robot whose wheels no longer move it (robot_agent.drive_watch): it says so, the others pass
it as an obstacle, and the world counts its standstill apart from traffic deadlocks."""

from __future__ import annotations

import pytest

from robot_agent.drive_watch import MIN_ACTIVE, DriveWatch
from robot_agent.traffic import passage_wait, passing_y
from tests.helpers import agent_at
from tests.helpers import frame_at as frame
from tests.helpers import peer_at as peer
from tests.helpers import stand as _stand
from twin.protocol.config import RunConfig
from twin.world.degradation import MOTOR_LEFT, MOTOR_RIGHT
from twin.world.world import World

V = 0.1


def _feed(w: DriveWatch, steps: int, cmd, got) -> bool:
    for _ in range(steps):
        w.observe(cmd, got)
    return w.immobile


def test_a_wheel_delivering_a_small_share_of_its_command_makes_the_robot_immobile():
    w = DriveWatch()
    assert not _feed(w, 1000, (V, V), (V, V))  # healthy wheels
    w = DriveWatch()
    assert not _feed(w, MIN_ACTIVE - 1, (V, V), (0.0, V))  # too soon for a verdict
    assert _feed(w, 1, (V, V), (0.0, V))  # one dead wheel: it spins, it goes nowhere
    assert _feed(w, 50, (V, V), (0.4 * V, V))  # no flicker back in the hysteresis band
    assert not _feed(w, 300, (V, V), (0.9 * V, V))  # moving again
    w = DriveWatch()
    assert _feed(w, 400, (-V, -V), (-0.05 * V, -0.05 * V))  # reversing counts by its sign


def test_steps_without_a_command_say_nothing_and_maintenance_resets_the_watch():
    w = DriveWatch()
    _feed(w, 400, (V, V), (0.0, 0.0))
    assert w.immobile
    assert _feed(w, 1000, (0.0, 0.0), (0.0, 0.0))  # standing still: the verdict holds
    w.reset()
    assert not w.immobile and w.active == 0


def test_an_agent_whose_wheels_deliver_nothing_reports_itself_immobile():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    a.controller.task = "to_face"
    states = []
    for k in range(400):  # the encoders report nothing, whatever it commands
        out = a.step(frame(k, xy, wheel_mps=[0.0, 0.0]), {})
        states.append(out.act.state)
    assert states[50] == "to_face" and states[-1] == "immobile"
    assert out.act.wheel_mps != [0.0, 0.0]  # it keeps trying (and draws power for it)
    assert a.step(frame(400, xy, wheel_mps=[0.0, 0.0]), {}).peer.state == "immobile"
    # a healthy one never does
    b = agent_at(xy)
    b.controller.task = "to_face"
    cmd = [0.0, 0.0]
    for k in range(400):
        out = b.step(frame(k, xy, wheel_mps=cmd), {})
        cmd = list(out.act.wheel_mps)
    assert out.act.state == "to_face"


def test_an_immobile_robot_is_passed_like_a_dead_one_and_not_followed():
    stuck = {3: peer(3, (1.3, -0.2), state="immobile")}
    assert passing_y(0.8, -0.2, 1.0, 0.275, stuck) == 0.275
    # nor does a robot wait for it to come out of the passage it leaves
    home = {3: peer(3, (1.3, 0.2), state="immobile")}
    assert passage_wait(0.8, 1.0, 0.275, 0.6, home | stuck) is False
    # the spacing rule follows robots heading for the face, not one that cannot move
    xy = (0.8, -0.2)
    a = agent_at(xy)
    a.controller.task = "to_face"
    for k in range(20):
        a.step(frame(k, xy, others={3: (1.3, -0.2)}), stuck)
    assert a.controller.hold != "spacing"
    b = agent_at(xy)
    b.controller.task = "to_face"
    moving = {3: peer(3, (1.3, -0.2), state="to_face")}
    for k in range(20):
        b.step(frame(k, xy, others={3: (1.3, -0.2)}), moving)
    assert b.controller.hold == "spacing"


@pytest.mark.parametrize("dead_motors", [False, True])
def test_the_world_counts_a_robot_that_cannot_move_apart_from_deadlocks(dead_motors):
    world = World(RunConfig(scenario="ideal", duration=40.0))
    frames = world.reset(seed=0)
    if dead_motors:  # ground truth: both wheels deliver ~nothing at any load
        world.degradation.dc[0][MOTOR_LEFT] = world.degradation.dc[0][MOTOR_RIGHT] = 3.0
        r = _stand(world, frames, 35.0, (V, V), "immobile")
        assert (r["deadlocks"], r["immobile_stalls"]) == (0, 1)
        assert r["immobile_stalled_s"] >= 30.0
    else:  # healthy wheels, and it wants to move but does not: a deadlock
        r = _stand(world, frames, 35.0, (0.0, 0.0), "to_face")
        assert (r["deadlocks"], r["immobile_stalls"]) == (1, 0)
