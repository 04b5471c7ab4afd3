"""Process faults: a killed agent is noticed at once, a frozen one within the lease; the lockstep
world goes on without them, and a thawed agent rejoins."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import pytest
import zenoh

from twin.launch.runner import spawn_agents, stop_processes
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.protocol.wire import AgentState, Event, Keys, RunInfo, WorldState, decode
from twin.world.node import WorldNode


@dataclass
class Live:
    """A run under test: ``events[(kind, robot)]`` is the monotonic time the world first
    announced it; ``states`` the world states seen ``(time, tick, {robot: row})``;
    ``agent_states[robot]`` the AgentStates seen; ``finish()`` waits for the run's end and
    returns its results (or None)."""

    procs: list
    events: dict
    finish: Any
    node: Any
    states: list = field(default_factory=list)
    agent_states: dict = field(default_factory=dict)

    def wait_event(self, kind: str, robot: int, after: float = 0.0, timeout: float = 60.0):
        """Monotonic time of the first ``kind`` event about ``robot`` at or after ``after``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, k, r in list(self.event_log):
                if k == kind and r == robot and t >= after:
                    return t
            time.sleep(0.005)
        raise AssertionError(f"no {kind} event for robot {robot} within {timeout} s")

    event_log: list = field(default_factory=list)


@contextlib.contextmanager
def live_run(config: RunConfig, start_tick: int):
    """World here, agents as processes; yields a :class:`Live` once the run reaches
    ``start_tick``."""
    endpoint = free_tcp_endpoint()
    procs = spawn_agents(config, endpoint)
    events: dict[tuple[str, int], float] = {}
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(session, config)
            keys = Keys(config.run_id)
            box: dict = {}
            t = threading.Thread(target=lambda: box.update(result=node.run()), daemon=True)

            def finish():
                t.join(timeout=180)
                return box.get("result")

            live = Live(procs, events, finish, node)
            live.endpoint = endpoint

            def on_event(sample):
                ev = decode(Event, sample.payload.to_bytes())
                now = time.monotonic()
                events.setdefault((ev.kind, ev.robot), now)
                live.event_log.append((now, ev.kind, ev.robot))

            def on_state(sample):
                ws = decode(WorldState, sample.payload.to_bytes())
                live.states.append(
                    (time.monotonic(), ws.tick, {row["id"]: row for row in ws.robots})
                )

            def on_agent(sample):
                robot = keys.robot_id(str(sample.key_expr))
                msg = decode(AgentState, sample.payload.to_bytes(), robot=robot)
                live.agent_states.setdefault(robot, []).append((time.monotonic(), msg))

            subs = [
                session.declare_subscriber(keys.world_events, on_event),
                session.declare_subscriber(keys.world_state, on_state),
                session.declare_subscriber(keys.all_robots("state"), on_agent),
            ]
            t.start()
            try:
                while node.world.tick < start_tick and t.is_alive():
                    time.sleep(0.01)
                yield live
            finally:
                node.close()
                for sub in subs:
                    sub.undeclare()
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(procs)


# A child of a process that has zenoh open must not run Python between fork and exec (a zenoh
# thread may hold a lock the child then waits for): this launcher sets PR_SET_PDEATHSIG after
# the exec instead, then becomes the real command.
_LAUNCH = (
    "import ctypes, os, signal, sys; "
    "ctypes.CDLL('libc.so.6').prctl(1, signal.SIGTERM); "
    "os.execv(sys.executable, [sys.executable, '-m', 'twin.launch', *sys.argv[1:]])"
)


def spawn_cli(*args: str, log=None) -> subprocess.Popen:
    """``swarm-twin ARGS`` as a process that dies with this one (safe with zenoh open here)."""
    return subprocess.Popen(
        [sys.executable, "-c", _LAUNCH, *args],
        stdin=subprocess.DEVNULL,
        stdout=log or subprocess.DEVNULL,
        stderr=log or subprocess.DEVNULL,
    )


def run_flags(config: RunConfig) -> list[str]:
    """The ``swarm-twin world`` flags of ``config``."""
    out = []
    for name, value in config.to_dict().items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            out.append(flag if value else "--no-" + flag[2:])
        else:
            out += [flag, str(value)]
    return out


