"""Traffic rules (robot_agent.traffic) and the controller applying them, case by case:
head-on in the corridor, the zone's mouth, a dead robot in a lane; and whole runs with no
deadlock (twin.world.stalls)."""

from __future__ import annotations

import pytest

from robot_agent import zone_route
from robot_agent.traffic import (
    barred_x,
    chain_gap_m,
    homeward_ahead,
    narrow_passages,
    passage_wait,
    passing_y,
    rear_clear,
)
from tests.helpers import agent_at, forward
from tests.helpers import frame_at as frame
from tests.helpers import peer_at as peer
from tests.helpers import run_at as run
from twin.protocol import site
from twin.protocol.config import RunConfig


class _Loc:
    def __init__(self, x, y):
        self.x, self.y = x, y


def _heading_out(xy, peers) -> str:
    """Robot 1 heading for the face at ``xy`` among ``peers``: why it holds (its ``hold``)."""
    a = agent_at(xy)
    run(a, xy, 3)
    a.controller.task = "to_face"
    run(a, xy, 5, tick0=3, peers=peers)
    return a.controller.hold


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
    # one in the middle: from the axis round it on the roomier side; from a lane, on the
    # lane's side, so that one heading out and one coming home pass it on either side
    mid = {3: peer(3, (1.3, 0.02), state="dead")}
    assert passing_y(0.8, 0.0, 1.0, 0.275, mid) == -0.275
    assert passing_y(1.8, 0.2, -1.0, 0.275, mid) == 0.275
    assert passing_y(0.8, -0.2, 1.0, 0.275, mid) == -0.275
    # where its own side is too narrow, the other
    off = {3: peer(3, (1.3, 0.1), state="dead")}
    assert passing_y(1.8, 0.2, -1.0, 0.275, off) == -0.275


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


def test_with_staying_links_the_chain_counts_no_robot_that_is_about_to_leave():
    """``chain_links = "staying"``: a robot digging or heading home is no link (it will leave,
    and one that came out to it loses its fix); one heading out or held on its way is."""
    loc = _Loc(5.0, 0.0)
    for state in ("excavate", "return"):
        leaving = {2: peer(2, (4.0, 0.0), state=state), 3: peer(3, (2.5, 0.0))}
        assert chain_gap_m(loc, leaving) == pytest.approx(1.0)  # the paper's rule: any link
        assert chain_gap_m(loc, leaving, staying=True) == pytest.approx(2.5)  # robot 3
    held = {2: peer(2, (4.0, 0.0), state="to_face")}
    assert chain_gap_m(loc, held, staying=True) == pytest.approx(1.0)


def _dead(*xys):
    return {10 + k: peer(10 + k, xy, state="dead") for k, xy in enumerate(xys)}


def test_two_dead_robots_abreast_are_passed_through_the_room_they_leave_or_bar_the_way():
    # abreast at -0.25 and +0.2: no edge line clears both, nor any gap between them
    barred = _dead((1.3, -0.25), (1.32, 0.2))
    assert passing_y(0.8, -0.2, 1.0, 0.275, barred) is None
    assert barred_x(barred, 0.275, 0.0, 6.5) == pytest.approx(1.3)
    # far enough apart across the corridor: the line between them (0.0) clears both
    gap = _dead((1.3, -0.25), (1.32, 0.25))
    assert passing_y(0.8, -0.2, 1.0, 0.275, gap) == pytest.approx(0.0)
    assert barred_x(gap, 0.275, 0.0, 6.5) is None
    # one behind the other (a slalom): each passed on its own, the nearer first
    slalom = _dead((0.9, 0.15), (1.4, -0.15))
    assert passing_y(0.5, 0.2, 1.0, 0.275, slalom) == -0.275
    assert passing_y(1.0, -0.2, 1.0, 0.275, slalom) == 0.275
    assert barred_x(slalom, 0.275, 0.0, 6.5) is None


def test_a_robot_facing_a_barred_corridor_gives_up_the_trip_and_waits_for_a_person():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 3, tick0=3, peers=_dead((1.3, -0.25), (1.32, 0.2)))
    assert a.controller.barred and a.controller.task == "return"
    assert out.act.state == "return"
    # coming home behind a barrier, it waits where it is, in a state that is not travelling
    b = agent_at((2.0, 0.2))
    b.controller.task = "return"
    b.controller.need_charge = True
    out = run(b, (2.0, 0.2), 3, peers=_dead((1.3, -0.25), (1.32, 0.2)))
    assert out.act.state == "wait_operator" and out.act.wheel_mps == [0.0, 0.0]


