"""The world core: stepping, motion, sensing, soil, power, wear, maintenance, results."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.helpers import act, world
from tests.helpers import run_world as run
from twin.protocol import params as P
from twin.protocol.config import ConfigError, RunConfig
from twin.protocol.wire import Event, SenseFrame, WorldState
from twin.world.degradation import Degradation, scenario_rates
from twin.world.world import World

AHEAD = P.PROXIMITY_ANGLES.index(0.0)


def kinds(events):
    return [e.kind for e in events]


# --- shapes and validation -----------------------------------------------------------------------


def test_reset_and_step_shapes_and_wire_validation():
    w = World(RunConfig(robots=5, duration=0.05))
    frames = w.reset(seed=3)
    assert sorted(frames) == [1, 2, 3, 4, 5]
    assert w.tick == 0 and w.t == 0.0 and not w.done
    for rid, f in frames.items():
        assert f.robot == rid and f.tick == 0 and f.alive and f.peers_expected == []
        assert SenseFrame.from_dict(f.to_dict()) == f
    acts = {r: act(r, 0.22, -0.22, excavate=True, charge=True) for r in frames}
    for k in range(1, 6):
        frames = w.step(acts)
        assert w.tick == k and w.t == pytest.approx(k * P.DT)
        for f in frames.values():
            assert f.tick == k
            SenseFrame.from_dict(f.to_dict())
    assert w.done
    with pytest.raises(RuntimeError, match="over"):
        w.step(acts)
    WorldState.from_dict(w.world_state().to_dict())
    json.dumps(w.results(), allow_nan=False)


def test_frames_stay_on_the_wire_under_random_commands():
    w = world(scenario="combined", seed=5, duration=30.0)
    rng = np.random.default_rng(0)
    subsystems = ["sensor", "motor", "excavation"]
    k = 0
    while not w.done:
        acts = {}
        for r in range(1, 6):
            wl, wr = rng.uniform(-0.3, 0.3, 2)  # beyond V_MAX too: the world clips
            acts[r] = act(
                r,
                wl,
                wr,
                excavate=bool(rng.random() < 0.3),
                deposit=bool(rng.random() < 0.1),
                charge=bool(rng.random() < 0.3),
                request=subsystems[: rng.integers(0, 4)] if k % 97 == 0 else (),
            )
        frames = w.step(acts)
        k += 1
        if k % 10 == 0:
            for f in frames.values():
                assert SenseFrame.from_msgpack(f.to_msgpack()) == f
            WorldState.from_msgpack(w.world_state().to_msgpack())
    json.dumps(w.results(), allow_nan=False)


def test_step_before_reset_is_refused():
    with pytest.raises(AssertionError, match="reset"):
        World(RunConfig()).step({})


def test_done_counts_ticks_not_float_time():
    w = world(duration=0.3)
    run(w, {}, 29)
    assert not w.done
    w.step({})
    assert w.done and w.tick == 30


# --- motion and physics --------------------------------------------------------------------------


def test_robot_driven_straight_ahead_moves_at_v_max():
    w = world()
    x0, y0 = w.layout.home_slot(3)
    frames = run(w, {3: act(3, P.V_MAX)}, 100)
    s = w.world_state().robots[2]
    # one tick of actuation latency: the solver applies an act over the following step
    assert s["x"] == pytest.approx(x0 + P.V_MAX * 0.99, abs=1e-6)
    assert s["y"] == pytest.approx(y0, abs=1e-9)
    assert frames[3].wheel_mps == pytest.approx([P.V_MAX, P.V_MAX], rel=1e-4)
    # a robot without an act holds still
    assert w.world_state().robots[1]["x"] == pytest.approx(w.layout.home_slot(2)[0])


def test_turning_in_place():
    w = world()
    run(w, {3: act(3, -0.08, 0.08)}, 100)  # omega = 0.16 / 0.16 = 1 rad/s
    s = w.world_state().robots[2]
    assert s["heading_rad"] == pytest.approx(0.99, abs=1e-6)  # 99 steps: one tick of latency
    assert (s["x"], s["y"]) == pytest.approx(w.layout.home_slot(3), abs=1e-6)


def test_walls_stop_a_robot():
    w = world()
    w.place(3, 1.0, 0.0, math.pi / 2)  # in the corridor, facing the left wall (y = 0.4)
    run(w, {3: act(3, P.V_MAX)}, 300)
    y = w.world_state().robots[2]["y"]
    assert y == pytest.approx(w.layout.half_width - P.ROBOT_RADIUS, abs=2e-3)


# --- sensing in the world ------------------------------------------------------------------------


def test_proximity_reads_the_zone_walls_from_a_home_slot():
    w = world()
    frames = w.step({})
    x, y = w.layout.home_slot(1)  # (-0.4, -0.8), heading +x
    f = frames[1]
    assert f.proximity_m[0] == pytest.approx(y + w.layout.zone_half_width - P.ROBOT_RADIUS)
    assert f.proximity_m[AHEAD] == pytest.approx(-x - P.ROBOT_RADIUS)
    # +90 deg: robot 2 in the next slot, 0.4 m away centre to centre
    assert f.proximity_m[-1] == pytest.approx(0.4 - 2 * P.ROBOT_RADIUS)


def test_rb_respects_degraded_emitter_range_and_beacon():
    w = world(robots=3)
    # in the open, outside the site (no walls near): distances along x = 0 from the beacon
    w.place(1, 0.0, -1.5)
    w.place(2, 0.0, -2.4)  # 0.9 m from robot 1, 2.4 m from the beacon
    w.place(3, 0.0, -4.1)  # 2.6 m from robot 1, 1.7 m from robot 2, 4.1 m from the beacon
    w.degradation.dc[1][0] = 2.0  # robot 2's ultrasound reaches about 0.5 m only
    heard = {r: set() for r in (1, 2, 3)}
    for _ in range(50):
        frames = w.step({})
        for r, f in frames.items():
            heard[r] |= {e[0] for e in f.rb}
            for _, rng_m, _ in f.rb:
                assert 0.0 <= rng_m
    assert heard[1] == {0}  # the beacon; not robot 2 (degraded), not robot 3 (too far)
    assert heard[2] == {0, 1, 3}  # robots 1 and 3 emit 2.5 m, so does the beacon
    assert heard[3] == set()  # robot 2 is 1.7 m away but degraded
    w.place(2, 0.0, -2.5)  # the beacon's range is exactly D_MAX: heard only strictly within
    assert 0 not in [e[0] for e in w.step({})[2].rb]


def test_the_beacon_replies_whether_it_heard_each_robot():
    """``beacon_heard``: the robot's own (degraded) emission reached the beacon this step."""
    w = world(robots=3)
    w.place(1, 0.0, -1.5)  # 1.5 m from the beacon, emitting 2.5 m
    w.place(2, 0.0, -1.0)  # 1.0 m away, its emitter faded to about 0.5 m
    w.place(3, 0.0, -2.6)  # beyond 2.5 m
    w.degradation.dc[1][0] = 2.0
    for _ in range(20):
        frames = w.step({})
        assert [frames[r].beacon_heard for r in (1, 2, 3)] == [True, False, False]
        assert 0 in [e[0] for e in frames[2].rb]  # robot 2 still hears the beacon: one way
    w.responsive[0] = False  # an unresponsive robot emits nothing
    assert not w.step({})[1].beacon_heard


