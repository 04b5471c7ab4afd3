"""Bad input, systematically: more than 10,000 malformed messages on every key the twin listens to,
while a lockstep run goes on. No process part crashes, the world's results are those of a clean
run bit for bit, and every rejection is counted exactly where it lands.

The messages come from a seeded generator (``malformed``) with one family per way a message can
be wrong: random bytes, truncated or trailing-garbage msgpack, deep nesting, huge declared
lengths, oversize payloads, not-a-map, wrong types, NaN/inf, out-of-range values and wrong list
lengths, unknown schema versions, missing fields, another robot's id, ext types, bad UTF-8 and
non-string map keys. Each is checked to be invalid (``decode`` raises ``WireError``, never
anything else) before it is sent, so that every one must be rejected by every listener.

Listeners and keys (world, the 5 agents and a dashboard bus on one in-memory zenoh session):
world: ``robot/*/act``, ``world/cmd/maintain``, ``world/cmd/control`` (queries),
``world/config`` (queries: payload ignored, must still answer), ``alive/robot/*`` (liveliness
tokens of robots this run has not got). Agents: ``robot/<id>/sense``, ``robot/*/peer``,
``world/run``. Dashboard: ``world/state``, ``world/events``, ``world/run``, ``robot/*/state``.
Not covered here: a valid-looking message from an impostor (another robot's key, a spoofed
liveliness token of a real robot): that is the router's access control (deploy/, test_deploy).
"""

from __future__ import annotations

import math
import random
import threading
import time
import traceback
from collections import Counter
from dataclasses import dataclass

import msgpack
import pytest
import zenoh

from dashboard.bus import Bus
from robot_agent.agent import RobotAgent
from robot_agent.node import AgentNode
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig
from twin.protocol.transport import in_memory_config
from twin.protocol.wire import (
    MAX_PAYLOAD_BYTES,
    Act,
    AgentState,
    CommandReply,
    ControlCommand,
    Event,
    Keys,
    MaintainCommand,
    Peer,
    RunInfo,
    SenseFrame,
    WireError,
    WorldState,
    decode,
)
from twin.world.node import WorldNode
from twin.world.world import World

# --- valid messages to corrupt ---------------------------------------------------------------


def valid_messages(config: RunConfig) -> dict[type, list[dict]]:
    """A few genuine messages of every listened-to class, as dicts (from the real model)."""
    world = World(config)
    frames = world.reset()
    agents = {r: RobotAgent(r, config) for r in frames}
    out: dict[type, list[dict]] = {
        c: [] for c in (SenseFrame, Act, Peer, AgentState, WorldState, Event, RunInfo)
    }
    for _ in range(25):
        acts = {}
        for r, f in frames.items():
            o = agents[r].step(f, {})
            acts[r] = o.act
            out[Act].append(o.act.to_dict())
            out[SenseFrame].append(f.to_dict())
            if o.peer is not None:
                out[Peer].append(o.peer.to_dict())
            if o.state is not None:
                out[AgentState].append(o.state.to_dict())
        frames = world.step(acts)
    out[WorldState].append(world.world_state().to_dict())
    out[Event] = [Event(tick=3, t=0.03, kind="fault_raised", robot=2, detail="motor").to_dict()]
    out[RunInfo] = [
        RunInfo(status="ended", tick=5, t=0.05, config=config.to_dict(), version="1").to_dict()
    ]
    out[MaintainCommand] = [MaintainCommand(robot=1, subsystems=["motor"]).to_dict()]
    out[ControlCommand] = [
        ControlCommand(action="pause").to_dict(),
        ControlCommand(action="degrade", robot=2, value=0.1, subsystem="motor").to_dict(),
    ]
    return out


# --- the generator ---------------------------------------------------------------------------