def test_a_one_line_passage_beside_a_dead_robot_is_used_one_direction_at_a_time():
    dead = _dead((1.5, 0.05))  # 0.8 m corridor: one line free each side, not two abreast
    assert narrow_passages(dead, 0.275, 0.6) == [pytest.approx((1.15, 1.85))]
    assert narrow_passages(_dead((1.5, 0.25)), 0.275, 0.6) == []  # room for two lines
    going_out = {2: peer(2, (1.6, 0.3), state="return")} | dead  # coming home through it
    assert passage_wait(0.6, 1.0, 0.275, 0.6, going_out) is True  # outgoing: wait
    assert passage_wait(0.2, 1.0, 0.275, 0.6, going_out) is False  # not there yet
    waiting = {2: peer(2, (2.3, 0.2), state="return")} | dead  # waiting beyond: still first
    assert passage_wait(0.6, 1.0, 0.275, 0.6, waiting) is True
    coming = {2: peer(2, (1.4, -0.25), state="to_face")} | dead  # heading out through it
    assert passage_wait(2.4, -1.0, 0.275, 0.6, coming) is True  # homeward waits only for this
    assert passage_wait(2.4, -1.0, 0.275, 0.6, dead) is False
    inside = {2: peer(2, (1.6, 0.3), state="return")} | dead
    assert passage_wait(1.3, 1.0, 0.275, 0.6, inside) is False  # already inside: carry on


def test_zone_routes_go_round_a_dead_robot_in_the_aisle_or_report_none():
    lay = site.layout()
    slots = [(*lay.home_slot(j), zone_route.PARKED_CLEAR_M) for j in (1, 3, 4, 5)]
    dead = [(-0.12, 0.01, zone_route.BODY_CLEAR_M)]  # in the aisle, in front of slot 3
    wps = zone_route.plan(lay, (0.7, 0.2), lay.home_slot(2), dead + slots, side=1.0)
    assert wps is not None and wps[-1] == lay.home_slot(2)
    pts = [(0.7, 0.2)] + wps
    for (ax, ay), (bx, by) in zip(pts, pts[1:], strict=False):
        for k in range(51):  # every point of the route keeps clear of the dead robot and slots
            t = k / 50
            px, py = ax + (bx - ax) * t, ay + (by - ay) * t
            for ox, oy, clear in dead + slots:
                assert (px - ox) ** 2 + (py - oy) ** 2 >= clear**2 - 1e-9
    # slot 3, between its neighbours' slots behind that robot: no way there (the controller
    # then parks at the slot of a robot that died away from it)
    others = [(*lay.home_slot(j), zone_route.PARKED_CLEAR_M) for j in (1, 2, 4, 5)]
    assert zone_route.plan(lay, (0.7, 0.2), lay.home_slot(3), dead + others) is None


def test_the_reachability_check_agrees_with_a_star_on_random_dead_robots():
    """``Grid.reaches`` lets a goal nobody can get to cost one flood fill instead of a whole
    failed A* (a robot cut off from home tries some twenty places to park): it must say yes
    exactly where A* finds a way, or routes, and with them runs, would change."""
    import random

    lay = site.layout()
    rng = random.Random(11)
    found = {True: 0, False: 0}
    for _ in range(60):
        dead = [
            (rng.uniform(-0.8, 1.0), rng.uniform(-0.9, 0.9), zone_route.BODY_CLEAR_M)
            for _ in range(rng.randint(1, 5))
        ]
        grid = zone_route.Grid(lay, dead)
        start = (rng.uniform(-0.7, 2.5), rng.uniform(-0.3, 0.3))
        for goal in [lay.home_slot(j) for j in range(1, 6)] + [(1.5, 0.2), (-0.12, 0.0)]:
            starts = grid.starts(start)
            if not starts:
                continue
            a_star = zone_route._a_star(
                starts, grid.cell(goal), start, grid.centre, grid.is_free, grid.nx, grid.ny, 1.0
            )
            assert grid.reaches(start, goal) == (a_star is not None), (dead, start, goal)
            found[a_star is not None] += 1
    assert found[True] > 20 and found[False] > 20, found  # both answers were put to the test


