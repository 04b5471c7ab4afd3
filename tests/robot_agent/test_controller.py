"""The tunnelling state machine, its priority rules and the agent's outputs, on synthetic frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent import AgentOutput, RobotAgent
from robot_agent.controller import STATES, wheels_from
from tests.helpers import CFG, agent_at, forward
from tests.helpers import frame_at as frame
from tests.helpers import peer_at as peer
from tests.helpers import run_at as run
from twin.protocol import params as P
from twin.protocol import site
from twin.protocol.wire import Act, AgentState, Peer

HOME1 = site.layout().home_slot(1)


# --- outputs ------------------------------------------------------------------------------------


def test_outputs_are_valid_messages_on_the_right_ticks():
    a = RobotAgent(1, CFG)
    for tick in range(25):
        out = a.step(frame(tick, HOME1, others={2: (-0.4, -0.4)}), {})
        assert isinstance(out, AgentOutput)
        assert Act.from_msgpack(out.act.to_msgpack()) == out.act
        assert out.act.tick == tick and out.act.robot == 1
        assert out.act.state in STATES
        if tick % P.PEER_EVERY == 0:
            assert Peer.from_msgpack(out.peer.to_msgpack()) == out.peer
            assert AgentState.from_msgpack(out.state.to_msgpack()) == out.state
            assert out.peer.heard == [2]
            assert out.peer.localised and out.peer.hops == 1
            assert set(out.state.thresholds) == set(out.state.medians) == set(out.state.fill)
        else:
            assert out.peer is None and out.state is None


def test_wheel_mixing_respects_v_max():
    assert wheels_from(0.1, 0.0) == (0.1, 0.1)
    left, right = wheels_from(P.V_MAX, 2.0)
    assert max(abs(left), abs(right)) == pytest.approx(P.V_MAX)
    assert right > left


def test_same_inputs_give_identical_outputs():
    def trace():
        rng = np.random.default_rng(11)
        a = RobotAgent(3, CFG.replace(seed=5))
        outs = []
        for tick in range(600):
            x = -0.4 + 0.002 * tick
            f = frame(
                tick,
                (x, 0.0),
                float(rng.normal(0, 0.1)),
                others={2: (x + 0.5, 0.2)},
                proximity_m=[float(v) for v in rng.uniform(0.05, 1.0, 7)],
                wheel_mps=[float(v) for v in rng.uniform(0, 0.2, 2)],
                power=[float(v) for v in rng.uniform(0, 0.01, 4)],
                robot=3,
            )
            out = a.step(f, {2: peer(2, (x + 0.5, 0.2))})
            outs.append(
                (
                    out.act.to_msgpack(),
                    out.peer and out.peer.to_msgpack(),
                    out.state and out.state.to_msgpack(),
                )
            )
        return outs

    assert trace() == trace()


# --- state machine ------------------------------------------------------------------------------


def test_leaves_the_zone_for_the_soil_face():
    a = RobotAgent(1, CFG)
    out = run(a, HOME1, 30)
    assert out.act.state == "leave_zone"
    assert max(abs(w) for w in out.act.wheel_mps) > 0.0  # alone: sets off
    a.localisation.reset_pose(0.5, -0.2)
    out = run(a, (0.5, -0.2), 2, tick0=30)
    assert out.act.state == "to_face"
    assert forward(out.act) > 0.5 * P.CRUISE_MPS


def test_at_the_face_with_tool_contact_it_excavates_until_full_then_returns():
    xy = (1.3, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 2, tick0=3, tool_contact=True)
    assert out.act.state == "excavate"
    assert out.act.excavate and out.act.wheel_mps == [0.0, 0.0]
    out = run(a, xy, 5, tick0=5, tool_contact=True, excavating=True, payload=0.6)
    assert out.act.state == "excavate"
    out = run(a, xy, 2, tick0=10, tool_contact=True, excavating=True, payload=1.0)
    assert out.act.state == "return" and not out.act.excavate
    left, right = out.act.wheel_mps
    assert left == pytest.approx(-right) and right != 0.0  # turning round in place


def test_a_block_that_filled_the_robot_as_it_went_sends_it_home():
    # The last dig of a block can fill the robot in the step the block disappears: it left
    # excavate for to_face with a payload just short of full, and must not hunt for a new face.
    xy = (1.3, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 2, tick0=3, tool_contact=True, excavating=True, payload=0.99)
    assert out.act.state == "excavate"
    out = run(a, xy, 1, tick0=5, payload=0.99)  # block gone
    assert out.act.state == "to_face"
    out = run(a, xy, 2, tick0=6, payload=1.0)  # ... and its last dig arrives
    assert out.act.state == "return"


def test_returns_deposits_and_leaves_again():
    a = agent_at((0.8, 0.2), heading=math.pi)
    a.controller.task = "return"
    out = run(a, (0.8, 0.2), 2, heading=math.pi, payload=1.0)
    assert out.act.state == "return" and forward(out.act) > 0.5 * P.CRUISE_MPS
    a.localisation.reset_pose(*HOME1)
    states = [
        a.step(frame(10 + k, HOME1, math.pi, payload=1.0 if k < 3 else 0.0), {}).act
        for k in range(8)
    ]
    assert [s.state for s in states[:2]] == ["return", "deposit"]  # arrives, then deposits
    assert states[1].deposit and sum(s.deposit for s in states) == 1
    assert all(s.wheel_mps == [0.0, 0.0] for s in states[:2])
    assert states[-1].state == "leave_zone"


def test_battery_at_29_percent_returns_and_charges_to_full():
    xy = (1.0, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 1, tick0=3, battery=0.29)
    assert out.act.state == "return"
    a.localisation.reset_pose(*HOME1)
    out = run(a, HOME1, 3, tick0=4, battery=0.31)  # no longer low: still goes to charge
    assert out.act.state == "recharge" and out.act.charge
    assert out.act.wheel_mps == [0.0, 0.0]
    out = run(a, HOME1, 5, tick0=7, battery=0.8, charging=True)
    assert out.act.state == "recharge" and out.act.charge
    out = run(a, HOME1, 2, tick0=12, battery=1.0)
    assert out.act.state == "leave_zone" and not out.act.charge


def test_low_battery_while_excavating_abandons_the_block():
    xy = (1.3, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    run(a, xy, 2, tick0=3, tool_contact=True)
    out = run(a, xy, 1, tick0=5, tool_contact=True, excavating=True, payload=0.4, battery=0.3)
    assert out.act.state == "return"


def test_flagged_robot_returns_gets_maintenance_and_resumes():
    xy = (1.0, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    # driving with both wheels at full command but drawing 4x the ideal power: a motor fault
    hot = [4 * P.WHEEL_POWER, 4 * P.WHEEL_POWER, P.SENSING_POWER, 0.0]
    out = run(a, xy, 12, tick0=3, power=hot)
    assert out.act.maintenance_request == ["motor"]
    assert out.act.state == "return"
    a.localisation.reset_pose(*HOME1)
    out = run(a, HOME1, 3, tick0=20)
    assert out.act.state == "maintenance" and out.act.wheel_mps == [0.0, 0.0]
    assert out.act.maintenance_request == ["motor"]
    out = run(a, HOME1, 3, tick0=23, maintenance=["motor"])
    assert out.act.state == "maintenance"
    out = run(a, HOME1, 1, tick0=26, serviced=["motor"])
    assert out.act.maintenance_request == []
    out = run(a, HOME1, 2, tick0=27)
    assert out.act.state == "leave_zone"


def test_operator_maintenance_waits_for_the_operator():
    xy = (1.0, -0.2)
    a = agent_at(xy)
    hot = [4 * P.WHEEL_POWER, 4 * P.WHEEL_POWER, P.SENSING_POWER, 0.0]
    run(a, xy, 15, power=hot)
    a.localisation.reset_pose(*HOME1)
    out = run(a, HOME1, 3, tick0=20, waiting_operator=True)
    assert out.act.state == "wait_operator" and out.act.wheel_mps == [0.0, 0.0]


def test_recall_brings_the_robot_home_and_holds_it():
    xy = (1.0, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    assert run(a, xy, 1, tick0=3, recall=True).act.state == "return"
    a.localisation.reset_pose(*HOME1)
    assert run(a, HOME1, 3, tick0=4, recall=True).act.state == "wait_operator"
    assert run(a, HOME1, 2, tick0=7).act.state == "leave_zone"


def test_dead_frame_means_dead_and_all_zero():
    a = agent_at((1.0, -0.2))
    out = a.step(frame(0, (1.0, -0.2), alive=False, battery=0.0), {})
    assert out.act.state == "dead"
    assert out.act.wheel_mps == [0.0, 0.0]
    assert not (out.act.excavate or out.act.deposit or out.act.charge or out.act.localised)
    assert out.peer.state == "dead" and not out.peer.localised and out.peer.heard == []


def test_pfddr_off_never_requests_maintenance():
    xy = (1.0, -0.2)
    a = agent_at(xy, config=CFG.replace(pfddr=False))
    hot = [4 * P.WHEEL_POWER, 4 * P.WHEEL_POWER, P.SENSING_POWER, 0.0]
    out = run(a, xy, 200, power=hot)
    assert out.act.maintenance_request == [] and out.act.state == "to_face"
    assert out.state is None or out.state.pfddr is False


# --- priority rules -----------------------------------------------------------------------------


def test_spacing_rule_waits_behind_a_robot_08m_ahead():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 5, tick0=3, others={2: (1.6, -0.2)}, peers={2: peer(2, (1.6, -0.2))})
    assert a.controller.hold == "spacing"
    assert forward(out.act) <= 1e-9
    # a robot behind, or far enough ahead, does not hold it
    b = agent_at(xy)
    run(b, xy, 3)
    out = run(b, xy, 5, tick0=3, others={2: (0.2, 0.2), 3: (2.0, -0.2)})
    assert b.controller.hold == "" and forward(out.act) > 0.05


def test_a_robot_coming_home_never_holds_an_outgoing_one_by_the_spacing_rule():
    """The zone mouth's wait-for cycle, by rule: robot 2, returning, waits in its lane at the
    mouth for the aisle that robots leaving behind robot 1 block; robot 1 must not wait for robot
    2 (it is not one robot 1 follows: it passes in its own lane), while a robot ahead on its way
    out still holds it."""
    xy, other = (0.17, -0.2), (0.39, 0.21)
    a = agent_at(xy)
    run(a, xy, 3)
    homeward = {2: peer(2, other, state="return")}
    out = run(a, xy, 200, tick0=3, others={2: other}, peers=homeward)
    assert a.controller.hold == "" and forward(out.act) > 0.05
    c = agent_at(xy)
    run(c, xy, 3)
    outgoing = {2: peer(2, other, state="to_face")}
    out = run(c, xy, 200, tick0=3, others={2: other}, peers=outgoing)
    assert c.controller.hold == "spacing" and forward(out.act) <= 1e-9


def test_chain_rule_holds_at_the_edge_of_the_nearest_link():
    xy = (1.9, -0.2)  # 1.91 m from the beacon, its only link to the reference
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 3, tick0=3)
    assert a.controller.hold == "chain"
    assert forward(out.act) <= 1e-9  # it may turn on the spot, never advance
    # a localised neighbour nearer the entrance, within 2 m, is a link: it may go on
    b = agent_at(xy)
    mate = (1.0, 0.2)
    run(b, xy, 3, others={2: mate}, peers={2: peer(2, mate)})
    out = run(b, xy, 3, tick0=3, others={2: mate}, peers={2: peer(2, mate)})
    assert b.controller.hold == "" and forward(out.act) > 0.05


def test_collision_avoidance_never_drives_into_an_obstacle_ahead():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    prox = [1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 1.0]
    out = run(a, xy, 3, tick0=3, proximity_m=prox)
    assert forward(out.act) <= 1e-9
    # an obstacle 0.3 m ahead slows it down; the corridor's side walls do not
    walls = [0.095, 0.126, 0.295, 1.0, 1.0, 0.5, 0.495]
    free = run(a, xy, 2, tick0=6, proximity_m=walls)
    slow = run(a, xy, 2, tick0=8, proximity_m=walls[:3] + [0.3] + walls[4:])
    assert forward(free.act) == pytest.approx(P.CRUISE_MPS, rel=0.05)
    assert 0.0 < forward(slow.act) < 0.6 * P.V_MAX


def test_obstacle_on_the_left_front_steers_right():
    xy = (0.8, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    out = run(a, xy, 2, tick0=3, proximity_m=[1.0, 1.0, 1.0, 1.0, 0.12, 1.0, 1.0])
    left, right = out.act.wheel_mps
    assert left > right


def test_lost_robot_stops_advancing_and_heads_home():
    xy = (1.5, -0.2)
    a = agent_at(xy)
    run(a, xy, 3)
    lonely = frame(0, xy)
    lonely.rb = []
    for k in range(3, 3 + 150):
        lonely.tick = k
        out = a.step(lonely, {})
    assert out.act.state == "lost" and not out.act.localised
    assert out.peer is None or out.peer.hops == 255
    # facing into the tunnel, it turns round rather than advancing
    assert forward(out.act) <= 1e-9
    out = run(a, xy, 2, tick0=200, heading=math.pi)
    assert out.act.state == "to_face"  # chain re-acquired: back to the task


def test_zone_departure_waits_for_a_robot_in_the_aisle():
    a = RobotAgent(1, CFG)
    busy = {2: peer(2, (-0.15, -0.3), state="return")}
    out = run(a, HOME1, 30, peers=busy)
    assert a.controller.hold == "zone" and forward(out.act) <= 1e-9
    out = run(a, HOME1, 30, tick0=30, peers={2: peer(2, (-0.4, -0.4), state="recharge")})
    assert a.controller.hold == "" and max(abs(w) for w in out.act.wheel_mps) > 0.0
