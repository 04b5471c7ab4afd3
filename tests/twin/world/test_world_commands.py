"""Operator commands: the World's command methods, and ControlCommand over a real zenoh bus."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from tests.helpers import WorldClock, act, world
from tests.helpers import run_world as run
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config
from twin.protocol.wire import (
    CommandReply,
    ControlCommand,
    Event,
    Keys,
    RunInfo,
    WorldState,
    decode,
)
from twin.world.node import WorldNode

# --- the pure world --------------------------------------------------------------------------


def test_recall_reaches_the_robots_frame_and_is_withdrawn():
    w = world(robots=2)
    assert w.step({})[1].recall is False
    assert w.set_recall(2, True) == (True, "robot 2 recalled")
    frames = w.step({})
    assert frames[2].recall and not frames[1].recall
    assert w.set_recall(2, False) == (True, "robot 2 released")
    assert not w.step({})[2].recall
    assert w.set_recall(3, True) == (False, "unknown robot 3 (robots are 1..2)")
    w.reset()
    assert w.recall == [False, False]  # a reset forgets recalls


def test_maintenance_mode_switch_services_a_waiting_robot():
    w = world(robots=1, maintenance="operator")
    assert w.maintenance_mode == "operator"
    w.degradation.dc[0][0] = 0.3
    frames = run(w, {1: act(1, request=["sensor"])}, 5)
    assert frames[1].waiting_operator and frames[1].maintenance == []
    assert w.set_maintenance_mode("auto") == (True, "maintenance auto")
    frames = w.step({1: act(1, request=["sensor"])})
    assert frames[1].maintenance == ["sensor"] and not frames[1].waiting_operator
    ok, reason = w.set_maintenance_mode("sometimes")
    assert not ok and "auto or operator" in reason
    assert w.maintenance_mode == "auto"


def test_inject_degradation_raises_dc_capped_and_validated():
    w = world(robots=2)
    assert w.inject_degradation(1, "sensor", 0.3) == (True, "robot 1 sensor dc now 0.30")
    assert w.degradation.dc[0] == [0.3, 0.0, 0.0, 0.0]
    ok, _ = w.inject_degradation(1, "motor", 0.2)
    assert ok and w.degradation.dc[0][1:3] == [0.2, 0.2]
    ok, _ = w.inject_degradation(2, "motor_right", 0.9)
    ok2, reason = w.inject_degradation(2, "motor_right", 0.9)
    assert ok and ok2 and w.degradation.dc[1][2] == 1.0 and "1.00" in reason
    assert w.world_state().robots[0]["dc"]["sensor"] == pytest.approx(0.3)
    assert not w.inject_degradation(3, "sensor", 0.1)[0]
    ok, reason = w.inject_degradation(1, "wheels", 0.1)
    assert not ok and "unknown subsystem" in reason
    ok, reason = w.inject_degradation(1, "sensor", 0.0)
    assert not ok and "(0, 1]" in reason
    w.alive[1] = False
    assert w.inject_degradation(2, "sensor", 0.1) == (False, "robot 2 is depleted")
    assert w.set_recall(2, True) == (False, "robot 2 is depleted")


# --- the world node: ControlCommand on world/cmd/control -------------------------------------


class Operator:
    """An operator client on the bus: sends commands, watches RunInfo, WorldState and events."""

    def __init__(self, session: zenoh.Session, keys: Keys, token: str = ""):
        self.session, self.keys, self.token = session, keys, token
        self.lock = threading.Lock()
        self.run: RunInfo | None = None
        self.world: WorldState | None = None
        self.events: list[Event] = []
        self.subs = [
            session.declare_subscriber(keys.world_run, self._on_run),
            session.declare_subscriber(keys.world_state, self._on_world),
            session.declare_subscriber(keys.world_events, self._on_event),
        ]

    def _on_run(self, s):
        with self.lock:
            self.run = decode(RunInfo, s.payload.to_bytes())

    def _on_world(self, s):
        with self.lock:
            self.world = decode(WorldState, s.payload.to_bytes())

    def _on_event(self, s):
        with self.lock:
            self.events.append(decode(Event, s.payload.to_bytes()))

    def send(self, action: str, **kw) -> CommandReply:
        cmd = ControlCommand(action=action, token=kw.pop("token", self.token), **kw)
        for reply in self.session.get(
            self.keys.cmd_control, payload=cmd.to_msgpack(), timeout=10.0
        ):
            if reply.ok is not None:
                return decode(CommandReply, reply.ok.payload.to_bytes())
        raise AssertionError(f"no reply to {action}")

    def wait(self, predicate, timeout_s: float = 15.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if predicate(self):
                    return True
            time.sleep(0.02)
        return False

    def close(self):
        for s in self.subs:
            s.undeclare()


@pytest.fixture
def node(run_id):
    """A realtime world of 2 robots (no agents: its robots hold still) on an in-memory bus."""
    config = RunConfig(robots=2, clock="realtime", speed=2.0, maintenance="operator",
                       duration=3600.0, seed=4, run_id=run_id)  # fmt: skip
    session = zenoh.open(in_memory_config())
    made = []

    def make(**kw):
        w = WorldNode(session, config, agent_wait_s=0.2, **kw)
        t = threading.Thread(target=w.run, daemon=True)
        t.start()
        op = Operator(session, w.keys, kw.get("operator_token", ""))
        made.append((w, t, op))
        assert op.wait(lambda o: o.run is not None and o.run.status == "running")
        return w, op

    yield make
    for w, t, op in made:
        op.close()
        w.stop()
        t.join(timeout=5.0)
        w.close()
    session.close()


def test_pause_holds_the_clock_resume_does_not_sprint(node, monkeypatch):
    w, op = node()
    clock = WorldClock(monkeypatch)
    assert op.send("pause").ok
    assert op.wait(lambda o: o.run.status == "paused")
    t0 = w.world.t
    time.sleep(0.5)
    assert w.world.t == t0  # held
    assert op.send("pause").reason == "already paused"
    clock.advance(100.0)  # a long pause on the world's clock: 200 s of ticks to sprint through
    assert op.send("resume").ok
    v0 = clock.now
    assert op.wait(lambda o: o.run.status == "running")
    assert op.wait(lambda o: w.world.t >= t0 + 1.0)
    ran, on_clock = w.world.t - t0, clock.now - v0
    # 2x its clock (give or take the tick running as it was read), however long it was paused
    assert ran <= 2.0 * on_clock + 2 * P.DT, (
        f"resumed: {ran:.2f} sim-s in {on_clock:.3f} s of its clock: sprinting after the pause"
    )
    kinds = [(e.kind, e.detail.split(":")[0]) for e in op.events]
    assert ("command_accepted", "pause") in kinds and ("command_accepted", "resume") in kinds


def test_speed_recall_maintenance_reset_and_refusals(node, monkeypatch):
    w, op = node()
    clock = WorldClock(monkeypatch)
    r = op.send("speed", value=100.0)
    assert not r.ok and "[0.1, 50]" in r.reason
    assert op.send("speed", value=8.0).ok
    assert op.wait(lambda o: o.run.config["speed"] == 8.0)
    t0, v0 = w.world.t, clock.now
    assert op.wait(lambda o: w.world.t >= t0 + 2.0)
    ran, on_clock = w.world.t - t0, clock.now - v0
    # 8x its clock, not the 2x it started at (give or take a tick at either end)
    assert abs(ran - 8.0 * on_clock) <= 3 * P.DT, f"{ran:.2f} sim-s in {on_clock:.3f} s"
    assert op.send("recall", robot=2, on=True).ok
    assert op.wait(lambda o: o.run.recalled == [2])
    assert not op.send("recall", robot=7, on=True).ok
    assert op.send("auto_maintenance", on=True).ok
    assert op.wait(lambda o: o.run.config["maintenance"] == "auto")
    assert w.world.maintenance_mode == "auto"
    r = op.send("degrade", robot=1, subsystem="sensor", value=0.5)
    assert not r.ok and "demo mode is off" in r.reason
    assert op.wait(lambda o: any(e.kind == "command_refused" and "degrade" in e.detail
                                 for e in o.events))  # fmt: skip
    assert op.wait(lambda o: o.world is not None and o.world.t > 2.0)
    assert op.send("reset", seed=11).ok
    assert op.wait(lambda o: o.run.config["seed"] == 11 and o.world.t < 1.0)
    assert w.world.seed == 11 and w.world.recall == [False, False]
    assert op.wait(lambda o: o.run.recalled == [])


def test_demo_degrade_and_the_token(node):
    w, op = node(demo=True, operator_token="s3cret")
    assert op.wait(lambda o: o.run.demo)
    r = op.send("degrade", robot=1, subsystem="motor", value=0.4, token="guess")
    assert not r.ok and "bad operator token" in r.reason
    assert op.send("degrade", robot=1, subsystem="motor", value=0.4).ok
    assert op.wait(lambda o: o.world is not None and o.world.robots[0]["dc"]["motor_left"] >= 0.4)
    assert not op.send("degrade", robot=1, subsystem="motor", value=2.0).ok
    # a malformed command is refused with the field named, and the world goes on
    replies = list(op.session.get(w.keys.cmd_control, payload=b"\x81\xa1v\x01", timeout=5.0))
    bad = [decode(CommandReply, r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    assert len(bad) == 1 and not bad[0].ok and "ControlCommand.action" in bad[0].reason


def test_a_session_closed_under_the_running_world_ends_its_loop_quietly():
    """The owner closes the bus without waiting for ``close()`` (a fixture's teardown, a
    process shutting down): the stepping thread ends with the results so far, no traceback."""
    session = zenoh.open(in_memory_config())
    node = WorldNode(
        session, RunConfig(robots=1, duration=600.0, clock="realtime", speed=1.0), agent_wait_s=0.0
    )
    caught: list[BaseException] = []
    out: dict = {}

    def run():
        try:
            out.update(node.run())
        except BaseException as e:  # noqa: BLE001 - what the thread would have died of
            caught.append(e)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    deadline = time.monotonic() + 30.0
    while node.world.tick < 20 and time.monotonic() < deadline:
        time.sleep(0.01)
    session.close()
    t.join(timeout=30.0)
    assert not t.is_alive() and not caught, caught
    assert 0.0 < out["sim_time_s"] < 600.0


def test_the_world_knows_which_agents_never_joined_its_run(node):
    """``never_joined`` (what ``up`` stops on): a robot whose agent joined once, even if lost
    since, is the run's to handle; one that never joined is a part that failed to start."""
    w, op = node()  # agent_wait_s 0.2: it started without either agent
    assert w.status == "running" and w.never_joined() == [1, 2]
    token = op.session.liveliness().declare_token(w.keys.alive_robot(2))
    assert op.wait(lambda o: w.never_joined() == [1])
    token.undeclare()
    time.sleep(0.3)
    assert w.never_joined() == [1]  # lost again, but it had joined