def test_a_robot_leaving_round_a_dead_robot_in_the_mouth_plans_its_way_or_waits_if_barred():
    lay = site.layout()
    home = lay.home_slot(1)
    a = agent_at(home)
    out = run(a, home, 3, peers=_dead((-0.1, 0.1)))  # in the aisle, by the mouth
    wps = a.controller._wps
    assert out.act.state == "leave_zone" and wps and wps[-1][0] > 0.6
    for wx, wy in wps:  # round it, not through it
        assert (wx + 0.1) ** 2 + (wy - 0.1) ** 2 >= zone_route.BODY_CLEAR_M**2 - 1e-9
    # two dead robots across the mouth: no way out; it waits for a person, not travelling
    b = agent_at(home)
    out = run(b, home, 3, peers=_dead((-0.02, -0.06), (0.10, 0.17)))
    assert out.act.state == "wait_operator" and b.controller.hold == "barred"


def test_with_a_dead_robot_in_the_mouth_one_robot_at_a_time_goes_through_it_homeward_first():
    dead = _dead((0.0, 0.16))  # in the mouth: the way in and out is one line
    xy = (1.25, 0.2)
    a = agent_at(xy)
    a.controller.task = "return"
    a.controller.need_charge = True
    leaving = dead | {2: peer(2, (0.2, -0.2), state="to_face")}  # on its way out through it
    run(a, xy, 3, peers=leaving)
    assert a.controller.hold == "zone"  # waits on its lane, 0.7 m past the passage's end
    out = run(a, xy, 3, tick0=3, peers=dead)  # the mouth is free: it takes it
    assert a.controller.hold == "" and out.act.wheel_mps != [0.0, 0.0]  # turning to go in
    # and a robot at its slot does not set off while one coming home waits at the mouth
    b = agent_at(site.layout().home_slot(1))
    waiting = dead | {2: peer(2, (1.25, 0.2), state="return")}
    run(b, site.layout().home_slot(1), 30, peers=waiting)
    assert b.controller.hold == "zone"


def test_a_queue_of_outgoing_robots_gives_way_together_to_one_coming_home():
    # robot 3 close ahead must give way to robot 2; robot 1 behind it gives way too, or robot 3
    # could not back away (robot 1 alone is 0.65 m from robot 2, beyond its own YIELD_M)
    peers = {2: peer(2, (0.9, -0.05), state="return"), 3: peer(3, (0.55, -0.2))}
    assert homeward_ahead(_Loc(0.25, -0.2), peers).robot == 2
    assert homeward_ahead(_Loc(0.25, -0.2), {3: peers[3]}) is None  # no one to give way to
    far = {2: peers[2], 3: peer(3, (0.8, -0.2))}  # one 0.55 m ahead is no queue
    assert homeward_ahead(_Loc(0.25, -0.2), far) is None


def test_a_robot_in_the_mouth_does_not_give_way_to_one_waiting_there_for_the_aisle():
    # robot 3 comes home along the aisle; robot 2 waits at the mouth for it; robot 1, heading
    # out in the mouth, goes on out (freeing the aisle) instead of backing into robot 3's way
    xy = (-0.08, -0.18)
    a = agent_at(xy)
    run(a, xy, 3)
    a.controller.task = "to_face"
    a.controller._goal = 1
    a.controller._wps = None
    peers = {2: peer(2, (0.35, 0.07), state="return"), 3: peer(3, (-0.17, 0.02), state="return")}
    out = run(a, xy, 5, tick0=3, peers=peers)
    assert a.controller.hold != "yield" and forward(out.act) >= 0.0
    # with the aisle free robot 2 is not waiting: robot 1 gives way to it
    b = agent_at(xy)
    run(b, xy, 3)
    b.controller.task = "to_face"
    b.controller._goal = 1
    b.controller._wps = None
    run(b, xy, 5, tick0=3, peers={2: peers[2]})
    assert b.controller.hold == "yield"


