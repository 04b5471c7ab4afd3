"""World + 5 agents over real zenoh: one in-memory session, loopback sessions, separate processes.

Every transport must give the very same results file as the direct hand-over, bit for bit: the
transport may change, the model never.
"""

from __future__ import annotations

import logging
import math
import random
import sys
import threading
import time

import msgpack
import pytest
import zenoh

from robot_agent.node import AgentNode
from tests.helpers import WorldClock
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.launch.runner import run_in_process, run_multiprocess
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config
from twin.protocol.wire import Act, Keys, MaintainCommand, Peer, SenseFrame
from twin.world.node import WorldNode


def test_direct_runs_are_deterministic(short_config):
    assert dumps_result(run_direct(short_config)) == dumps_result(run_direct(short_config))


def test_different_seeds_differ(short_config):
    a = run_direct(short_config)
    b = run_direct(short_config.replace(seed=short_config.seed + 1))
    assert dumps_result(a) != dumps_result(b)


def test_in_memory_session_matches_direct(short_config):
    assert dumps_result(run_in_process(short_config)) == dumps_result(run_direct(short_config))


def test_loopback_sessions_match_direct(short_config, loopback_pair):
    """World on a router session, each agent on its own client session over tcp/127.0.0.1."""
    router, client, _ = loopback_pair
    node = WorldNode(router, short_config)
    agents: list[AgentNode] = []
    errors: list[BaseException] = []

    def agent_main(robot: int, session: zenoh.Session) -> None:
        try:
            a = AgentNode(session, robot, run_id=short_config.run_id, config_timeout_s=30)
            agents.append(a)
            a.run()
        except BaseException as e:  # surfaced below
            errors.append(e)

    threads = [
        threading.Thread(target=agent_main, args=(r, client()), daemon=True)
        for r in range(1, short_config.robots + 1)
    ]
    for t in threads:
        t.start()
    try:
        result = node.run()
    finally:
        node.close()
        for t in threads:
            t.join(timeout=10)
        for a in agents:
            a.close()
    assert not errors
    assert dumps_result(result) == dumps_result(run_direct(short_config))


@pytest.mark.slow
def test_separate_processes_match_direct_and_each_other(short_config):
    first = run_multiprocess(short_config)
    second = run_multiprocess(short_config)
    direct = run_direct(short_config)
    assert dumps_result(first) == dumps_result(second) == dumps_result(direct)


def test_several_agents_in_one_process_give_the_same_results(short_config):
    """Issue 14, item 4: robots 1-3 in one agent process, 4-5 in another, each agent on its
    own session: the same lockstep results as a process each, and as the direct run."""
    grouped = run_multiprocess(short_config, agents_per_process=3)
    assert dumps_result(grouped) == dumps_result(run_direct(short_config))


def test_an_agent_process_that_dies_before_joining_abandons_all_its_robots(
    short_config, monkeypatch, caplog
):
    """A process of several agents that ends before they joined: the world starts without
    any of them at once, and says so for each."""
    import twin.launch.runner as runner

    real = runner.agents_command

    def command(robots, *args):
        if robots[0] == 1:
            return [sys.executable, "-c", "raise SystemExit(4)"]
        return real(robots, *args)

    monkeypatch.setattr(runner, "agents_command", command)
    with caplog.at_level("WARNING", logger="twin.world"):
        result = run_multiprocess(short_config, agent_wait_s=3600.0, agents_per_process=2)
    assert result["sim_time_s"] == pytest.approx(short_config.duration)
    said = [r.getMessage() for r in caplog.records]
    for robot in (1, 2):
        assert any(f"robot {robot} agent exited with code 4 before it joined" in m for m in said)
    assert not any("robot 3 agent exited" in m for m in said)