def test_unresponsive_robot_stops_and_goes_silent():
    w = world(robots=2)
    w.place(2, -0.4, -0.4)
    run(w, {1: act(1), 2: act(2, 0.1)}, 10)
    w.set_responsive(2, False)
    w.step({1: act(1), 2: act(2, 0.1)})  # the last commanded motion still plays out
    x = w.world_state().robots[1]["x"]
    frames = run(w, {1: act(1), 2: act(2, 0.1)}, 20)
    assert w.world_state().robots[1]["x"] == pytest.approx(x, abs=1e-9)
    assert 2 not in [e[0] for e in frames[1].rb]
    assert frames[2].alive and not w.world_state().robots[1]["responsive"]
    w.set_responsive(2, True)
    frames = run(w, {1: act(1), 2: act(2, 0.1)}, 10)
    assert 2 in [e[0] for e in frames[1].rb]
    assert w.world_state().robots[1]["x"] > x + 0.005


# --- soil -----------------------------------------------------------------------------------------


def at_face(w, robot=1, row=1):
    """Put ``robot`` facing row ``row``'s face, its front 1 cm short of the soil."""
    y = w.layout.row_centre(row)
    w.place(robot, w.layout.x_soil - P.ROBOT_RADIUS - 0.01, y, 0.0)
    return w.step({})[robot]


