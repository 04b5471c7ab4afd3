"""The inspect panel (issue 17): its content from a snapshot, the robots' recent states, the
legend of the scene's colours, and a click on a robot in the scene opening that robot's panel."""

from __future__ import annotations

import re
import threading

import pytest
import zenoh
from viser import _messages as vm

from dashboard.app import DashboardApp
from dashboard.bus import Snapshot
from dashboard.inspect import HINT, StateHistory, array_rows, dc_rows, inspect_text
from dashboard.legend import legend_html
from dashboard.plots import believed_dc
from dashboard.scene import STATE_COLOURS
from robot_agent.detectors.pfddr import thresholds
from tests.dashboard.test_dashboard import FakeBrowser, _wait
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_port, in_memory_config
from twin.protocol.wire import AgentState, Event, RunInfo, WorldState
from twin.world.node import WorldNode

THRESHOLDS = thresholds(RunConfig())


def _agent(robot: int, state: str = "excavate", t: float = 10.0, **fields) -> AgentState:
    medians: dict[str, float | None] = {n: 0.0 for n in THRESHOLDS}
    medians["motor_both_loaded"] = THRESHOLDS["motor_both_loaded"]  # at its threshold
    medians["motor_single_empty"] = None  # (an empty array)
    d = dict(
        tick=int(t * 100),
        t=t,
        robot=robot,
        state=state,
        x=1.0,
        y=0.0,
        heading_rad=0.0,
        localised=True,
        hops=2,
        battery=0.5,
        payload=0.25,
        flags=["motor"],
        pfddr=True,
        medians=medians,
        thresholds=dict(THRESHOLDS),
        fill={n: 7 for n in THRESHOLDS},
    )
    return AgentState(**{**d, **fields})


def _snapshot() -> Snapshot:
    dc = {"sensor": 0.05, "motor_left": 0.1, "motor_right": 0.3, "excavation": 0.0}
    robots = [{"id": r, "alive": True, "responsive": True, "battery": 0.8 - 0.1 * r,
               "payload": 0.4, "dc": dc if r == 2 else {}, "waiting_operator": r == 2,
               "maintenance": []} for r in (1, 2)]  # fmt: skip
    world = WorldState(
        tick=500, t=50.0, robots=robots, soil_face_x=[], soil_face_mass=[], metrics={}
    )
    events = [
        Event(tick=100, t=1.0, kind="fault_raised", robot=2, detail="motor"),
        Event(tick=200, t=2.0, kind="robot_depleted", robot=1, detail=""),
        Event(tick=300, t=3.0, kind="maintenance_started", robot=2, detail="motor"),
    ]
    run = RunInfo(status="running", tick=500, t=50.0, config={}, version="x", recalled=[2])
    return Snapshot(
        world=world,
        agents={1: _agent(1), 2: _agent(2)},
        run=run,
        events=events,
        replies={},
        version=1,
    )


def test_the_panel_shows_true_and_inferred_dc_per_subsystem():
    snap = _snapshot()
    rows = {r.subsystem: r for r in dc_rows(snap, 2, 0.15)}
    assert list(rows) == ["sensor", "motor", "excavation"]
    assert rows["sensor"].true == 0.05 and rows["excavation"].true == 0.0
    assert rows["motor"].true == 0.3  # the worse wheel
    # a motor array's median at its threshold is PFDDR believing dc = threshold_dc
    assert rows["motor"].believed == pytest.approx(0.15)
    assert rows["motor"].believed == believed_dc(snap.agents[2], "motor", 0.15)
    assert rows["sensor"].believed == 0.0 and rows["motor"].flagged and not rows["sensor"].flagged
    off = Snapshot(**{**snap.__dict__, "agents": {2: _agent(2, pfddr=False)}})
    assert all(r.believed is None for r in dc_rows(off, 2, 0.15))
    assert array_rows(off.agents[2]) == []