WRONG_TYPES = ["x", "", [], [1], {}, {"a": 1}, None, b"\x00", 1.5, True, False, -1, 2**64 - 1]
BAD_FLOATS = [math.nan, math.inf, -math.inf]
OUT_OF_RANGE = [1e300, -1e300, 2**63, -(2**63), -1, 10**18, 1e9 + 1, -4.5, 1e5]
BAD_VERSIONS = [0, 2, 99, -1, "1", 1.0, None, True, 2**64 - 1, [1]]
HUGE_HEADERS = [
    b"\xdd\xff\xff\xff\xff",
    b"\xdf\xff\xff\xff\xff",
    b"\xdb\xff\xff\xff\xff",
    b"\xc6\xff\xff\xff\xff",
    b"\xc9\xff\xff\xff\xff\x01",
    b"\xdc\xff\xff",
    b"\xde\xff\xff",
    b"\xda\xff\xff",
]
FAMILIES = [
    "random_bytes",
    "truncated",
    "trailing",
    "deep_nesting",
    "huge_length",
    "oversize",
    "not_a_map",
    "wrong_type",
    "nan_inf",
    "out_of_range",
    "bad_length",
    "schema_version",
    "missing_field",
    "other_robot",
    "ext_type",
    "bad_utf8",
    "non_str_keys",
    "deep_field",
]
# oversize payloads are 1 MiB each: a few of them make the point without hogging the machine
FAMILY_WEIGHTS = {f: (0.05 if f == "oversize" else 1.0) for f in FAMILIES}


def _pack(d) -> bytes:
    return msgpack.packb(d, use_bin_type=True)


def _field_header(name: str) -> bytes:
    """A map with ``v`` and one field ``name``, the field's value still to come."""
    return b"\x82" + _pack("v") + _pack(1) + _pack(name)


def candidate(rng: random.Random, family: str, cls: type, good: dict, robot: int) -> bytes:
    names = list(cls.SCHEMA)
    name = rng.choice(names)
    d = dict(good)
    if family == "random_bytes":
        return rng.randbytes(rng.randint(0, 300))
    if family == "truncated":
        raw = _pack(good)
        return raw[: rng.randrange(len(raw))]
    if family == "trailing":
        return _pack(good) + rng.randbytes(rng.randint(1, 20))
    if family == "deep_nesting":
        depth = rng.choice([100, 1000, 10_000, 100_000])
        return rng.choice([b"\x91" * depth + b"\xc0", (b"\x81" + _pack("k")) * depth + b"\xc0"])
    if family == "deep_field":
        return _field_header(name) + b"\x91" * rng.choice([500, 5000, 50_000]) + b"\xc0"
    if family == "huge_length":
        head = rng.choice(HUGE_HEADERS)
        return rng.choice([head, _field_header(name) + head, head + rng.randbytes(8)])
    if family == "oversize":
        n = MAX_PAYLOAD_BYTES + rng.randint(1, 4096)
        return rng.choice(
            [b"\x00" * n, _field_header(name) + b"\xc6" + n.to_bytes(4, "big") + bytes(n)]
        )
    if family == "not_a_map":
        return _pack(rng.choice([[good], [1, 2, 3], 5, "act", None, 1.5, True, b"raw"]))
    if family == "ext_type":
        if rng.random() < 0.3:  # a msgpack timestamp (ext type -1)
            return _field_header(name) + b"\xd6\xff" + rng.randbytes(4)
        return _pack({**good, name: msgpack.ExtType(rng.randint(0, 127), b"abc")})
    if family == "bad_utf8":
        return b"\x82" + _pack("v") + _pack(1) + b"\xa4\xff\xfe\xfd\xfc" + _pack(1)
    if family == "non_str_keys":
        return _pack({**good, rng.choice([1, b"v", 2.5, None]): 1})
    if family == "wrong_type":
        d[name] = rng.choice(WRONG_TYPES)
    elif family == "nan_inf":
        floats = [
            n
            for n, v in good.items()
            if isinstance(v, float) or (isinstance(v, list) and v and isinstance(v[0], float))
        ]
        name = rng.choice(floats or names)
        bad = rng.choice(BAD_FLOATS)
        d[name] = [bad] * len(good[name]) if isinstance(good.get(name), list) else bad
    elif family == "out_of_range":
        v = good.get(name)
        if isinstance(v, str):
            d[name] = rng.choice(["x" * 10_000, "warp", "\x00"])
        else:
            d[name] = rng.choice(OUT_OF_RANGE)
    elif family == "bad_length":
        lists = [n for n, v in good.items() if isinstance(v, list)]
        name = rng.choice(lists or names)
        v = good.get(name) or [0.0]
        d[name] = rng.choice([v + v[:1], v[:-1], [v[0]] * 1025]) if isinstance(v, list) else v
    elif family == "schema_version":
        if rng.random() < 0.2:
            d.pop("v", None)
        else:
            d["v"] = rng.choice(BAD_VERSIONS)
    elif family == "missing_field":
        d.pop(name, None)
    elif family == "other_robot":
        d["robot"] = rng.choice([r for r in (1, 2, 3, 4, 5, 6, 999) if r != robot])
    return _pack(d)