def test_a_robot_that_set_off_as_one_came_home_into_the_aisle_goes_back_to_its_slot():
    slot = site.layout().home_slot(1)
    xy = (-0.15, -0.45)  # in the aisle on its way out
    a = agent_at(xy, heading=1.57)
    run(a, slot, 1)
    a.controller._departed = True
    a.controller.task = "leave_zone"
    home = {2: peer(2, (-0.19, -0.2), state="return")}  # coming home along the aisle, ahead
    run(a, xy, 3, tick0=1, heading=1.57, peers=home)
    c = a.controller
    assert c._retreat and not c._departed and c._wps[-1] == slot
    # one coming home behind it (further from the mouth) does not turn it back
    b = agent_at(xy, heading=1.57)
    run(b, slot, 1)
    b.controller._departed = True
    b.controller.task = "leave_zone"
    run(b, xy, 3, tick0=1, heading=1.57, peers={2: peer(2, (-0.19, -0.75), state="return")})
    assert not b.controller._retreat


def test_with_a_dead_robot_in_the_aisle_one_coming_home_that_took_the_mouth_has_the_way():
    dead = {3: peer(3, (-0.24, 0.03), state="dead")}  # off its slot, in the aisle
    home = dead | {5: peer(5, (1.0, -0.13), state="return")}
    # robot 1 is past the mouth's end (0.6): robot 5 does not wait for it, so it gives way
    xy = (0.81, -0.2)
    assert _heading_out(xy, home) == "yield"
    # robot 5 waiting outside the mouth's end (0.6 + 0.7) while robot 1 is inside: it goes on
    xy = (0.3, -0.2)
    waiting = dead | {5: peer(5, (1.28, -0.13), state="return")}
    assert _heading_out(xy, waiting) != "yield"
    # past the mouth's end, the same robot 5 no longer waits for it: it gives way
    xy = (0.95, -0.2)
    assert _heading_out(xy, waiting) == "yield"


def test_a_robot_parked_in_the_aisle_waits_for_the_zone_to_clear_before_it_leaves():
    dead = {3: peer(3, (-0.24, 0.03), state="dead")}
    home = dead | {5: peer(5, (0.45, -0.13), state="return")}  # coming in by the one-way mouth
    xy = (-0.15, -0.27)  # parked in the aisle (its slot was out of reach)
    a = agent_at(xy)
    a.controller.task = "leave_zone"
    run(a, xy, 30, peers=home)
    assert a.controller.hold == "zone" and not a.controller._departed
    b = agent_at(xy)
    b.controller.task = "leave_zone"
    run(b, xy, 30, peers=dead)  # nobody in the way: it sets off
    assert b.controller._departed
    # parked in the aisle it goes before one waiting outside the mouth's end, which waits for it
    c = agent_at(xy)
    c.controller.task = "leave_zone"
    run(c, xy, 30, peers=dead | {5: peer(5, (1.28, -0.13), state="return")})
    assert c.controller._departed


def test_a_robot_parked_in_the_aisle_leaves_before_one_waiting_short_of_the_one_way_mouth():
    # the outcomes page's one deadlock (motor, 1 faulty, no PFDDR, seed 4, model version 5):
    # robot 1 died in the aisle, which makes the mouth one way; robot 3, parked in the aisle,
    # waited for robot 2, which stood short of its waiting place outside the mouth waiting for
    # the mouth robot 3 held. Both now judge "waits outside the mouth" by one rule.
    # (here robot 1 is the one parked in the aisle, robot 3 the dead one)
    dead = {3: peer(3, (-0.16, -0.50), state="dead")}
    parked = {j: peer(j, (-0.36, y), state="leave_zone") for j, y in ((4, 0.40), (5, 0.81))}
    xy = (-0.11, 0.21)
    a = agent_at(xy)
    a.controller.task = "leave_zone"
    run(a, xy, 30, peers=dead | parked | {2: peer(2, (0.69, 0.25), state="return")})
    assert a.controller._departed


def test_a_blocked_robot_wedged_against_something_ahead_backs_off_before_trying_again():
    xy = (0.8, -0.2)
    wedged = [1.0, 1.0, 0.05, 0.02, 0.05, 1.0, 1.0]  # a body right ahead, brushing both sides
    a = agent_at(xy)
    a.controller.task = "to_face"
    backs = []
    for k in range(600):  # it stays where it is: something holds it
        out = a.step(frame(k, xy, proximity_m=wedged), {})
        backs.append(forward(out.act) < 0.0)
    assert not any(backs[:300]) and any(backs)  # after being blocked for 3-4 s, not before
    # with a robot right behind it, it does not back into it
    b = agent_at(xy)
    b.controller.task = "to_face"
    behind = {2: peer(2, (0.6, -0.2))}
    outs = [b.step(frame(k, xy, proximity_m=wedged), behind) for k in range(600)]
    assert all(forward(o.act) >= 0.0 for o in outs)


