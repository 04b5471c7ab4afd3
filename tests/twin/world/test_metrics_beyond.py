"""Beyond the paper's metrics: time to repair, localisation losses, comm-chain breaks; 50 robots."""

from __future__ import annotations

import math

import pytest

from twin.experiments.lockstep import run_direct
from twin.protocol import equations
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.site import layout
from twin.protocol.wire import Act
from twin.world.degradation import SENSOR
from twin.world.metrics import Metrics, chain_connected
from twin.world.world import World

#: Every field a results body had before these metrics; each must keep its value.
OLD_TOP = (
    "version",
    "config",
    "seed",
    "sim_time_s",
    "ticks",
    "blocks_excavated",
    "power_consumed_pct",
    "robots_depleted",
    "tunnel_depth_m",
    "mass_deposited",
    "tunnel_max_depth_m",
    "rejected_messages",
)
OLD_DETECTION = ("robot", "subsystem", "t", "dc", "false_alarm")
OLD_ROBOT = (
    "id",
    "blocks",
    "energy_pct",
    "maintenance_visits",
    "depleted",
    "final_dc",
    "time_unlocalised_s",
    "recharges",
)


def act(robot, wl=0.0, *, request=(), localised=True):
    return Act(
        tick=0,
        robot=robot,
        wheel_mps=[float(wl), float(wl)],
        excavate=False,
        deposit=False,
        charge=False,
        maintenance_request=list(request),
        localised=localised,
        state="test",
    )


def world(**kw) -> World:
    w = World(RunConfig(**kw))
    w.reset()
    return w


def old_fields(result: dict) -> dict:
    return {
        **{k: result[k] for k in OLD_TOP},
        "detections": [{k: d[k] for k in OLD_DETECTION} for d in result["detections"]],
        "robots": [{k: r[k] for k in OLD_ROBOT} for r in result["robots"]],
    }


# --- time from detection to repair ---------------------------------------------------------------


def test_repaired_t_is_when_the_maintenance_of_that_subsystem_completed():
    w = world(robots=2)
    w.degradation.dc[0][:] = [0.2, 0.3, 0.3, 0.0]
    req = ["motor", "sensor"]
    w.place(2, 1.0, 0.0)  # in the corridor: never serviced
    w.step({1: act(1, P.V_MAX, request=req), 2: act(2, request=["excavation"])})
    w.place(1, -0.4, 0.0)
    done_at = {}
    for _ in range(1200):
        frames = w.step({1: act(1, request=req), 2: act(2, request=["excavation"])})
        for s in frames[1].serviced:
            done_at[s] = frames[1].t
            req = [r for r in req if r != s]
        if not req:
            break
    assert set(done_at) == {"motor", "sensor"}
    det = {(d["robot"], d["subsystem"]): d for d in w.results()["detections"]}
    assert det[(1, "motor")]["t"] == 0.0
    # Service starts the step after parking and takes MAINTENANCE_S per subsystem, in order.
    assert det[(1, "motor")]["repaired_t"] == pytest.approx(done_at["motor"], abs=1e-9)
    assert det[(1, "sensor")]["repaired_t"] == pytest.approx(done_at["sensor"], abs=1e-9)
    assert done_at["sensor"] - done_at["motor"] == pytest.approx(P.MAINTENANCE_S)
    # Robot 2 flagged its tool but never came to the zone: not repaired in the run.
    assert det[(2, "excavation")]["repaired_t"] is None


def test_a_new_detection_after_a_repair_waits_for_its_own_repair():
    m = Metrics(1)
    first = m.detection(1, "sensor", 10.0, 0.2)
    m.repaired(1, "sensor", 20.0)
    second = m.detection(1, "sensor", 30.0, 0.25)
    m.repaired(1, "motor", 35.0)  # another subsystem: not this one's repair
    assert (first["repaired_t"], second["repaired_t"]) == (20.0, None)
    m.repaired(1, "sensor", 40.0)
    assert (first["repaired_t"], second["repaired_t"]) == (20.0, 40.0)


# --- localisation losses -------------------------------------------------------------------------


def test_localisation_losses_count_true_to_false_transitions_of_the_agents_report():
    w = world(robots=2)
    seq = [True, False, False, True, False, True, True, False, False]
    for loc in seq:
        w.step({1: act(1, localised=loc), 2: act(2)})
    w.step({1: None, 2: act(2)})  # no act: the last report holds, no new transition
    r = w.results()
    assert [rb["localisation_losses"] for rb in r["robots"]] == [3, 0]
    assert r["localisation_losses"] == 3
    assert r["robots"][0]["time_unlocalised_s"] == pytest.approx(6 * P.DT)


# --- comm-chain breaks ---------------------------------------------------------------------------


def test_chain_connected_needs_links_both_ways_and_skips_silent_robots():
    xs, ys = [2.0, 4.0, 6.0], [0.0, 0.0, 0.0]
    assert chain_connected(xs, ys, [2.5, 2.5, 2.5]) == [True, True, True]
    # Robot 2 hears robot 1 (within 2.5 m) but robot 1 does not hear robot 2's 1.9 m range.
    assert chain_connected(xs, ys, [2.5, 1.9, 2.5]) == [True, False, False]
    assert chain_connected(xs, ys, [2.5, -1.0, 2.5]) == [True, False, False]  # silent relay
    assert chain_connected([2.6], [0.0], [2.5]) == [False]  # the beacon's own range is D_MAX
    assert chain_connected([], [], []) == []