def _garbage(keys: Keys, rng: random.Random) -> list[tuple[str, bytes]]:
    """Malformed messages for every key the world and the agents listen to."""
    good_act = Act(
        tick=1,
        robot=2,
        wheel_mps=[0.1, 0.1],
        excavate=False,
        deposit=False,
        charge=False,
        maintenance_request=[],
        localised=True,
        state="to_face",
    )
    act = good_act.to_dict()
    bad_acts = [
        {**act, "wheel_mps": [math.nan, 0.0]},
        {**act, "wheel_mps": [1e9, -1e9]},
        {**act, "wheel_mps": [math.inf, 0.0]},
        {**act, "robot": 3},  # another robot's id on robot 2's key
        {**act, "tick": "1"},
        {**act, "v": 99},
        {**act, "maintenance_request": ["everything"]},
        {k: v for k, v in act.items() if k != "excavate"},
    ]
    peer = Peer(
        tick=0,
        robot=2,
        x=0.0,
        y=0.0,
        heading_rad=0.0,
        localised=True,
        hops=1,
        heard=[1],
        state="to_face",
        flags=[],
        battery=1.0,
    ).to_dict()
    bad_peers = [{**peer, "x": math.nan}, {**peer, "robot": 4}, {**peer, "hops": -1}]
    out: list[tuple[str, bytes]] = []
    for _ in range(20):
        out.append((keys.act(rng.randint(1, 5)), rng.randbytes(rng.randint(0, 200))))
        out.append((keys.sense(rng.randint(1, 5)), rng.randbytes(rng.randint(0, 200))))
        out.append((keys.peer(rng.randint(1, 5)), rng.randbytes(rng.randint(0, 200))))
        out.append((keys.world_run, rng.randbytes(rng.randint(0, 50))))
    for d in bad_acts:
        out.append((keys.act(2), msgpack.packb(d)))
    for d in bad_peers:
        out.append((keys.peer(2), msgpack.packb(d)))
    valid = good_act.to_msgpack()
    out += [(keys.act(2), valid[:cut]) for cut in range(0, len(valid), 7)]
    out += [
        (keys.sense(1), msgpack.packb({"v": 1, "robot": 1})),
        (keys.sense(1), b"\x91" * 5000 + b"\xc0"),
        (keys.act(1), b"\xdd\xff\xff\xff\xff"),
        (keys.world_run, msgpack.packb({"v": 1, "status": "ended"})),
    ]
    return out


def test_garbage_on_every_key_changes_nothing(short_config):
    """Malformed payloads on every key the world and agents listen to: no crash, no change."""
    keys = Keys(short_config.run_id)
    messages = _garbage(keys, random.Random(1))
    stop = threading.Event()
    sent = [0]
    with zenoh.open(in_memory_config()) as session:

        def attack() -> None:
            rng = random.Random(2)
            while not stop.is_set():
                key, payload = rng.choice(messages)
                session.put(key, payload)
                sent[0] += 1
                if sent[0] % 50 == 0:
                    for bad in (b"", b"\xc1", MaintainCommand(robot=9).to_msgpack()):
                        session.get(keys.cmd_maintain, payload=bad, timeout=0.5)
                time.sleep(0.0005)

        attacker = threading.Thread(target=attack, daemon=True)
        attacker.start()
        try:
            result = run_in_process(short_config, session=session)
        finally:
            stop.set()
            attacker.join(timeout=5)
    assert sent[0] > 100
    assert result.pop("rejected_messages") > 0
    clean = run_direct(short_config)
    clean.pop("rejected_messages")
    assert dumps_result(result) == dumps_result(clean)


def test_sense_frames_survive_the_wire(short_config):
    """What the world emits is valid on the wire and round-trips exactly."""
    from twin.world.world import World

    world = World(short_config)
    frames = world.reset()
    for _ in range(300):
        frames = world.step({})
    for frame in frames.values():
        again = SenseFrame.from_msgpack(frame.to_msgpack())
        assert again == frame


def test_operator_maintenance_over_the_bus(run_id):
    """Operator mode: a flagged robot waits in the zone until `maintain` services it."""
    config = RunConfig(
        scenario="motor",
        faulty=1,
        fault_rate=1.0,
        duration=120.0,
        maintenance="operator",
        seed=3,
        run_id=run_id,
        robots=2,
    )
    keys = Keys(run_id)
    replies: list[str] = []
    events: list[str] = []
    with zenoh.open(in_memory_config()) as session:
        stop = threading.Event()

        def on_event(sample):
            from twin.protocol.wire import Event, decode

            ev = decode(Event, sample.payload.to_bytes())
            events.append(f"{ev.kind}:{ev.robot}")

        sub = session.declare_subscriber(keys.world_events, on_event)

        def operator() -> None:
            from twin.protocol.wire import CommandReply, decode

            while not stop.is_set():
                time.sleep(0.05)
                cmd = MaintainCommand(robot=1).to_msgpack()
                for reply in session.get(keys.cmd_maintain, payload=cmd, timeout=1.0):
                    if reply.ok is not None:
                        r = decode(CommandReply, reply.ok.payload.to_bytes())
                        replies.append(("ok" if r.ok else "refused") + ":" + r.reason)
                        if r.ok:
                            return

        t = threading.Thread(target=operator, daemon=True)
        t.start()
        try:
            result = run_in_process(config, session=session)
        finally:
            stop.set()
            t.join(timeout=5)
            sub.undeclare()
    assert any(r.startswith("refused:") for r in replies), replies
    assert any(r.startswith("ok:") for r in replies), replies
    assert "maintenance_done:1" in events
    assert result["robots"][0]["maintenance_visits"] >= 1