def test_digging_a_block_takes_5_s_loads_the_robot_and_costs_a_tenth_of_a_battery():
    w = world(robots=1)
    f = at_face(w)
    assert f.tool_contact
    b0 = f.battery
    steps = 0
    while w.results()["blocks_excavated"] == 0:
        f = w.step({1: act(1, excavate=True)})
        assert f[1].excavating
        steps += 1
        assert steps < 1000
    assert steps * P.DT == pytest.approx(1.0 / (P.EXCAVATION_RATE_MAX * 0.9933), abs=0.03)
    assert f[1].payload == pytest.approx(1.0, abs=1e-9)
    assert b0 - f[1].battery == pytest.approx(0.1, abs=0.005)
    assert f[1].power[3] == pytest.approx(P.EXCAVATION_POWER, rel=0.5)
    assert "block_excavated" in kinds(w.drain_events())
    st = w.world_state()
    assert st.soil_face_x[1] == pytest.approx(w.layout.x_soil + P.BLOCK_SIZE)
    assert st.soil_face_mass[1] == P.BLOCK_MASS
    r = w.results()
    assert r["robots"][0]["blocks"] == 1
    assert r["tunnel_max_depth_m"] == pytest.approx(P.BLOCK_SIZE)
    assert r["tunnel_depth_m"] == pytest.approx(P.BLOCK_SIZE / w.layout.n_rows)
    # full: digging further does nothing
    f = w.step({1: act(1, excavate=True)})
    assert not f[1].excavating
    # deposit in the zone
    w.place(1, -0.5, 0.0)
    w.step({1: act(1, deposit=True)})
    assert w.world_state().robots[0]["payload"] == 0.0
    assert w.results()["mass_deposited"] == pytest.approx(1.0, abs=1e-9)


def test_the_new_face_is_out_of_reach_and_the_soil_box_moved():
    w = world(robots=1)
    at_face(w, row=1)
    while w.results()["blocks_excavated"] == 0:
        w.step({1: act(1, excavate=True)})
    # the robot (21 cm wide) cannot enter the 20 cm notch: its neighbours' corners stop it
    # where the circle's chord 10 cm off its centre line meets the face
    frames = run(w, {1: act(1, P.V_MAX)}, 100)
    stop = w.layout.x_soil - math.sqrt(P.ROBOT_RADIUS**2 - 0.1**2)
    assert w.world_state().robots[0]["x"] == pytest.approx(stop, abs=2e-3)
    # a robot whose tool touches soil still sees a face (a neighbour row's)
    assert frames[1].tool_contact


def test_no_contact_far_from_the_face_and_no_dig_without_contact():
    w = world(robots=1)
    w.place(1, 0.5, 0.0)
    f = w.step({1: act(1, excavate=True)})[1]
    assert not f.tool_contact and not f.excavating and f.payload == 0.0
    assert f.power[3] > 0.0  # the tool still spins: excavation draw while excavate is asked


# --- power, death, charging ----------------------------------------------------------------------


def test_depleted_robot_is_dead_silent_and_immovable():
    w = world(robots=5)
    w.battery[2] = 1e-6  # robot 3, at (-0.4, 0)
    frames = w.step({})
    assert not frames[3].alive and frames[3].battery == 0.0
    assert frames[3].rb == [] and frames[3].proximity_m == [P.PROXIMITY_RANGE] * 7
    SenseFrame.from_dict(frames[3].to_dict())
    assert "robot_depleted" in kinds(w.drain_events())
    assert 3 not in [e[0] for e in frames[2].rb]
    energy = w.results()["robots"][2]["energy_pct"]
    # robot 4 rams it from behind for 3 s
    w.place(4, -1.0, 0.0, 0.0)
    run(w, {3: act(3, P.V_MAX), 4: act(4, P.V_MAX)}, 300)
    st = w.world_state().robots
    assert (st[2]["x"], st[2]["y"]) == pytest.approx(w.layout.home_slot(3), abs=1e-9)
    assert st[3]["x"] == pytest.approx(-0.4 - 2 * P.ROBOT_RADIUS, abs=3e-3)
    r = w.results()
    assert r["robots_depleted"] == 1 and r["robots"][2]["depleted"]
    assert r["robots"][2]["energy_pct"] == energy  # the dead draw nothing
    ok, reason = w.service(3)
    assert not ok and "depleted" in reason


def test_driving_drains_the_battery_at_the_model_rate():
    w = world(robots=1)
    w.place(1, 0.3, 0.0)
    run(w, {1: act(1, 0.11, -0.11)}, 1000)  # half speed both wheels, spinning on the spot
    used = 1.0 - w.battery[0]
    want = 10.0 * (2 * 0.5 * P.WHEEL_POWER + P.SENSING_POWER)
    assert used == pytest.approx(want, rel=0.02)
    assert w.results()["power_consumed_pct"] == pytest.approx(100 * used)