@pytest.mark.slow
def test_sigkilled_agent_is_marked_lost_and_the_run_goes_on(run_id):
    config = RunConfig(scenario="ideal", duration=60.0, seed=2, run_id=run_id)
    with live_run(config, start_tick=500) as live:
        killed_at = time.monotonic()
        os.kill(live.procs[2].pid, signal.SIGKILL)  # robot 3
        result = live.finish()
    events = live.events
    assert result is not None, "the world stalled after an agent was killed"
    detect_ms = 1000 * (events[("agent_lost", 3)] - killed_at)
    print(f"killed agent noticed after {detect_ms:.0f} ms")
    assert detect_ms < 100  # the link closes with the process: no need to wait for the lease
    assert result["ticks"] == 6000
    others = [r for r in result["robots"] if r["id"] != 3]
    assert sum(r["blocks"] for r in others) > 0  # the others carried on
    # the world marks the body unresponsive and it stops where it is
    after = [rows[3] for t, _, rows in live.states if t > events[("agent_lost", 3)] + 0.05]
    assert after and not any(row["responsive"] for row in after)
    moved = max(math.dist((a["x"], a["y"]), (after[0]["x"], after[0]["y"])) for a in after)
    print(f"unresponsive body moved {1000 * moved:.1f} mm in {len(after)} states")
    assert moved < 0.01


@pytest.mark.slow
def test_frozen_agent_is_lost_within_the_lease_and_rejoins(run_id):
    """SIGSTOP: lost within the 1 s lease; the lockstep clock holds for it LOST_HOLD_S, then
    the world goes on without it; SIGCONT: it rejoins and acts."""
    from twin.world.node_lockstep import LOST_HOLD_S

    config = RunConfig(scenario="ideal", duration=30.0, seed=2, run_id=run_id)
    with live_run(config, start_tick=300) as live:
        procs, events, finish, node = live.procs, live.events, live.finish, live.node
        os.kill(procs[1].pid, signal.SIGSTOP)  # robot 2
        stopped_at = time.monotonic()
        while ("agent_lost", 2) not in events and time.monotonic() - stopped_at < 10:
            time.sleep(0.01)
        tick_when_lost = node.world.tick
        time.sleep(LOST_HOLD_S + 1.0)
        tick_after_hold = node.world.tick
        os.kill(procs[1].pid, signal.SIGCONT)
        result = finish()
    lost_ms = 1000 * (events[("agent_lost", 2)] - stopped_at)
    print(f"frozen agent lost after {lost_ms:.0f} ms")
    assert lost_ms < 2500  # lease 1 s, plus the keep-alive period and scheduling
    assert ("agent_rejoined", 2) in events
    assert result is not None and result["ticks"] == 3000
    assert tick_after_hold > tick_when_lost + 10  # after the hold, the world went on


@pytest.mark.slow
def test_restarted_agent_rejoins_relocalises_and_resumes_work(run_id):
    """SIGKILL robot 1's agent, start a new ``swarm-twin agent --id 1``: the world announces it
    rejoined, its AgentState says localised again and its robot moves again."""
    # robot 1 leaves the zone first, so it has work to resume at once; half a minute is plenty
    # (it moves again within 3 simulated seconds of rejoining) and on a starved machine, where
    # lockstep with agent processes runs below real time, the run still ends within the test
    config = RunConfig(scenario="ideal", duration=30.0, seed=2, run_id=run_id)
    ticks = round(config.duration / P.DT)
    with live_run(config, start_tick=500) as live:
        killed_at = time.monotonic()
        os.kill(live.procs[0].pid, signal.SIGKILL)
        lost_at = live.wait_event("agent_lost", 1, after=killed_at)
        started_at = time.monotonic()
        live.procs.append(
            spawn_cli(
                "agent",
                "--id",
                "1",
                "--run-id",
                run_id,
                "--mode",
                "client",
                "--connect",
                live.endpoint,
            )
        )
        rejoined_at = live.wait_event("agent_rejoined", 1, after=started_at)
        deadline = time.monotonic() + 120
        localised = moved = None
        while time.monotonic() < deadline and not (localised and moved):
            time.sleep(0.05)
            mine = [(t, m) for t, m in live.agent_states.get(1, []) if t > rejoined_at]
            localised = localised or next((t for t, m in mine if m.localised), None)
            rows = [(t, rows[1]) for t, _, rows in live.states if t > rejoined_at]
            if rows:
                x0, y0 = rows[0][1]["x"], rows[0][1]["y"]
                moved = moved or next(
                    (t for t, r in rows if math.dist((r["x"], r["y"]), (x0, y0)) > 0.05), None
                )
        tick_rejoined = live.node.world.tick
        result = live.finish()
    states_after = [m.state for t, m in live.agent_states.get(1, []) if t > rejoined_at]
    print(
        f"agent 1 lost {1000 * (lost_at - killed_at):.0f} ms after SIGKILL; new process "
        f"rejoined {rejoined_at - started_at:.2f} s after its start, localised "
        f"{(localised or 0) - rejoined_at:.2f} s and moving {(moved or 0) - rejoined_at:.2f} s "
        f"later; states after: {sorted(set(states_after))}"
    )
    assert localised is not None, "the restarted agent never reported itself localised"
    assert moved is not None, "robot 1 never moved after its agent rejoined"
    assert result is not None and result["ticks"] == ticks
    assert tick_rejoined < ticks
    assert set(states_after) - {"lost", "dead"}  # it works again, not just stands


