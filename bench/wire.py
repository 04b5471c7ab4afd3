"""What the wire costs: encoding and decoding (with validation) of each message, per message.

    python -m bench.wire [--seconds 30] [--repeat 2000]

The messages are a real run's: a direct run of the paper's swarm (5 robots, combined) for
``--seconds`` simulated seconds, with every SenseFrame, Act, Peer, AgentState and (at 10 Hz)
WorldState it makes kept; then for each class, the
median over its messages of the time to ``to_msgpack()`` and to ``wire.decode()`` it (which
validates every field), each timed ``--repeat`` times in a row. Also the bytes per message and,
for comparison, msgpack's own unpacking alone (the floor any validating decoder starts from).
Figures are microseconds on this machine; a ratio of two rows compares on any machine.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections import defaultdict
from typing import Any

import msgpack

from robot_agent.agent import RobotAgent
from twin.protocol import params as P
from twin.protocol import wire
from twin.protocol.config import RunConfig
from twin.world.world import World


def real_messages(seconds: float) -> dict[type, list[Any]]:
    """The messages a direct run of ``seconds`` makes, by class (the lockstep loop's own
    schedule: ``twin.experiments.lockstep``)."""
    config = RunConfig(scenario="combined", seed=1, duration=seconds)
    world = World(config)
    ids = list(range(1, config.robots + 1))
    agents = {r: RobotAgent(r, config) for r in ids}
    frames = world.reset()
    out: dict[type, list[Any]] = defaultdict(list)
    last_peers: dict[int, Any] = {}
    while not world.done:
        acts, fresh = {}, {}
        for r in ids:
            out[wire.SenseFrame].append(frames[r])
            others = {j: p for j, p in last_peers.items() if j != r}
            step = agents[r].step(frames[r], others)
            acts[r] = step.act
            out[wire.Act].append(step.act)
            if step.peer is not None:
                fresh[r] = step.peer
                out[wire.Peer].append(step.peer)
            if step.state is not None:
                out[wire.AgentState].append(step.state)
        if world.tick % P.PEER_EVERY == 0:
            last_peers = fresh
        frames = world.step(acts)
        if world.tick % 10 == 0:
            out[wire.WorldState].append(world.world_state())
    return out


def _time_us(fn, repeat: int) -> float:
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat * 1e6


def measure(messages: dict[type, list[Any]], repeat: int, per_class: int = 20) -> list[dict]:
    """Per class: median encode, decode and unpack-only times (us) over ``per_class`` of its
    messages spread over the run, and their median size."""
    rows = []
    for cls, msgs in messages.items():
        step = max(1, len(msgs) // per_class)
        chosen = msgs[::step][:per_class]
        enc, dec, raw, size = [], [], [], []
        for m in chosen:
            payload = m.to_msgpack()
            size.append(len(payload))
            enc.append(_time_us(m.to_msgpack, repeat))
            dec.append(_time_us(lambda p=payload, c=cls: wire.decode(c, p), repeat))
            raw.append(_time_us(lambda p=payload: msgpack.unpackb(p, raw=False), repeat))
            assert wire.decode(cls, payload) == m  # (what is timed is a real round trip)
        rows.append(
            {
                "message": cls.__name__,
                "bytes": int(statistics.median(size)),
                "encode_us": statistics.median(enc),
                "decode_us": statistics.median(dec),
                "unpack_only_us": statistics.median(raw),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.wire", description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=30.0, help="simulated s of the run (30)")
    p.add_argument("--repeat", type=int, default=2000, help="timings per message (2000)")
    args = p.parse_args(argv)
    if not 1.0 <= args.seconds <= 900.0:
        p.error(f"--seconds: must be in [1, 900], got {args.seconds:g}")
    if not 10 <= args.repeat <= 1_000_000:
        p.error(f"--repeat: must be in [10, 1000000], got {args.repeat}")
    messages = real_messages(args.seconds)
    print(f"python {platform.python_version()}, msgpack {msgpack.version}, {args.repeat} timings")
    print(f"{'message':<12} {'bytes':>6} {'encode us':>10} {'decode us':>10} {'unpack us':>10}")
    for row in measure(messages, args.repeat):
        print(
            f"{row['message']:<12} {row['bytes']:>6} {row['encode_us']:>10.2f} "
            f"{row['decode_us']:>10.2f} {row['unpack_only_us']:>10.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