def test_charging_only_in_the_zone_with_charge_and_parked():
    w = world(robots=2)
    w.battery[0] = w.battery[1] = 0.5
    frames = run(w, {1: act(1, charge=True), 2: act(2)}, 100)
    assert w.battery[0] == pytest.approx(0.6 - P.SENSING_POWER, abs=1e-4)
    assert frames[1].charging and not frames[2].charging
    assert w.battery[1] < 0.5
    frames = run(w, {1: act(1, 0.05, charge=True)}, 10)  # moving: no charge
    assert not frames[1].charging
    w.place(2, 1.0, 0.0)
    b = w.battery[1]
    frames = run(w, {2: act(2, charge=True)}, 10)  # outside the zone: no charge
    assert not frames[2].charging and w.battery[1] < b
    run(w, {1: act(1, charge=True)}, 1000)
    assert w.battery[0] == 1.0
    assert w.results()["robots"][0]["recharges"] == 2


# --- maintenance ---------------------------------------------------------------------------------


def test_auto_maintenance_5_s_per_subsystem_zeroes_dc():
    w = world(robots=1)
    dc = w.degradation.dc[0]
    dc[:] = [0.1, 0.2, 0.25, 0.0]
    req = ["motor", "sensor"]
    frames = w.step({1: act(1, P.V_MAX, request=req)})  # moving: no service yet
    assert frames[1].maintenance == []
    det = w.results()["detections"]
    assert [(d["subsystem"], d["dc"], d["false_alarm"]) for d in det] == [
        ("motor", 0.25, False),
        ("sensor", 0.1, False),
    ]
    assert "fault_raised" in kinds(w.drain_events())
    w.place(1, -0.4, 0.0)
    f = w.step({1: act(1, request=req)})[1]  # parked in the zone: service starts
    assert f.maintenance == ["motor", "sensor"]
    start = w.tick
    x0 = w.world_state().robots[0]["x"]
    served_at = {}
    for _ in range(1100):
        f = w.step({1: act(1, P.V_MAX, request=req)})[1]  # it tries to drive: it cannot
        for s in f.serviced:
            served_at[s] = w.tick - start + 1
            req = [r for r in req if r != s]  # the agent drops what was serviced
        if not req:
            break
    assert served_at == {"motor": 500, "sensor": 1000}
    assert w.world_state().robots[0]["x"] == pytest.approx(x0, abs=1e-9)
    assert dc == [0.0, 0.0, 0.0, 0.0]
    ev = kinds(w.drain_events())
    assert ev.count("maintenance_started") == 1 and ev.count("maintenance_done") == 2
    f = run(w, {1: act(1, P.V_MAX)}, 10)[1]
    assert f.maintenance == [] and w.world_state().robots[0]["x"] > x0
    assert w.results()["robots"][0]["maintenance_visits"] == 1
    assert len(w.results()["detections"]) == 2


def test_false_alarm_is_recorded():
    w = world(robots=1)
    w.step({1: act(1, 0.1, request=["excavation"])})
    (d,) = w.results()["detections"]
    assert d == {
        "robot": 1,
        "subsystem": "excavation",
        "t": 0.0,
        "dc": 0.0,
        "false_alarm": True,
        "repaired_t": None,
    }


def test_operator_mode_waits_for_service_and_refusals_have_reasons():
    w = world(robots=3, maintenance="operator")
    w.degradation.dc[0][1] = 0.3
    w.place(2, 1.0, 0.0)
    acts = {1: act(1, request=["motor"]), 2: act(2, request=["sensor"]), 3: act(3)}
    frames = run(w, acts, 20)
    assert frames[1].waiting_operator and frames[1].maintenance == []
    assert not frames[2].waiting_operator  # not in the zone
    assert w.service(9) == (False, "unknown robot 9 (robots are 1..3)")
    ok, reason = w.service(2)
    assert not ok and "not in the maintenance zone" in reason
    ok, reason = w.service(3)
    assert not ok and "flagged nothing" in reason
    ok, reason = w.service(1, ["excavation"])
    assert not ok and "not flagged excavation" in reason
    assert w.service(1) == (True, "servicing motor")
    ok, reason = w.service(1)
    assert not ok and "already" in reason
    served = None
    for k in range(1, 600):
        f = w.step(acts)[1]
        if f.serviced:
            served = k
            acts[1] = act(1)
            break
        assert f.maintenance == ["motor"] and not f.waiting_operator
    assert served == 500
    assert w.degradation.dc[0][1] == 0.0
    assert not w.step(acts)[1].waiting_operator
    assert w.results()["robots"][0]["maintenance_visits"] == 1