def test_the_panel_text_has_the_robot_its_arrays_states_and_only_its_events():
    snap = _snapshot()
    arrays = {name: (med, thr, fill) for name, med, thr, fill in array_rows(snap.agents[2])}
    assert set(arrays) == set(THRESHOLDS)
    assert arrays["motor_single_empty"][0] is None and arrays["motor_both_loaded"][2] == 7
    text = inspect_text(snap, 2, 0.15, [(40.0, "excavate"), (31.0, "to_face")])
    lines = text.splitlines()
    assert lines[0].startswith("**R2** · excavate · battery 60% · payload 0.40 · hops 2")
    assert "world time 50.0 s" in lines[0]
    assert "flagged motor · waits for the operator · recalled home" in text
    assert "| sensor | 0.05 | 0.00 | – |" in lines
    assert "| motor | 0.30 | 0.15 | ⚑ |" in lines
    assert "| excavation | 0.00 | 0.00 | – |" in lines
    assert "motor wheels (true): left 0.10 · right 0.30" in text
    thr = THRESHOLDS["motor_both_loaded"]
    assert f"| motor_both_loaded | {thr:.3g} | {thr:.3g} | 7/50 |" in lines  # not over: plain
    assert "| motor_single_empty | – |" in text
    assert "excavate (40 s) ← to_face (31 s)" in text
    events = [ln for ln in lines if ln.startswith("- `")]
    assert len(events) == 2 and all("R2 " in ln for ln in events)
    assert "maintenance_started" in events[0]  # newest first
    assert "robot_depleted" not in text  # robot 1's
    assert inspect_text(Snapshot(None, {}, None, [], {}, 0), 3) == "no state of R3 yet"


def test_the_state_history_keeps_the_changes_and_starts_again_after_a_reset():
    h = StateHistory(keep=3)
    for t, s in [
        (1.0, "leave_zone"),
        (1.1, "leave_zone"),
        (2.0, "to_face"),
        (5.0, "excavate"),
        (6.0, "return"),
        (6.1, "return"),
    ]:
        h.record({1: _agent(1, s, t)})
    assert h.recent(1) == [(6.0, "return"), (5.0, "excavate"), (2.0, "to_face")]
    h.record({1: _agent(1, "leave_zone", 0.1)})  # the run started again
    assert h.recent(1) == [(0.1, "leave_zone")] and h.recent(2) == []


def test_the_legend_has_a_swatch_for_every_state_colour_the_scene_uses():
    page = legend_html()
    for state, (r, g, b) in STATE_COLOURS.items():
        assert re.search(rf"background:rgb\({r},{g},{b}\)\"></span>{state}</span>", page), state
    assert "comm chain" in page and "believes" in page


def test_a_click_on_a_robot_in_the_scene_opens_its_panel_and_its_buttons_act(run_id):
    """The scene's click path as the browser takes it: a SceneNodeClickMessage for the robots'
    batched mesh, instance 1 (robot 2), on a real client's websocket."""
    config = RunConfig(robots=2, clock="realtime", maintenance="operator", run_id=run_id)
    session = zenoh.open(in_memory_config())
    world = WorldNode(session, config, agent_wait_s=0.5)
    thread = threading.Thread(target=world.run, daemon=True)
    thread.start()
    port = free_port()
    app = DashboardApp(session, run_id, port=port)
    browser = None
    try:
        assert _wait(lambda: app.inspect is not None)
        browser = FakeBrowser(port)
        assert _wait(lambda: len(app.inspect._clients) == 1), "the client got no inspect panel"
        ((client_id, panel),) = app.inspect._clients.items()
        assert panel.body.content == HINT and panel.choose.value == "none"
        browser._send(vm.SceneNodeClickMessage(
            name="/robots", instance_index=1, ray_origin=(0.0, 0.0, 5.0),
            ray_direction=(0.0, 0.0, -1.0), screen_pos=(0.5, 0.5), modifier=None))  # fmt: skip
        assert _wait(lambda: app.inspect.selected(client_id) == 2), "the click chose no robot"
        assert _wait(lambda: panel.body.content.startswith("**R2**")), panel.body.content
        assert panel.choose.value == "R2"  # the dropdown follows the click
        assert "| motor | 0.00 |" in panel.body.content
        # loopback: every client is the operator; robot 2's recall button, as the panel's own
        assert _wait(lambda: panel.recall.visible and panel.recall.label == "Recall R2")
        assert not panel.service.visible  # robot 2 is not waiting
        browser.set(panel.recall, value=True)
        assert app.bus.wait_for(lambda s: s.run is not None and s.run.recalled == [2], 10.0)
        assert _wait(lambda: panel.recall.label == "Release R2")
        browser.set(panel.choose, value="R1")  # the dropdown: the other robot
        assert _wait(lambda: panel.body.content.startswith("**R1**"))
        assert _wait(lambda: panel.recall.label == "Recall R1")
    finally:
        if browser is not None:
            browser.close()
        world.stop()
        thread.join(timeout=5.0)
        app.stop()
        world.close()
        session.close()