class DecoderBug(AssertionError):
    pass


def malformed(
    rng: random.Random, cls: type, goods: list[dict], robot: int | None, stats: Counter
) -> bytes:
    """An invalid payload for ``cls`` (as received on ``robot``'s key): ``decode`` must raise
    ``WireError``; a payload that decodes is drawn again, any other exception is a bug."""
    while True:
        family = rng.choices(FAMILIES, weights=[FAMILY_WEIGHTS[f] for f in FAMILIES])[0]
        if family == "other_robot" and robot is None:
            continue
        payload = candidate(rng, family, cls, rng.choice(goods), robot or 1)
        try:
            decode(cls, payload, robot=robot)
        except WireError:
            stats[family] += 1
            return payload
        except Exception as e:  # a decoder that raises anything else would crash a callback
            raise DecoderBug(f"{cls.__name__} {family}: {type(e).__name__}: {e}") from e


# --- the plan: what goes where, and who must count it ---------------------------------------


@dataclass
class Plan:
    config_key: str
    puts: list[tuple[str, bytes]]
    queries: list[tuple[str, bytes | None]]  # (key, payload) answered by the world
    config_queries: list[bytes]
    tokens: list[str]  # liveliness tokens of robots this run has not got
    expect_world: int
    expect_agent: dict[int, int]
    expect_bus: int
    families: Counter
    per_key: Counter
    seed: int = 1

    def schedule(self) -> list[tuple[str, str, bytes | None]]:
        """Every message in one seeded order: queries and tokens spread among the puts."""
        out: list[tuple[str, str, bytes | None]] = [("put", k, p) for k, p in self.puts]
        extra = (
            [("query", k, p) for k, p in self.queries]
            + [("query", self.config_key, p) for p in self.config_queries]
            + [("token", k, None) for k in self.tokens]
        )
        rng = random.Random(self.seed)
        for item in extra:
            out.insert(rng.randrange(len(out) + 1), item)
        return out