# --- degradation ---------------------------------------------------------------------------------


def test_scenario_rates():
    cfg = RunConfig(scenario="motor", faulty=2)
    combined = [[0.02, 0.05, 0.1]] * 5
    rates = scenario_rates(cfg, combined)
    assert rates[:2] == [[0.0, 0.15, 0.15, 0.0]] * 2 and rates[2:] == [[0.0] * 4] * 3
    assert scenario_rates(RunConfig(), combined) == [[0.0] * 4] * 5
    s = scenario_rates(RunConfig(scenario="sensor", faulty=5), combined)
    assert s == [[0.15, 0.0, 0.0, 0.0]] * 5
    e = scenario_rates(RunConfig(scenario="excavation", faulty=1), combined)
    assert e[0] == [0.0, 0.0, 0.0, 0.15] and e[1] == [0.0] * 4
    c = scenario_rates(RunConfig(scenario="combined"), combined)
    assert c == [[0.02, 0.05, 0.05, 0.1]] * 5


def test_combined_rates_are_drawn_per_robot_and_subsystem_in_range():
    w = world(scenario="combined")
    rates = np.array(w.degradation.rates)
    assert (rates >= 0.01).all() and (rates <= 0.15).all()
    assert (rates[:, 1] == rates[:, 2]).all()  # one motor rate for both wheels
    assert len(set(rates[:, 0].tolist())) == 5


def test_degradation_rates_per_scenario_in_the_world():
    ideal = world(scenario="ideal")
    run(ideal, {}, 20_000)
    assert all(v == 0.0 for i in range(5) for v in ideal.degradation.dc[i])
    w = world(scenario="motor", faulty=2)
    run(w, {}, 20_000)  # 200 s
    dc = np.array(w.degradation.dc)
    assert (dc[2:] == 0).all() and (dc[:2, [0, 3]] == 0).all()
    per_s = dc[:2, 1:3].mean() / 200.0
    assert per_s == pytest.approx(0.15 * 0.01, rel=0.25)
    assert dc[0, 1] != dc[0, 2] or dc[1, 1] != dc[1, 2]  # the wheels wear independently


def test_degradation_rate_is_the_probability_per_second():
    rng = np.random.default_rng(1)
    d = Degradation([[0.15, 0.0, 0.0, 0.5]], 0.01)
    for _ in range(10_000):
        d.second(rng.random(4).tolist(), [True])
    assert d.dc[0][0] == pytest.approx(10_000 * 0.15 * 0.01, rel=0.05)
    assert d.dc[0][3] == pytest.approx(10_000 * 0.5 * 0.01, rel=0.05)
    assert d.dc[0][1:3] == [0.0, 0.0]
    dc = list(d.dc[0])
    d.second([0.0] * 4, [False])  # the dead do not wear
    assert d.dc[0] == dc


# --- determinism, events, metrics ----------------------------------------------------------------