def test_realtime_world_does_not_wait_for_a_missing_agent(run_id, monkeypatch, caplog):
    """Realtime: the world keeps the wall clock even when one of its agents never comes."""
    config = RunConfig(
        scenario="ideal", robots=2, duration=3.0, clock="realtime", speed=3.0, run_id=run_id, seed=1
    )
    # the world's clock starts as its first tick does; from then on only its sleeps move it
    clock = WorldClock(monkeypatch, started=False)
    wait_for_agents = WorldNode._wait_for_agents

    def wait_then_start_the_clock(self) -> None:
        wait_for_agents(self)
        clock.start()

    monkeypatch.setattr(WorldNode, "_wait_for_agents", wait_then_start_the_clock)
    lockstep_waits = []
    monkeypatch.setattr(WorldNode, "_collect", lambda self, tick: lockstep_waits.append(tick))
    caplog.set_level(logging.WARNING, logger="twin.world")
    with zenoh.open(in_memory_config()) as session:
        node = WorldNode(session, config, agent_wait_s=0.5)
        agent = AgentNode(session, 1, config)
        t = threading.Thread(target=agent.run, daemon=True)
        t.start()
        try:
            result = node.run()
        finally:
            node.close()
            agent.stop()
            t.join(timeout=5)
            agent.close()
    assert result["ticks"] == 300
    # it waited for robot 2 once, up to agent_wait_s, then started without it ...
    assert "starting without agents [2]" in caplog.messages
    # ... and was paced by its clock, not by the agents: never a wait for acts, one sleep
    # before each tick, and the run took its 1 s on the clock (3 s simulated at 3x), no more
    assert lockstep_waits == []
    assert len(clock.sleeps) == 300
    assert sum(clock.sleeps) == pytest.approx(3.0 / 3.0)
    moved = result["robots"][0]["energy_pct"] > result["robots"][1]["energy_pct"]
    assert moved  # robot 1's agent drove it; robot 2 held still


def test_an_agent_that_dies_during_start_up_is_not_waited_for(short_config, monkeypatch, caplog):
    """Issue 12: its process ended before it joined, so the world starts without it at once
    (not after ``agent_wait_s``, here an hour: the test would time out) and the run goes on
    with the others at their usual pace; its robot holds still."""
    import twin.launch.runner as runner

    real = runner.agent_command

    def command(robot, *args):
        return [sys.executable, "-c", "raise SystemExit(3)"] if robot == 1 else real(robot, *args)

    monkeypatch.setattr(runner, "agent_command", command)
    with caplog.at_level("WARNING", logger="twin.world"):
        result = run_multiprocess(short_config, agent_wait_s=3600.0)
    assert result["sim_time_s"] == pytest.approx(short_config.duration)
    assert any(
        "robot 1 agent exited with code 3 before it joined" in r.getMessage()
        for r in caplog.records
    ), [r.getMessage() for r in caplog.records]


def test_every_sample_says_what_it_holds(short_config):
    """Issue 16: every publisher sets its zenoh Encoding, msgpack with the message's schema
    name, so a recorder or a foreign client need not guess the type from the key."""
    from twin.launch.record_channels import wire_class

    keys = Keys(short_config.run_id)
    seen: dict[str, set[str]] = {}
    with zenoh.open(in_memory_config()) as session:
        sub = session.declare_subscriber(
            f"{keys.root}/**",
            lambda s: seen.setdefault(str(s.key_expr), set()).add(str(s.encoding)),
        )
        run_in_process(short_config.replace(duration=2.0), session)
        time.sleep(0.2)
        sub.undeclare()
    assert len(seen) >= 4 * short_config.robots + 3  # sense, act, peer, state; world keys
    for key, encodings in seen.items():
        cls = wire_class(keys.root, key)
        assert cls is not None, key
        assert encodings == {f"application/msgpack;{cls.__name__}"}, (key, encodings)
