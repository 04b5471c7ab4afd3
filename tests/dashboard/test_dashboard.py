"""The dashboard reads the bus (store, scene, page); `swarm-twin up` leaves nothing behind."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import msgspec
import numpy as np
import pytest
import viser
import websockets.sync.client as wsc
import zenoh
from viser import _messages as vm

from dashboard.app import DashboardApp
from dashboard.bus import Bus
from dashboard.operator import is_loopback, token_ok
from dashboard.panels import panel_state, pfddr_table, robot_table, waiting_robots
from dashboard.scene import STATE_COLOURS, SwarmScene, comm_chain_segments
from robot_agent.node import AgentNode
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.site import layout
from twin.protocol.transport import free_port, free_tcp_endpoint, in_memory_config, zenoh_config
from twin.protocol.wire import AgentState, WorldState
from twin.world.node import WorldNode

ROOT = Path(__file__).resolve().parents[2]


def _get(url: str) -> int:
    with urllib.request.urlopen(url, timeout=5.0) as r:
        return r.status


def _agent_state(robot: int, hops: int, localised: bool = True) -> AgentState:
    return AgentState(
        tick=0,
        t=0.0,
        robot=robot,
        state="to_face",
        x=0.0,
        y=0.0,
        heading_rad=0.0,
        localised=localised,
        hops=hops,
        battery=1.0,
        payload=0.0,
        flags=[],
        pfddr=True,
        medians={"a": 0.5},
        thresholds={"a": 0.4},
        fill={"a": 3},
    )


def test_the_robot_table_shows_an_agent_the_world_lost():
    """Issue 12: a lost agent (killed, frozen, cut off) showed as normal, its last state."""
    from dashboard.bus import Snapshot
    from twin.protocol.wire import WorldState

    rows = [
        {"id": 1, "alive": True, "responsive": True, "battery": 0.9},
        {"id": 2, "alive": True, "responsive": False, "battery": 0.8},
        {"id": 3, "alive": False, "responsive": False, "battery": 0.0},
    ]
    world = WorldState(tick=0, t=0.0, robots=rows, soil_face_x=[], soil_face_mass=[], metrics={})
    snap = Snapshot(
        world=world,
        agents={r: _agent_state(r, 1) for r in (1, 2, 3)},
        run=None,
        events=[],
        replies={},
        version=1,
        agent_age_s={1: 0.1, 2: 12.0, 3: 0.1},
    )
    table = robot_table(snap, 3).splitlines()
    assert "| 1 | to_face |" in table[2]
    assert "| 2 | **agent lost** (last: to_face, 12 s ago) |" in table[3]
    assert "| 3 | **dead** |" in table[4]
    # alive in the world's eyes, but no state for over 0.5 s: late, with the age
    snap.agent_age_s[1] = 1.26
    assert "| 1 | **late** 1.3 s (last: to_face) |" in robot_table(snap, 3).splitlines()[2]


def test_the_run_line_shows_the_speed_asked_and_the_speed_reached():
    """Issue 17: asked for 50x, the header said 50x while the world reached about 10x."""
    from dashboard.bus import Store
    from dashboard.panels import run_text

    store = Store()
    store.pace.extend([(100.0, 10.0), (101.0, 14.0), (102.5, 19.5)])  # (wall, simulated)
    snap = store.snapshot()
    assert snap.achieved_speed == pytest.approx(3.8)
    text = run_text(snap, RunConfig(clock="realtime", speed=50.0))
    assert "50× asked, 3.8× reached" in text
    store.pace.clear()
    store.pace.extend([(100.0, 10.0), (100.5, 12.0)])  # under a second: no figure yet
    assert store.snapshot().achieved_speed is None
    assert "50× ·" in run_text(store.snapshot(), RunConfig(clock="realtime", speed=50.0))


def test_comm_chain_links_towards_the_beacon():
    xy = np.array([[1.0, 0.0], [2.0, 0.0], [9.0, 0.0]])
    agents = {1: _agent_state(1, 1), 2: _agent_state(2, 2), 3: _agent_state(3, 0, False)}
    pts, cols = comm_chain_segments(xy, np.full(3, 2.5), np.ones(3, bool), agents)
    assert pts.shape == (3, 2, 3) and cols.shape == (3, 2, 3)
    assert np.allclose(pts[0, 1, :2], (0.0, 0.0))  # robot 1 sees the beacon
    assert np.allclose(pts[1, 1, :2], (1.0, 0.0))  # robot 2 through robot 1
    assert np.allclose(pts[2, 0], pts[2, 1])  # robot 3 reaches nobody: no link
    assert tuple(cols[2, 0]) != tuple(cols[0, 0])  # and shows broken


def test_dashboard_reads_the_bus(run_id):
    config = RunConfig(
        scenario="combined",
        robots=2,
        clock="realtime",
        speed=5.0,
        maintenance="operator",
        duration=600.0,
        seed=3,
        run_id=run_id,
    )
    session = zenoh.open(in_memory_config())
    world = WorldNode(session, config, agent_wait_s=10.0)
    agents = [AgentNode(session, r, config) for r in (1, 2)]
    threads = [threading.Thread(target=world.run, daemon=True)]
    threads += [threading.Thread(target=a.run, daemon=True) for a in agents]
    app = DashboardApp(session, run_id, port=free_port())
    try:
        for t in threads:
            t.start()
        ok = app.bus.wait_for(
            lambda s: s.world is not None and len(s.world.robots) == 2 and set(s.agents) == {1, 2},
            timeout_s=15.0,
        )
        assert ok, "no WorldState / AgentState for both robots"
        deadline = time.monotonic() + 5.0
        while app.scene is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert app.scene is not None
        # the scene exists before the rest of the page is built and its first refresh drawn
        # (a loaded machine can take longer than any fixed pause): wait for that refresh
        _wait(lambda: app.plots is not None and np.any(app.scene.robots.batched_positions != 0.0))
        nodes = app.server.scene._handle_from_node_name
        assert "/robots" in nodes and "/soil" in nodes and "/comm_chain" in nodes
        assert app.scene.robots.batched_positions.shape == (2, 3)
        assert np.any(app.scene.robots.batched_positions != 0.0)
        assert _get(app.url + "/") == 200
        assert app.plots is not None
        assert app.bus.wait_for(lambda s: len(app.plots._t) >= 2, timeout_s=5.0)
        snap = app.bus.store.snapshot()
        assert "| 1 |" in robot_table(snap, 2) and "| 2 |" in robot_table(snap, 2)
        assert "R1" in pfddr_table(snap, 2)
        assert waiting_robots(snap) == set()
        app.bus.request_maintain(1)  # robot 1 is not waiting: the world refuses, with a reason
        assert app.bus.wait_for(lambda s: 1 in s.replies, timeout_s=10.0)
        answer = app.bus.store.snapshot().replies[1]
        assert not answer.ok and answer.reason
        assert app.operator is not None and not app.require_token
        # a control command: its answer reaches the caller and the log; RunInfo shows the recall
        answers = []
        app.bus.request_control("recall", answers.append, robot=2, on=True)
        assert app.bus.wait_for(lambda s: answers and s.run is not None and s.run.recalled == [2],
                                timeout_s=10.0)  # fmt: skip
        assert answers[0].ok and answers[0].reason == "robot 2 recalled"
        snap = app.bus.store.snapshot()
        assert snap.commands[-1][0] == "recall robot 2"
        state = panel_state(snap, set())
        assert state.recalled == {2} and not state.demo and not state.auto
        app.bus.request_control("degrade", answers.append, robot=1, subsystem="sensor", value=0.2)
        assert app.bus.wait_for(lambda s: len(answers) == 2, timeout_s=10.0)
        assert not answers[1].ok and "demo mode is off" in answers[1].reason
    finally:
        world.stop()
        for a in agents:
            a.stop()
        for t in threads:
            t.join(timeout=5.0)
        app.stop()
        world.close()
        for a in agents:
            a.close()
        session.close()


def _agent_pids(parent: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid,ppid,pgid,args"], capture_output=True, text=True)
    pids = []
    for line in out.stdout.splitlines()[1:]:
        pid, ppid, pgid, args = line.split(None, 3)
        if "robot_agent" in args and (int(ppid) == parent or int(pgid) == parent):
            pids.append(int(pid))
    return pids


def test_up_serves_the_dashboard_and_cleans_up():
    port = free_port()
    endpoint = free_tcp_endpoint()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "up",
            "--port",
            str(port),
            "--robots",
            "2",
            "--listen",
            endpoint,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        start_new_session=True,
    )
    try:
        url = None
        deadline = time.monotonic() + 60.0
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"dashboard: (http://\S+)", line)
            url = m.group(1) if m else None
        assert url == f"http://127.0.0.1:{port}", "no dashboard URL printed"
        assert _get(url + "/") == 200
        deadline = time.monotonic() + 20.0
        while len(_agent_pids(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(_agent_pids(proc.pid)) == 2
        # another dashboard attaches over the twin's router (what `swarm-twin dashboard` does)
        with zenoh.open(zenoh_config(mode="client", connect=[endpoint])) as client:
            bus = Bus(client, "default")
            try:
                assert bus.wait_for(lambda s: s.world is not None and s.run is not None, 20.0)
            finally:
                bus.close()
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=20.0) is not None
        time.sleep(0.5)
        assert _agent_pids(proc.pid) == []
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _world_state(face_x: list[float], robots: int) -> WorldState:
    dc = {"sensor": 0.0, "motor_left": 0.0, "motor_right": 0.0, "excavation": 0.0}
    return WorldState(
        tick=10,
        t=0.1,
        robots=[
            {
                "id": r,
                "x": 0.5 * r,
                "y": 0.0,
                "heading_rad": 0.3,
                "battery": 0.9,
                "payload": 0.0,
                "alive": r != 2,
                "responsive": r != 3,
                "range_m": 2.5,
                "in_zone": False,
                "dc": dc,
                "maintenance": [],
                "waiting_operator": r == 1,
            }
            for r in range(1, robots + 1)
        ],  # fmt: skip
        soil_face_x=face_x,
        soil_face_mass=[1.0] * len(face_x),
        metrics={"blocks_excavated": 3},
    )


def test_scene_hides_dug_blocks_and_marks_the_dead_and_the_lost():
    lay = layout(3)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = SwarmScene(server, lay, 3)
        face = [lay.x_soil] * lay.n_rows
        face[0] += 2 * P.BLOCK_SIZE  # two blocks dug in row 0, one in row 1
        face[1] += P.BLOCK_SIZE
        agents = {1: _agent_state(1, 1), 3: _agent_state(3, 2)}
        scene.update(_world_state(face, 3), agents)
        gone = np.all(scene.soil.batched_scales < 1e-3, axis=1)
        assert gone.sum() == 3 and len(gone) == lay.n_rows * lay.n_cols
        colours = scene.robots.batched_colors
        assert tuple(colours[1]) == STATE_COLOURS["dead"]
        assert tuple(colours[0]) == STATE_COLOURS["to_face"]
        assert tuple(colours[2]) == STATE_COLOURS["agent_lost"]  # greyed, and labelled
        assert "dead" in scene.labels[1].text and "waiting" in scene.labels[0].text
        assert "agent lost" in scene.labels[2].text
        assert scene.ranges.visible is False  # off until the "sensing ranges" box is ticked
        scene.show_ranges(True)  # (drawn at once, where the robots last were)
        scales = scene.ranges.batched_scales  # the sensing ring: its radius is the range
        assert scales.shape == (3, 3) and abs(scales[0, 0] - 2.5) < 1e-6
        assert scales[1, 0] < 1e-3  # the dead robot's ring vanishes
    finally:
        server.stop()


class FakeBrowser:
    """A websocket client speaking just enough of viser's protocol to count as a client."""

    def __init__(self, port: int):
        self.ws = wsc.connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"]
        )
        self._send(
            vm.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 3.0), fov=1.0, near=0.01,
                far=100.0, image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )  # fmt: skip
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _send(self, msg) -> None:
        d = msg.as_serializable_dict()
        d["type"] = type(msg).__name__
        self.ws.send(msgspec.msgpack.encode(d))

    def _drain(self) -> None:
        with contextlib.suppress(Exception):
            while True:
                self.ws.recv()

    def set(self, handle, **updates) -> None:
        self._send(vm.GuiUpdateMessage(uuid=handle._impl.uuid, updates=updates))

    def close(self) -> None:
        self.ws.close()