class Observer:
    """A client session on the router: the run's info and events as seen from outside."""

    def __init__(self, endpoint: str, run_id: str):
        keys = Keys(run_id)
        self.runs: list[tuple[float, RunInfo]] = []
        self.event_log: list[tuple[float, str, int]] = []
        self.session = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))

        def on_run(sample):
            self.runs.append((time.monotonic(), decode(RunInfo, sample.payload.to_bytes())))

        def on_event(sample):
            ev = decode(Event, sample.payload.to_bytes())
            self.event_log.append((time.monotonic(), ev.kind, ev.robot))

        self.states: list[tuple[float, int, set[int]]] = []  # (time, tick, responsive robots)

        def on_state(sample):
            ws = decode(WorldState, sample.payload.to_bytes())
            up = {row["id"] for row in ws.robots if row["responsive"]}
            self.states.append((time.monotonic(), ws.tick, up))

        self.subs = [
            self.session.declare_subscriber(keys.world_run, on_run),
            self.session.declare_subscriber(keys.world_events, on_event),
            self.session.declare_subscriber(keys.world_state, on_state),
        ]

    def tick(self) -> int:
        return self.runs[-1][1].tick if self.runs else -1

    def wait_tick(self, tick: int, timeout: float = 120.0, after: float = 0.0) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, info in list(self.runs):
                if t >= after and info.tick >= tick:
                    return t
            time.sleep(0.01)
        raise AssertionError(f"the run never reached tick {tick} (last {self.tick()})")

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.session.close()


def _wait_listening(endpoint: str, timeout: float = 60.0) -> float:
    import socket

    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection((host, int(port)), timeout=0.2).close()
            return time.monotonic()
        except OSError:
            time.sleep(0.02)
    raise AssertionError(f"nothing listens on {endpoint}")


@contextlib.contextmanager
def routed(config: RunConfig, tmp_path):
    """Multi-host on loopback: a ``swarm-twin router`` process, one agent process per robot and
    an observer, all its clients. Yields ``(endpoint, procs, observer, log)``."""
    endpoint = free_tcp_endpoint()
    log = open(tmp_path / "processes.log", "wb")
    procs = {"router": spawn_cli("router", "-l", endpoint, log=log)}
    observer = None
    try:
        _wait_listening(endpoint)
        for r in range(1, config.robots + 1):
            procs[f"agent-{r}"] = spawn_cli(
                "agent",
                "--id",
                str(r),
                "--run-id",
                config.run_id,
                "-m",
                "client",
                "-e",
                endpoint,
                log=log,
            )
        observer = Observer(endpoint, config.run_id)
        yield endpoint, procs, observer, log
    finally:
        if observer is not None:
            observer.close()
        stop_processes(list(procs.values()))
        log.close()


def _results(path) -> dict:
    result = json.loads(path.read_text())
    result.pop("rejected_messages")
    return result


@pytest.mark.slow
def test_world_restarted_under_running_agents(run_id, tmp_path):
    """kill -9 the world mid-run; a new world with the same run id starts from tick 0: the
    agents (separate processes, on a separate router) do not crash, start afresh, and the new
    run completes with the results of a clean run."""
    from twin.experiments.files import dumps_result
    from twin.experiments.lockstep import run_direct

    config = RunConfig(scenario="ideal", duration=20.0, seed=2, run_id=run_id)
    flags = [*run_flags(config), "-m", "client", "--quiet"]
    with routed(config, tmp_path) as (endpoint, procs, observer, log):
        first = tmp_path / "first.json"
        procs["world"] = spawn_cli("world", *flags, "-e", endpoint, "--out", str(first), log=log)
        observer.wait_tick(500)
        os.kill(procs["world"].pid, signal.SIGKILL)
        killed_at = time.monotonic()
        procs["world"].wait()
        time.sleep(1.0)
        crashed = [n for n, p in procs.items() if n != "world" and p.poll() is not None]
        assert not crashed, f"{crashed} died with the world"
        second = tmp_path / "second.json"
        procs["world2"] = spawn_cli("world", *flags, "-e", endpoint, "--out", str(second), log=log)
        assert procs["world2"].wait(timeout=240) == 0
        done_s = time.monotonic() - killed_at
        agents = [p for n, p in procs.items() if n.startswith("agent")]
        for p in agents:  # they leave by themselves once the new run ended
            assert p.wait(timeout=30) == 0
    assert not first.exists()  # the killed world wrote nothing, not even a part
    result = _results(second)
    clean = run_direct(config)
    clean.pop("rejected_messages")
    identical = dumps_result(result) == dumps_result(clean)
    print(
        f"world restarted: new run completed {done_s:.1f} s after the kill; "
        f"results identical to a clean run: {identical}"
    )
    assert result["ticks"] == 2000
    assert identical


