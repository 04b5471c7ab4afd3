"""The feed of ``bench.dashboard``'s second test: a real ``World``'s telemetry recorded up
front (``record_tape``) and played in a loop onto the bus at 10 Hz (``publish_tape``)."""

from __future__ import annotations

import random
import time


def record_tape(world, robots: int, periods: int) -> list[tuple[bytes, list[bytes]]]:
    """``periods`` telemetry periods (0.1 simulated s) of the world, encoded up front, so
    that making the feed costs the measurement nothing (a 20-robot world steps slowly)."""
    from twin.protocol.wire import Act, AgentState

    rng = random.Random(0)
    cmds = {r: (0.2, 0.2) for r in range(1, robots + 1)}
    out = []
    for k in range(periods):
        for _ in range(10):
            if rng.random() < 0.05:
                r = rng.randint(1, robots)
                cmds[r] = (rng.uniform(-0.22, 0.22), rng.uniform(-0.22, 0.22))
            acts = {r: Act(world.tick, r, list(c), True, False, False, [], True, "to_face")
                    for r, c in cmds.items()}  # fmt: skip
            world.step(acts)
        row = k // 10 % world.layout.n_rows
        if k % 10 == 0 and world._face[row] < world.layout.n_cols:
            world._excavated(0, row)  # the soil changes too: a block a simulated second
        ws = world.world_state()
        states = [AgentState(
            world.tick, world.t, r, "to_face", rob["x"], rob["y"], rob["heading_rad"],
            r % 4 != 0, 1 + r % 3, rob["battery"], rob["payload"],
            ["motor"] if r % 7 == 0 else [], True,
            {"sensor": 0.0, "motor_both_empty": 0.0023}, {"sensor": 0.0,
             "motor_both_empty": 0.0034}, {"sensor": 50, "motor_both_empty": 50},
        ).to_msgpack() for r, rob in enumerate(ws.robots, start=1)]  # fmt: skip
        out.append((ws.to_msgpack(), states))
    return out


def publish_tape(
    session, keys, config, robots: int, tape, stop, info: dict, speed: float = 1.0
) -> None:
    """Play ``tape`` in a loop onto the bus until ``stop``, at 10 Hz times ``speed``: as the
    world publishes (a WorldState every 0.1 simulated s) when it runs at ``speed`` x real time."""
    from twin.protocol.wire import RunInfo

    pub_state = session.declare_publisher(keys.world_state)
    pub_run = session.declare_publisher(keys.world_run)
    pubs = {r: session.declare_publisher(keys.state(r)) for r in range(1, robots + 1)}
    run = RunInfo("running", 0, 0.0, config.to_dict(), "bench").to_msgpack()
    period = 0.1 / speed
    next_t = t0 = time.monotonic()
    sent = 0
    while not stop.is_set():
        ws, states = tape[sent % len(tape)]
        pub_state.put(ws)
        if sent % 10 == 0:
            pub_run.put(run)
        for r, st in enumerate(states, start=1):
            pubs[r].put(st)
        sent += 1
        info["world_tps"] = 10 * sent / (time.monotonic() - t0)
        next_t += period
        stop.wait(max(0.0, next_t - time.monotonic()))