def test_a_robot_held_by_the_chain_with_no_robot_left_to_extend_it_gives_up_its_trip():
    xy = (1.9, -0.2)  # 1.91 m from the beacon, its only link
    standing = {
        2: peer(2, (0.5, 0.2), state="dead"),
        3: peer(3, (2.4, 0.2), state="immobile"),
        4: peer(4, (-0.37, 0.4), state="wait_operator"),
        5: peer(5, (-0.37, 0.8), state="wait_operator"),
    }
    a = agent_at(xy)
    a.controller.task = "to_face"
    run(a, xy, 3, peers=standing)
    assert a.controller.barred and a.controller.task == "return"
    # with one robot still at work that could come up behind it, it holds for the chain
    b = agent_at(xy)
    b.controller.task = "to_face"
    run(b, xy, 3, peers=standing | {5: peer(5, (-0.37, 0.8), state="leave_zone")})
    assert b.controller.hold == "chain" and not b.controller.barred


def test_a_robot_turns_back_to_its_slot_only_on_a_way_clear_of_other_robots_bodies():
    # the deadlock of model version 9 (sensor, 3 faulty, no PFDDR): robot 2 turned back to its
    # slot for one coming home, on a way through robot 1, which stood in front of that slot
    # and stepped aside for robot 2 into robot 2's way: each waited for the other. Here robot 1
    # is the one turning back, robot 3 the one in front of its slot, robot 4 coming home.
    slot = site.layout().home_slot(1)
    xy = (-0.08, slot[1] + 0.28)  # set off from its slot, in the aisle
    home = {4: peer(4, (0.02, slot[1] + 0.61), state="return")}
    in_front = {3: peer(3, (slot[0] + 0.19, slot[1]), state="to_face")}

    def met(peers):
        a = agent_at(xy, heading=1.57)
        run(a, slot, 1)
        a.controller._departed = True
        a.controller.task = "leave_zone"
        run(a, xy, 3, tick0=1, heading=1.57, peers=peers)
        return a.controller

    assert met(home)._retreat  # the way back is clear: it turns back
    c = met(home | in_front)  # the way back runs through robot 3: it goes on out
    assert not c._retreat and c._departed
    # one standing at its own slot is out of the way
    assert met(home | {3: peer(3, site.layout().home_slot(3), state="leave_zone")})._retreat


def test_a_robot_that_stepped_aside_into_the_aisle_goes_back_to_its_slot_for_one_coming_home():
    slot = site.layout().home_slot(1)
    xy = (-0.13, -0.51)
    a = agent_at(xy, heading=1.57)
    a.controller.task = "to_face"
    run(a, xy, 3, heading=1.57, peers={2: peer(2, (-0.2, -0.3), state="return")})
    c = a.controller
    assert c.task == "leave_zone" and c._retreat and c._wps[-1] == slot


def test_a_robot_parked_in_the_aisle_goes_before_one_behind_it_on_its_way_out():
    dead = {3: peer(3, (-0.24, 0.03), state="dead")}
    xy = (-0.15, -0.26)  # parked in the aisle, between the mouth and robot 4
    a = agent_at(xy)
    a.controller.task = "leave_zone"
    run(a, xy, 30, peers=dead | {4: peer(4, (-0.13, -0.49))})
    assert a.controller._departed
    b = agent_at(xy)  # one ahead of it, nearer the mouth, goes first
    b.controller.task = "leave_zone"
    run(b, xy, 30, peers=dead | {4: peer(4, (-0.1, -0.05))})
    assert not b.controller._departed


def test_a_robot_inside_a_one_line_passage_does_not_give_way_to_one_waiting_at_its_end():
    dead = {2: peer(2, (0.92, 0.10), state="dead")}  # one line left, at -0.275: [0.57, 1.27]
    home = {5: peer(5, (1.55, -0.2), state="return")}  # waits there for robot 1 to come out
    xy = (1.14, -0.06)
    assert _heading_out(xy, dead | home) != "yield"
    b = agent_at(xy)  # with no passage robot 5 does not wait: robot 1 gives way
    run(b, xy, 3)
    b.controller.task = "to_face"
    run(b, xy, 5, tick0=3, peers=home)
    assert b.controller.hold == "yield"


