"""A robot whose own draw says its slot is out of reach charges in the zone's aisle first
(robot_agent.home_reserve, model version 7), and the zone's traffic rules let it."""

from __future__ import annotations

import pytest

from robot_agent.home_reserve import MIN_METERED_M, ZONE_ROUTE_MARGIN, ReturnMeter
from robot_agent.zone_traffic import AISLE_X
from tests.helpers import agent_at, forward, frame_at
from tests.helpers import peer_at as peer
from tests.helpers import run_at as run
from twin.protocol import params as P


def _metered(rate_p0_per_m: float, metres: float = 2.0) -> ReturnMeter:
    """A meter that drove ``metres`` home at ``rate_p0_per_m`` (both wheels at 0.066 m/s)."""
    m = ReturnMeter()
    v = P.CRUISE_MPS
    w = 0.5 * rate_p0_per_m * v  # each wheel's draw, P0/s
    for _ in range(round(metres / v / P.DT)):
        m.add([w, w, 1.67e-4, 0.0], [v, v])
    return m


def test_the_meter_measures_energy_per_metre_from_the_frames_draw_and_encoders():
    m = _metered(0.07)
    assert m.metres == pytest.approx(2.0, rel=1e-3)
    assert m.per_metre() == pytest.approx(0.07, rel=1e-3)  # the sensing draw is not the wheels'
    m.add([0.01, 0.01, 0.0, 0.0], [0.1, -0.1])  # a turn on the spot: energy, no distance
    assert m.per_metre() > 0.07
    m.reset()
    assert m.per_metre() is None
    short = _metered(0.07, metres=0.9 * MIN_METERED_M)
    assert short.per_metre() is None and not short.out_of_reach(0.0, [(0, 0), (5, 0)])


def test_out_of_reach_is_the_route_at_the_measured_rate_times_the_margin():
    m = _metered(0.07)
    route = [(0.05, 0.2), (AISLE_X, 0.2), (AISLE_X, -0.8), (-0.4, -0.8)]  # 1.45 m
    need = ZONE_ROUTE_MARGIN * 0.07 * 1.45
    assert m.out_of_reach(need - 0.005, route)
    assert not m.out_of_reach(need + 0.005, route)


def _homeward_at_mouth(battery: float, rate: float):
    """Robot 1 (slot (-0.4, -0.8), the farthest from the homeward lane) coming home loaded,
    at the zone's entry, its meter having measured ``rate`` P0 a metre on the way."""
    xy = (0.04, 0.2)
    a = agent_at(xy, heading=3.14159)
    c = a.controller
    c._begin("return")
    c.need_charge = True
    c._meter = _metered(rate)
    run(a, xy, 1, heading=3.14159, battery=battery, payload=1.0)
    return a


def test_a_robot_low_on_charge_for_its_measured_draw_stops_in_the_aisle_to_charge():
    low = _homeward_at_mouth(0.11, 0.07)  # the traced robot: 11 % at the mouth, 0.07 P0/m
    assert low.controller._short_stop
    assert low.controller._wps == [(AISLE_X, 0.2)]  # the aisle's place straight ahead
    ok = _homeward_at_mouth(0.25, 0.04)  # an ideal loaded robot home with 25 %: to its slot
    assert not ok.controller._short_stop
    assert ok.controller._wps[-1] == (-0.4, -0.8)


def test_charged_in_the_aisle_it_goes_back_to_work_or_on_to_its_slot_if_flagged():
    a = _homeward_at_mouth(0.11, 0.07)
    c = a.controller
    xy = (AISLE_X, 0.2)
    a.localisation.reset_pose(*xy)  # it drove there
    run(a, xy, 3, heading=3.14159, battery=0.11, payload=1.0)
    assert c.at_home or c.task in ("deposit", "recharge")
    run(a, xy, 60, tick0=3, battery=0.5)
    assert c.task == "recharge" and c.need_charge  # charging where it stopped
    run(a, xy, 3, tick0=63, battery=1.0)
    assert c.task == "leave_zone" and not c._short_stop  # nothing to be serviced for
    # flagged (PFDDR's flags), it goes on to its slot to be serviced there
    cb = _homeward_at_mouth(0.11, 0.07).controller
    cb._short_stop = True
    cb.task = "recharge"
    cb.at_home = True
    state = cb._after_home(_frame(1.0), flags=["motor"])
    assert state == "return" and cb._wps is None
    route = cb._route_in(*xy, {})
    assert route[-1] == (-0.4, -0.8)


def _frame(battery: float):
    return frame_at(0, (AISLE_X, 0.2), battery=battery, payload=0.0)


def test_one_charging_in_the_aisle_holds_it_and_leaves_before_those_waiting_at_the_mouth():
    charging = {3: peer(3, (AISLE_X, 0.2), state="recharge")}
    # one coming home waits at the mouth while it charges there
    xy = (0.35, 0.2)
    b = agent_at(xy, heading=3.14159)
    b.controller._begin("return")
    b.controller.need_charge = True
    out = run(b, xy, 5, heading=3.14159, peers=charging, battery=0.5, payload=1.0)
    assert b.controller._aisle_taken(b.localisation, charging)
    assert forward(out.act) == 0.0 and b.controller.hold == "zone"
    # charged, it sets off before the robot waiting at the mouth for it (no wait-for cycle)
    waiting = {2: peer(2, (0.39, 0.2), state="return")}
    a = agent_at((AISLE_X, 0.2))
    a.controller.task = "leave_zone"
    run(a, (AISLE_X, 0.2), 30, peers=waiting)
    assert a.controller._departed
    # a robot at its slot waits for the one in the aisle to go first
    c = agent_at((-0.4, 0.4))
    c.controller.task = "leave_zone"
    run(c, (-0.4, 0.4), 30, peers=charging)
    assert not c.controller._departed and c.controller.hold == "zone"