def make_plan(config: RunConfig, seed: int = 1) -> Plan:
    rng = random.Random(seed)
    keys = Keys(config.run_id)
    goods = valid_messages(config)
    robots = list(range(1, config.robots + 1))
    fam: Counter = Counter()
    per_key: Counter = Counter()
    puts: list[tuple[str, bytes]] = []
    agent = {r: 0 for r in robots}
    world = bus = 0
    root = keys.root
    # key ids: this run's robots mostly, plus ids it has not got and ids that are no ids
    foreign = ["6", "999", "1000", "1001", "0", "abc", "-1", "1e3"]

    def robot_key(leaf: str) -> tuple[str, int | None]:
        token = str(rng.choice(robots)) if rng.random() < 0.85 else rng.choice(foreign)
        key = f"{root}/robot/{token}/{leaf}"
        return key, keys.robot_id(key)

    for _ in range(3000):  # world: acts
        key, rid = robot_key("act")
        puts.append((key, malformed(rng, Act, goods[Act], rid, fam)))
        world += 1
        per_key["robot/*/act"] += 1
    for _ in range(2000):  # agents: their own sense frames
        r = rng.choice(robots)
        puts.append((keys.sense(r), malformed(rng, SenseFrame, goods[SenseFrame], r, fam)))
        agent[r] += 1
        per_key["robot/<id>/sense"] += 1
    for _ in range(2000):  # agents: every robot's peer messages (not their own)
        key, rid = robot_key("peer")
        puts.append((key, malformed(rng, Peer, goods[Peer], rid, fam)))
        if rid is not None:
            for r in robots:
                agent[r] += r != rid
        per_key["robot/*/peer"] += 1
    for _ in range(1000):  # agents and the dashboard: run info
        puts.append((keys.world_run, malformed(rng, RunInfo, goods[RunInfo], None, fam)))
        for r in robots:
            agent[r] += 1
        bus += 1
        per_key["world/run"] += 1
    for cls, key, n in ((WorldState, keys.world_state, 700), (Event, keys.world_events, 500)):
        for _ in range(n):
            puts.append((key, malformed(rng, cls, goods[cls], None, fam)))
            bus += 1
            per_key[key[len(root) + 1 :]] += 1
    for _ in range(700):  # the dashboard: agents' telemetry
        key, rid = robot_key("state")
        puts.append((key, malformed(rng, AgentState, goods[AgentState], rid, fam)))
        bus += rid is not None
        per_key["robot/*/state"] += 1
    rng.shuffle(puts)
    queries: list[tuple[str, bytes | None]] = []
    for cls, key in ((MaintainCommand, keys.cmd_maintain), (ControlCommand, keys.cmd_control)):
        for i in range(300):
            queries.append(
                (key, None if i % 50 == 0 else malformed(rng, cls, goods[cls], None, fam))
            )
            world += 1
            per_key[key[len(root) + 1 :]] += 1
    rng.shuffle(queries)
    config_queries = [rng.randbytes(rng.randint(0, 200)) for _ in range(100)]
    per_key["world/config"] += len(config_queries)
    ids = ["0", "6", "1000", "1001", "abc", "999999", "07x"]
    tokens = [f"{root}/alive/robot/{rng.choice(ids)}" for _ in range(100)]
    world += len(tokens)  # every one of them matches alive/robot/* and names no robot of ours
    per_key["alive/robot/*"] += len(tokens)
    return Plan(
        keys.world_config, puts, queries, config_queries, tokens, world, agent, bus, fam, per_key
    )


# --- the run under attack --------------------------------------------------------------------