def scripted(w, steps):
    """A crude deterministic policy exercising motion, digging, charging and maintenance."""
    for k in range(steps):
        acts = {}
        for r in range(1, w.n + 1):
            phase = (k // 150 + r) % 4
            acts[r] = act(
                r,
                [0.2, 0.1, -0.1, 0.0][phase],
                [0.2, -0.1, -0.1, 0.0][phase],
                excavate=phase == 1,
                charge=phase == 3,
                request=["motor"] if phase == 3 and r == 2 else (),
                localised=phase != 2,
            )
        w.step(acts)
    return json.dumps(w.results(), sort_keys=True, allow_nan=False)


def test_same_seed_same_results_different_seed_different():
    cfg = RunConfig(scenario="combined", seed=11)
    w1, w2, w3 = World(cfg), World(cfg), World(cfg)
    w1.reset()
    w2.reset(seed=11)
    w3.reset(seed=12)
    a, b, c = scripted(w1, 1200), scripted(w2, 1200), scripted(w3, 1200)
    assert a == b
    assert a != c
    assert w1.world_state().to_dict() == w2.world_state().to_dict()
    # reset replays the run exactly
    w1.reset(seed=11)
    assert scripted(w1, 1200) == a


def test_the_seed_is_the_configs_unless_named():
    """gymnasium's ``reset(*, seed=None)``: one source of the seed, the config; a caller names
    another only as a keyword."""
    cfg = RunConfig(scenario="combined", seed=11)
    w = World(cfg)
    w.reset()
    assert w.seed == 11
    w.reset(seed=12)
    assert w.seed == 12
    with pytest.raises(TypeError):
        w.reset(13)


def test_time_unlocalised_and_events_drain():
    w = world(robots=1)
    run(w, {1: act(1, localised=False)}, 50)
    run(w, {}, 50)  # no act: the last self-report stands
    run(w, {1: act(1)}, 50)
    assert w.results()["robots"][0]["time_unlocalised_s"] == pytest.approx(1.0)
    w.battery[0] = 1e-6
    w.step({})
    ev = w.drain_events()
    assert all(isinstance(e, Event) for e in ev) and kinds(ev) == ["robot_depleted"]
    Event.from_dict(ev[0].to_dict())
    assert w.drain_events() == []


def test_results_body():
    w = world(robots=2)
    run(w, {1: act(1, 0.1)}, 20)
    r = w.results()
    assert set(r) == {
        "version", "config", "seed", "sim_time_s", "ticks", "blocks_excavated",
        "power_consumed_pct", "robots_depleted", "detections", "robots", "tunnel_depth_m",
        "mass_deposited", "tunnel_max_depth_m", "localisation_losses", "comm_chain_breaks",
        "deadlocks", "deadlocked_s", "unlocalised_stalls", "unlocalised_stalled_s",
        "immobile_stalls", "immobile_stalled_s", "stranded", "stranded_s",
    }  # fmt: skip
    assert r["ticks"] == 20 and r["sim_time_s"] == pytest.approx(0.2) and r["seed"] == 0
    assert set(r["robots"][0]) == {
        "id", "blocks", "energy_pct", "maintenance_visits", "depleted", "final_dc",
        "time_unlocalised_s", "recharges", "localisation_losses", "chain_breaks",
    }  # fmt: skip
    assert set(r["robots"][0]["final_dc"]) == {"sensor", "motor_left", "motor_right", "excavation"}
    assert r["power_consumed_pct"] == pytest.approx(sum(x["energy_pct"] for x in r["robots"]))
    json.dumps(r, allow_nan=False)


def test_a_tunnel_found_dug_starts_its_faces_there_and_counts_from_them():
    """``tunnel_dug_m``: every row's face starts that far (whole blocks) beyond the excavation
    zone's start; the soil before it is gone for the rays and the bodies; the blocks, depth and
    deepest point of the run count only what the swarm digs."""
    w = world(robots=1, tunnel_dug_m=2.1)  # 10 whole blocks
    x_face = w.layout.x_soil + 10 * P.BLOCK_SIZE
    assert w.world_state().soil_face_x == pytest.approx([x_face] * w.layout.n_rows)
    r = w.results()
    assert r["blocks_excavated"] == 0 and r["tunnel_depth_m"] == r["tunnel_max_depth_m"] == 0.0
    # a robot drives through where the soil was, and stops at the face
    w.place(1, w.layout.x_soil - 0.3, w.layout.row_centre(1), 0.0)
    frames = run(w, {1: act(1, P.V_MAX)}, 1500)
    x = w.world_state().robots[0]["x"]
    assert x == pytest.approx(x_face - P.ROBOT_RADIUS, abs=0.01) and frames[1].tool_contact
    while w.results()["blocks_excavated"] == 0:
        w.step({1: act(1, excavate=True)})
    r = w.results()
    assert r["tunnel_max_depth_m"] == pytest.approx(P.BLOCK_SIZE)
    assert r["tunnel_depth_m"] == pytest.approx(P.BLOCK_SIZE / w.layout.n_rows)
    assert w.world_state().soil_face_x[1] == pytest.approx(x_face + P.BLOCK_SIZE)


def test_a_tunnel_found_dug_must_leave_soil_and_says_so():
    with pytest.raises(
        ConfigError, match=r"tunnel_dug_m: 5.0 leaves no soil.*soil_length_m \(5.0\)"
    ):
        RunConfig(tunnel_dug_m=5.0)
    with pytest.raises(ConfigError, match=r"tunnel_dug_m: must be a number in \[0.0, 50.0\]"):
        RunConfig(tunnel_dug_m=-1.0)
    assert RunConfig(tunnel_dug_m=4.8).tunnel_dug_m == 4.8  # one column left
    # a run that does not use it keeps its digest (stored campaigns stay valid)
    assert RunConfig(tunnel_dug_m=0.0).digest() == RunConfig().digest()