@pytest.mark.slow
def test_router_restarted_the_twin_resumes(run_id, tmp_path):
    """kill -9 the router of a multi-host deployment (world, agents and an observer are its
    clients over loopback tcp) and start it again on the same port: everyone reconnects, the
    agents rejoin, the ticks advance again and the run completes."""
    config = RunConfig(
        scenario="ideal", duration=30.0, seed=2, run_id=run_id, clock="realtime", speed=2.0
    )
    flags = [*run_flags(config), "-m", "client", "--quiet"]
    with routed(config, tmp_path) as (endpoint, procs, observer, log):
        out = tmp_path / "result.json"
        procs["world"] = spawn_cli("world", *flags, "-e", endpoint, "--out", str(out), log=log)
        observer.wait_tick(600)
        tick_at_kill = observer.tick()
        os.kill(procs["router"].pid, signal.SIGKILL)
        killed_at = time.monotonic()
        procs["router"].wait()
        time.sleep(0.3)
        procs["router2"] = spawn_cli("router", "-l", endpoint, log=log)
        listening_at = _wait_listening(endpoint)
        heard_at = observer.wait_tick(tick_at_kill + 1, after=listening_at, timeout=60)
        # resumed: the world's own telemetry shows every robot's agent responsive again
        everyone = set(range(1, config.robots + 1))
        deadline = time.monotonic() + 60
        resumed = None
        while resumed is None and time.monotonic() < deadline:
            resumed = next(
                (
                    (t, tick)
                    for t, tick, up in list(observer.states)
                    if t > listening_at and up == everyone
                ),
                None,
            )
            time.sleep(0.02)
        assert procs["world"].wait(timeout=120) == 0
    result = json.loads(out.read_text())
    rejoined = {r for t, kind, r in observer.event_log if kind == "agent_rejoined"}
    print(
        f"router restarted: listening {listening_at - killed_at:.2f} s after the kill; world "
        f"heard again {heard_at - listening_at:.2f} s and all agents responsive "
        f"{(resumed[0] if resumed else float('nan')) - listening_at:.2f} s after it listened "
        f"(rejoin events seen for {sorted(rejoined)})"
    )
    assert resumed is not None, "the agents never became responsive again"
    assert resumed[1] > tick_at_kill
    assert result["ticks"] == 3000


STALLED = """
import ctypes, signal, sys, time
ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)
import zenoh
from twin.protocol.transport import zenoh_config
from twin.protocol.wire import Keys
keys = Keys(sys.argv[2])
seen = [0]
def stall(sample):
    seen[0] += 1
    time.sleep(2.0)  # a dashboard that stopped reading
s = zenoh.open(zenoh_config(mode="client", connect=[sys.argv[1]]))
subs = [s.declare_subscriber(k, stall) for k in sys.argv[3:]]
print("ready", flush=True)
sys.stdin.read()
"""


def _ticks_per_s(config: RunConfig, stalled_keys: list[str] | None) -> float:
    with live_run(config, start_tick=100) as live:
        stalled = None
        if stalled_keys:
            stalled = subprocess.Popen(
                [sys.executable, "-c", STALLED, live.endpoint, config.run_id, *stalled_keys],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
            )
            assert stalled.stdout.readline().strip() == b"ready"
        t0, tick0 = time.monotonic(), live.node.world.tick
        result = live.finish()
        rate = (result["ticks"] - tick0) / (time.monotonic() - t0)
        if stalled is not None:
            assert stalled.poll() is None  # still there, still stalled
            stalled.kill()
            stalled.wait()
    assert result is not None and result["ticks"] == round(config.duration * 100)
    return rate


@pytest.mark.slow
def test_a_stalled_dashboard_does_not_slow_the_world(run_id):
    """A subscriber to the telemetry (world/state, robot/*/state, world/events) whose callback
    sleeps: telemetry is published with congestion control DROP, so the lockstep world keeps
    its pace."""
    config = RunConfig(scenario="ideal", duration=20.0, seed=2, run_id=run_id)
    free = _ticks_per_s(config, None)
    other = config.replace(run_id=run_id + "s")
    keys = Keys(other.run_id)
    stalled = _ticks_per_s(other, [keys.world_state, keys.all_robots("state"), keys.world_events])
    print(
        f"lockstep ticks/s: {free:.0f} alone, {stalled:.0f} with a stalled dashboard "
        f"(ratio {stalled / free:.2f})"
    )
    assert stalled > 0.3 * free