def test_a_robot_that_drives_out_of_range_breaks_its_chain_once():
    w = world(robots=2)
    dc_s = 0.5
    reach = equations.sensing_range(dc_s)  # noiseless: about 1.24 m, short of the soil at 1.5 m
    assert 0.6 < reach < P.EXCAVATION_ZONE_START - P.ROBOT_RADIUS - 0.05
    w.degradation.dc[0][SENSOR] = dc_s
    w.place(1, 0.3, 0.0)
    xs_at_break = []
    for _ in range(800):
        w.step({1: act(1, P.V_MAX), 2: act(2)})
        if w.results()["robots"][0]["chain_breaks"] and not xs_at_break:
            xs_at_break.append(w.world_state().robots[0]["x"])
        if w.world_state().robots[0]["x"] > reach + 0.1:
            break
    r = w.results()
    assert [rb["chain_breaks"] for rb in r["robots"]] == [1, 0] and r["comm_chain_breaks"] == 1
    # Counted at the first peer tick past the range: within a tenth of a second's drive.
    assert reach <= xs_at_break[0] <= reach + P.PEER_EVERY * P.DT * P.V_MAX + 1e-6
    # Back in range and out again: a second break. A relay nearer the beacon then holds it.
    w.place(1, 0.5, 0.0)
    for _ in range(P.PEER_EVERY):
        w.step({})
    w.place(1, reach + 0.2, 0.0)
    for _ in range(P.PEER_EVERY):
        w.step({})
    assert w.results()["robots"][0]["chain_breaks"] == 2
    w.place(1, 0.5, 0.0)
    w.place(2, 0.9, 0.3)  # robot 2's full range reaches the beacon and robot 1's new place
    for _ in range(P.PEER_EVERY):
        w.step({})
    w.place(1, reach + 0.2, 0.0)
    for _ in range(P.PEER_EVERY):
        w.step({})
    assert [rb["chain_breaks"] for rb in w.results()["robots"]] == [2, 0]


def test_a_depleted_robot_leaves_the_chain_without_a_break():
    w = world(robots=1)
    w.battery[0] = 1e-6
    for _ in range(2 * P.PEER_EVERY):
        w.step({1: act(1, P.V_MAX)})
    r = w.results()
    assert r["robots_depleted"] == 1 and r["comm_chain_breaks"] == 0


# --- the old fields are untouched ----------------------------------------------------------------


def test_new_metrics_leave_every_old_field_as_it_was(monkeypatch):
    # Fast wear, so that 40 s hold detections and repairs.
    config = RunConfig(
        scenario="combined",
        seed=11,
        duration=40.0,
        combined_rate_min=0.8,
        combined_rate_max=1.0,
        dc_step=0.03,
        run_id="metrics-beyond",
    )
    with_metrics = run_direct(config)
    repaired = [d for d in with_metrics["detections"] if d["repaired_t"] is not None]
    assert repaired, "the check needs a repair to mean something"
    # The same run with the new bookkeeping switched off must agree on every old field: the new
    # metrics only read the world (no RNG draw, no state the physics or the agents see).
    monkeypatch.setattr(World, "_count_chain_breaks", lambda self: None)
    monkeypatch.setattr(Metrics, "repaired", lambda self, robot, subsystem, t: None)
    without = run_direct(config)
    assert old_fields(with_metrics) == old_fields(without)
    assert without["comm_chain_breaks"] == 0
    assert all(d["repaired_t"] is None for d in without["detections"])
    for d in with_metrics["detections"]:
        assert d["repaired_t"] is None or d["repaired_t"] > d["t"]


# --- scale ---------------------------------------------------------------------------------------


def test_fifty_robots_fit_the_zone_of_a_wide_corridor_and_step():
    lay = layout(50, 1.6, 15.0)
    slots = [lay.home_slot(r) for r in range(1, 51)]
    r = P.ROBOT_RADIUS
    for x, y in slots:
        assert lay.in_zone(x, y)
        assert lay.zone_x_min + r < x < -r and abs(y) + r < lay.zone_half_width
    gaps = [math.dist(a, b) for k, a in enumerate(slots) for b in slots[k + 1 :]]
    assert min(gaps) > 2 * r
    # Every slot has its own way out: the agents drive straight from the slot to the aisle in
    # front (+x), so no parked robot may stand across another's path (in columns, 10 robots
    # deadlocked in their zone).
    ys = sorted(y for _, y in slots)
    assert min(b - a for a, b in zip(ys, ys[1:], strict=False)) > 2 * r + 0.15
    config = RunConfig(
        scenario="combined",
        robots=50,
        tunnel_width_m=1.6,
        soil_length_m=15.0,
        duration=3.0,
        seed=2,
        run_id="fifty",
    )
    result = run_direct(config)
    assert result["ticks"] == 300 and len(result["robots"]) == 50
    assert result["robots_depleted"] == 0 and result["comm_chain_breaks"] == 0
    assert result["localisation_losses"] == 0  # parked in the zone, every robot sees a fix
    moved = World(config)
    moved.reset()
    assert all(moved._chain)  # the parked swarm is one chain from the beacon back


def test_default_site_is_unchanged():
    lay = layout()
    assert (lay.n_rows, lay.n_cols, lay.zone_x_min, lay.zone_half_width) == (4, 25, -1.2, 1.0)
    assert [lay.home_slot(r) for r in range(1, 6)] == [
        (-0.4, -0.8),
        (-0.4, pytest.approx(-0.4)),
        (-0.4, 0.0),
        (-0.4, pytest.approx(0.4)),
        (-0.4, 0.8),
    ]