def test_a_robot_standing_for_a_person_in_the_corridor_is_passed_not_followed():
    xy = (0.82, -0.2)
    standing = {5: peer(5, (1.6, -0.2), state="wait_operator")}  # stranded behind a barrier
    assert passing_y(0.82, -0.2, 1.0, 0.275, standing) == 0.275  # (its own side is taken)
    a = agent_at(xy)
    a.controller.task = "to_face"
    for k in range(20):
        a.step(frame(k, xy, others={5: (1.6, -0.2)}), standing)
    assert a.controller.hold != "spacing"


def test_with_a_one_way_mouth_a_robot_leaves_behind_one_heading_out_held_by_the_chain():
    # dead robots from the mouth to 1.95 m: one way through, to about 2.25 m
    dead = _dead((0.48, 0.14), (1.34, -0.24), (1.95, 0.04))
    slot = site.layout().home_slot(1)
    a = agent_at(slot)
    a.controller.task = "leave_zone"
    # robot 4 beyond the mouth, heading out (held there by the chain rule: it waits for one
    # to come and extend the chain): following it meets nobody in the one-way stretch
    run(a, slot, 30, peers=dead | {4: peer(4, (1.9, -0.18), state="to_face")})
    assert a.controller._departed
    b = agent_at(slot)  # one coming home through it: it waits
    b.controller.task = "leave_zone"
    run(b, slot, 30, peers=dead | {4: peer(4, (1.0, -0.1), state="return")})
    assert b.controller.hold == "zone" and not b.controller._departed


def test_a_robot_in_a_one_way_mouth_does_not_give_way_to_one_that_waits_short_of_its_end():
    # dead robots in the mouth: one way through, to 1.12 m; those coming home wait before it
    dead = _dead((0.77, 0.01), (0.14, 0.2))
    home = {4: peer(4, (1.35, -0.21), state="return")}  # turned home at a face short of 1.82
    xy = (0.95, -0.19)  # robot 1 inside the one-way stretch, on its way out
    assert _heading_out(xy, dead | home) != "yield"
    assert _heading_out(xy, home) == "yield"  # with no one-way mouth, it does give way


def test_one_coming_home_waits_for_one_just_out_of_a_one_line_passage_and_coming_its_way():
    dead = _dead((0.89, 0.11))  # a one-line passage, [0.54, 1.24]
    assert narrow_passages(dead, 0.275, 0.6) == [pytest.approx((0.54, 1.24))]
    out_of_it = dead | {4: peer(4, (1.3, -0.15), state="to_face")}  # between it and robot 5
    assert passage_wait(1.51, -1.0, 0.275, 0.6, out_of_it) is True
    beyond = dead | {4: peer(4, (1.7, -0.15), state="to_face")}  # past robot 5: gone its way
    assert passage_wait(1.51, -1.0, 0.275, 0.6, beyond) is False


def test_a_robot_blocked_on_its_zone_route_plans_it_again_from_where_it_stands():
    dead = {3: peer(3, (-0.27, 0.02), state="dead")}  # in the aisle: zone routes go round it
    xy = (-0.12, -0.50)  # pushed off its route, beside the zone's front wall
    wedged = [0.02, 0.025, 1.0, 0.8, 0.35, 0.05, 0.05]  # the wall's corner right ahead
    a = agent_at(xy, heading=1.4)
    a.controller.task = "to_face"
    a.step(frame(0, xy, 1.4), dead)  # plans its route out from here
    c = a.controller
    stale = [(0.1, -0.25), (0.9, -0.2)]  # the route it had: its straight line cuts the corner
    c._wps, c._wp_i = list(stale), 0
    for k in range(1, 500):
        a.step(frame(k, xy, 1.4, proximity_m=wedged), dead)
    assert c._wps and c._wps[0] != stale[0]  # back away from the corner first
    assert c._wps[-1][0] > 0.6  # and out of the mouth


def _wedged_at(xy, peers, steps):
    """Robot 1 heading out at ``xy``, something right ahead and at both flanks: the states it
    reports."""
    wedged = [0.04, 0.03, 0.04, 0.05, 0.03, 0.03, 0.05]
    a = agent_at(xy)
    a.controller.task = "to_face"
    states, wheels = [], [0.0, 0.0]
    for k in range(steps):  # its encoders: its wheels turn as commanded (healthy motors)
        act = a.step(frame(k, xy, proximity_m=wedged, wheel_mps=wheels), peers).act
        states.append(act.state)
        wheels = list(act.wheel_mps)
    return a, states