def _wait(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_operator_controls_need_the_token_off_loopback(run_id):
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and not is_loopback("0.0.0.0")
    assert token_ok("s3cret", "s3cret")
    assert not token_ok("s3cre", "s3cret") and not token_ok("", "")
    config = RunConfig(robots=1, clock="realtime", maintenance="operator", run_id=run_id)
    session = zenoh.open(in_memory_config())
    world = WorldNode(session, config, agent_wait_s=0.5)
    thread = threading.Thread(target=world.run, daemon=True)
    thread.start()
    port = free_port()
    app = DashboardApp(session, run_id, port=port, require_token=True, token="s3cret")
    browser = None
    try:
        assert app.bus.token == "s3cret"  # sent to the world with each command
        assert _wait(lambda: app.operator is not None)
        browser = FakeBrowser(port)
        assert _wait(lambda: len(app.operator.logins) == 1), "the client got no login"
        ((client_id, (field, button, note)),) = app.operator.logins.items()
        assert not app.operator.may_act(client_id)
        browser.set(field, value="guess")
        time.sleep(0.2)
        browser.set(button, value=True)
        assert _wait(lambda: "wrong" in note.content)
        assert not app.operator.may_act(client_id)
        browser.set(field, value="s3cret")
        time.sleep(0.2)
        browser.set(button, value=True)
        assert _wait(lambda: app.operator.may_act(client_id)), "the right token did not unlock"
    finally:
        if browser is not None:
            browser.close()
        world.stop()
        thread.join(timeout=5.0)
        app.stop()
        world.close()
        session.close()


def test_up_defaults_are_the_issues():
    from twin.launch.cli import build_parser

    args = build_parser().parse_args(["up"])
    assert (args.robots, args.scenario, args.speed) == (5, "combined", 1.0)
    assert (args.host, args.port, args.demo, args.token) == ("127.0.0.1", 8080, False, "")
    assert build_parser().parse_args(["up", "--demo"]).demo