def test_plan_covers_every_family_and_listened_key(run_id):
    plan = make_plan(RunConfig(scenario="combined", seed=7, duration=1.0, run_id=run_id))
    assert set(plan.families) == set(FAMILIES)
    total = len(plan.puts) + len(plan.queries) + len(plan.config_queries) + len(plan.tokens)
    assert total >= 10_000
    assert plan.per_key.keys() == {
        "robot/*/act",
        "robot/<id>/sense",
        "robot/*/peer",
        "world/run",
        "world/state",
        "world/events",
        "robot/*/state",
        "world/cmd/maintain",
        "world/cmd/control",
        "world/config",
        "alive/robot/*",
    }


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_ten_thousand_malformed_messages_change_nothing(run_id):
    # 6000 ticks: the attack ends near tick 500 on a quiet machine, and well before the end on
    # a busy one (the attacker shares the GIL with the world and the agents)
    config = RunConfig(scenario="combined", seed=7, duration=60.0, run_id=run_id)
    plan = make_plan(config)
    n_queries, n_config = len(plan.queries), len(plan.config_queries)
    keys = Keys(config.run_id)
    sent = Counter()
    answers = Counter()
    errors: list[BaseException] = []
    attack_done = threading.Event()
    with zenoh.open(in_memory_config()) as session:
        world = WorldNode(session, config)
        agents = [AgentNode(session, r, config) for r in range(1, config.robots + 1)]
        bus = Bus(session, config.run_id, name="fuzz")

        def agent_main(a: AgentNode) -> None:
            try:
                a.run()
            except BaseException:  # surfaced below
                errors.append(traceback.format_exc())

        def query(key: str, payload: bytes | None) -> None:
            for reply in session.get(key, payload=payload, timeout=10.0):
                if reply.ok is None:  # an error reply (none expected: counted and asserted)
                    answers[f"error: {reply.err.payload.to_string()}"] += 1
                elif key == keys.world_config:
                    decode(RunInfo, reply.ok.payload.to_bytes())  # still a sane answer
                    answers["config"] += 1
                else:  # waited for: by now the world has counted the rejection
                    r = decode(CommandReply, reply.ok.payload.to_bytes())
                    answers["refused" if not r.ok else "accepted"] += 1

        def attack() -> None:
            try:
                while world.world.tick < 20:  # while the run goes on, not before it
                    time.sleep(0.005)
                for kind, key, payload in plan.schedule():
                    if kind == "put":
                        session.put(key, payload)
                    elif kind == "query":
                        query(key, payload)
                    else:  # a liveliness token, there and gone again
                        token = session.liveliness().declare_token(key)
                        time.sleep(0.002)
                        token.undeclare()
                    sent[kind] += 1
                sent["finished_at_tick"] = world.world.tick
            except BaseException:
                errors.append(traceback.format_exc())
            finally:
                attack_done.set()

        threads = [threading.Thread(target=agent_main, args=(a,), daemon=True) for a in agents]
        attacker = threading.Thread(target=attack, daemon=True)
        t0 = time.monotonic()
        try:
            for t in threads:
                t.start()
            attacker.start()
            result = world.run()
            wall = time.monotonic() - t0
            attacker.join(timeout=120)  # a busy machine: the session must outlive its queries
            # callbacks of the last puts may still be running on zenoh's threads
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and bus.rejects.snapshot()["total"] < plan.expect_bus:
                time.sleep(0.05)
        finally:
            world.close()
            for a in agents:
                a.stop()
            for t in threads:
                t.join(timeout=10)
            bus.close()
            for a in agents:
                a.close()
    total_sent = sent["put"] + sent["query"] + sent["token"]
    rejected_world = world.rejects.snapshot()["total"]
    rejected_agents = {a.robot_id: a.rejects.snapshot()["total"] for a in agents}
    rejected_bus = bus.rejects.snapshot()["total"]
    print(
        f"\nfuzz: {total_sent} malformed messages sent in {wall:.1f} s of a {result['ticks']}"
        f"-tick lockstep run (attack finished at tick {sent['finished_at_tick']})"
    )
    print(f"  by key: {dict(plan.per_key)}")
    print(f"  by family: {dict(plan.families)}")
    print(
        f"  rejected: world {rejected_world} (expected {plan.expect_world}, in results "
        f"{result['rejected_messages']}), agents {rejected_agents} (expected "
        f"{plan.expect_agent}), dashboard {rejected_bus} (expected {plan.expect_bus})"
    )
    print(f"  answers: {dict(answers)}; crashes: {len(errors)}")
    assert not errors, errors
    assert total_sent >= 10_000
    assert attack_done.is_set() and sent["finished_at_tick"] < result["ticks"]
    assert all(not t.is_alive() for t in threads)  # every agent served the run to its end
    assert answers["accepted"] == 0 and answers["refused"] == n_queries
    assert answers["config"] == n_config
    # every rejection counted, exactly where it landed, and in the run's metrics
    assert rejected_world == plan.expect_world == result.pop("rejected_messages")
    assert rejected_agents == plan.expect_agent
    assert rejected_bus == plan.expect_bus
    # and none of it changed the world
    clean = run_direct(config)
    clean.pop("rejected_messages")
    assert dumps_result(result) == dumps_result(clean)