def test_a_robot_trapped_among_dead_robots_waits_for_a_person_and_tries_again_when_they_change():
    dead = _dead((0.84, 0.11), (1.34, 0.14), (1.82, -0.07))
    xy = (1.14, 0.05)  # in the pocket between them
    a, states = _wedged_at(xy, dead, 3000)
    assert "wait_operator" not in states[:1000]  # a few attempts first (3-4 s each)
    assert states[-1] == "wait_operator" and a.controller.hold == "trapped"
    # a person moves the robot ahead away: it tries again
    moved = {k: p for k, p in dead.items() if p.x < 1.3}
    out = a.step(frame(3000, xy), moved)
    assert out.act.state != "wait_operator" and a.controller.hold != "trapped"
    # wedged as long with no dead robot near (living ones, a soil corner): never "trapped"
    _, states = _wedged_at(xy, {}, 3000)
    assert "wait_operator" not in states
    # nor when its own wheels hold it (robot_agent.drive_watch): it keeps trying
    a = agent_at(xy)
    a.controller.task = "to_face"
    wedged = [0.04, 0.03, 0.04, 0.05, 0.03, 0.03, 0.05]
    states = [a.step(frame(k, xy, proximity_m=wedged), dead).act.state for k in range(3000)]
    assert "wait_operator" not in states and states[-1] == "immobile"
    # and those attempts do not count once its wheels move it again: it gets fresh ones
    # (model version 8: a robot home on failing loaded wheels was held as trapped at once)
    wheels, states = [0.0, 0.0], []
    for k in range(3000, 4000):
        act = a.step(frame(k, xy, proximity_m=wedged, wheel_mps=wheels), dead).act
        states.append(act.state)
        wheels = list(act.wheel_mps)
    assert states[-1] != "immobile" and "wait_operator" not in states


def test_a_new_task_begins_a_new_row_of_attempts():
    dead = _dead((0.84, 0.11), (1.34, 0.14), (1.82, -0.07))
    xy = (1.14, 0.05)
    a, states = _wedged_at(xy, dead, 3000)
    assert states[-1] == "wait_operator"
    a.controller._begin("return")  # (what its transitions do: given up, say, or recalled)
    out = a.step(frame(3000, xy, proximity_m=[0.04, 0.03, 0.04, 0.05, 0.03, 0.03, 0.05]), dead)
    assert out.act.state != "wait_operator" and a.controller.hold != "trapped"


def test_the_world_counts_robots_stranded_in_the_corridor_for_a_person():
    from tests.helpers import stand as _stand
    from twin.world.world import World

    world = World(RunConfig(scenario="ideal", duration=40.0))
    frames = world.reset(seed=0)
    r = _stand(world, frames, 35.0, (0.0, 0.0), "wait_operator")
    # robot 1 stands at its slot (in the zone): waiting for a person there is not stranded
    assert (r["stranded"], r["stranded_s"], r["deadlocks"]) == (0, 0.0, 0)
    world = World(RunConfig(scenario="ideal", duration=40.0))
    frames = world.reset(seed=0)
    world._x[0] = 1.0  # (ground truth only: robot 1 placed in the corridor)
    world._bodies[0].position = (1.0, world._y[0])
    r = _stand(world, frames, 35.0, (0.0, 0.0), "wait_operator")
    assert r["stranded"] == 1 and r["stranded_s"] == pytest.approx(35.0, abs=0.2)
    assert r["deadlocks"] == 0


def test_stands_for_a_person_a_moment_apart_are_one_stranded_episode():
    from tests.helpers import stand as _stand
    from twin.world.world import World

    world = World(RunConfig(scenario="ideal", duration=60.0))
    frames = world.reset(seed=0)
    world._bodies[0].position = (1.0, world._y[0])  # robot 1 in the corridor
    for _ in range(5):  # a barrier on jittering estimates: there, gone, there again
        _stand(world, frames, 1.0, (0.0, 0.0), "wait_operator")
        r = _stand(world, frames, 0.5, (0.0, 0.0), "return")
    assert r["stranded"] == 1 and r["stranded_s"] == pytest.approx(5.0, abs=0.2)
    r = _stand(world, frames, 6.0, (0.0, 0.0), "return")
    r = _stand(world, frames, 1.0, (0.0, 0.0), "wait_operator")
    assert r["stranded"] == 2
