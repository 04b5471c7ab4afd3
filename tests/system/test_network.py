"""Network faults between the world's host and the agents' (issue 12), through links every agent
connects through: ``tests.helpers.FaultyLink``, a TCP proxy, for a 50 ms delay each way and a
3 s partition of all the agents; ``tests.helpers.LossyUdpLink``, a UDP relay on zenoh's best
effort UDP link, for 5 % packet loss. (The issue asks for netem, which this kernel lacks:
``tc qdisc add dev lo root netem`` answers "Specified qdisc kind is unknown"; over TCP a lost
segment is only a delay, so loss needs the datagram link.)"""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
import zenoh

from tests.helpers import FaultyLink, LossyUdpLink
from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.launch.runner import spawn_agents, stop_processes
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.protocol.wire import Event, Keys, WorldState, decode
from twin.world.node import WorldNode

pytestmark = pytest.mark.slow


def _free_udp_endpoint() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"udp/127.0.0.1:{s.getsockname()[1]}"


class _Watched:
    """A world on a router here, its agents as processes behind a faulty link; what it says."""

    def __init__(self, config: RunConfig, delay_s: float = 0.0, loss: float = 0.0):
        self.config = config
        if loss:
            self.endpoint = _free_udp_endpoint()
            self.link = LossyUdpLink(self.endpoint, 0.0, seed=config.seed)  # loss set later
        else:
            self.endpoint = free_tcp_endpoint()
            self.link = FaultyLink(self.endpoint, delay_s)
        self.events: list[tuple[float, str, int]] = []
        self.states: list[tuple[float, dict]] = []
        self.result: dict = {}

    def run(self, during=None) -> dict:
        procs = spawn_agents(self.config, self.link.endpoint)
        try:
            with zenoh.open(zenoh_config(mode="router", listen=[self.endpoint])) as session:
                node = WorldNode(session, self.config)
                keys = Keys(self.config.run_id)
                subs = [
                    session.declare_subscriber(keys.world_events, self._on_event),
                    session.declare_subscriber(keys.world_state, self._on_state),
                ]
                t = threading.Thread(target=lambda: self.result.update(node.run()), daemon=True)
                t.start()
                try:
                    if during is not None:
                        while node.status != "running" and t.is_alive():
                            time.sleep(0.05)
                        during(self)
                    t.join(timeout=600)
                finally:
                    node.close()
                    for s in subs:
                        s.undeclare()
        finally:
            stop_processes(procs)
            self.link.close()
        return self.result

    def _on_event(self, sample) -> None:
        ev = decode(Event, sample.payload.to_bytes())
        self.events.append((time.monotonic(), ev.kind, ev.robot))

    def _on_state(self, sample) -> None:
        ws = decode(WorldState, sample.payload.to_bytes())
        self.states.append((time.monotonic(), {r["id"]: (r["x"], r["y"]) for r in ws.robots}))


def test_a_lockstep_run_over_a_50_ms_link_equals_a_clean_run(run_id):
    config = RunConfig(scenario="combined", seed=7, duration=0.5, run_id=run_id)
    started = time.monotonic()
    result = _Watched(config, delay_s=0.05).run()
    print(
        f"\nlockstep over a 50 ms link: {config.duration:g} s simulated in "
        f"{time.monotonic() - started:.1f} s"
    )
    assert dumps_result(result) == dumps_result(run_direct(config))


def test_a_lockstep_run_over_a_link_losing_5_percent_of_packets_equals_a_clean_run(run_id):
    """Frames, Acts and peer messages the link drops are sent again (after 0.1 s, then up
    to every 0.4 s) until each is answered: the run is slower, its results the same. The loss
    starts once every agent has joined: zenoh sends its declarations (subscribers, liveliness
    tokens) once, and over UDP one lost at start-up is never repaired (docs/faults.md)."""
    config = RunConfig(scenario="combined", seed=7, duration=2.0, run_id=run_id)
    started = time.monotonic()
    w = _Watched(config, loss=0.05)
    result = w.run(during=lambda w: setattr(w.link, "loss", 0.05))
    dropped, passed = w.link.dropped, w.link.passed
    assert dropped > 0.02 * (dropped + passed), (dropped, passed)  # the link did lose packets
    assert dumps_result(result) == dumps_result(run_direct(config))
    print(
        f"\nlockstep over a link losing {dropped} of {dropped + passed} datagrams: "
        f"{config.duration:g} s simulated in {time.monotonic() - started:.1f} s; results "
        "identical to a clean run"
    )


def test_a_lockstep_run_through_a_3_s_partition_equals_a_clean_run(run_id):
    """The world holds its clock for agents lost less than LOST_HOLD_S (5 s) ago; once they
    are back, frames, Acts and peer messages a broken link swallowed are sent again."""
    config = RunConfig(scenario="combined", seed=7, duration=5.0, run_id=run_id)
    cut: dict[str, float] = {}

    def partition(w: _Watched) -> None:
        time.sleep(1.5)
        cut["from"] = time.monotonic()
        w.link.partition(3.0)
        cut["to"] = time.monotonic()

    w = _Watched(config)
    result = w.run(during=partition)
    lost = {r for t, kind, r in w.events if kind == "agent_lost" and t >= cut["from"]}
    back = {r for t, kind, r in w.events if kind == "agent_rejoined" and t >= cut["to"]}
    assert lost and lost == back, w.events  # the partition did cut them off, and they came back
    assert dumps_result(result) == dumps_result(run_direct(config))
    print(
        f"\nlockstep through a 3 s partition: agents {sorted(lost)} lost and back; results "
        "identical to a clean run"
    )


def test_realtime_robots_hold_still_while_cut_off_and_carry_on_after(run_id):
    config = RunConfig(
        scenario="ideal", seed=2, duration=13.0, clock="realtime", speed=1.0, run_id=run_id
    )
    cut: dict[str, float] = {}

    def partition(w: _Watched) -> None:
        time.sleep(3.0)  # robots on their way out of the zone
        cut["from"] = time.monotonic()
        w.link.partition(3.0)
        cut["to"] = time.monotonic()

    w = _Watched(config)
    result = w.run(during=partition)
    assert result["sim_time_s"] == pytest.approx(13.0)
    robots = range(1, config.robots + 1)
    lost = {r: t for t, kind, r in w.events if kind == "agent_lost" and t >= cut["from"]}
    back = {r: t for t, kind, r in w.events if kind == "agent_rejoined" and t >= cut["from"]}
    assert sorted(lost) == sorted(back) == list(robots), w.events
    # while cut off (every agent lost, none back yet): no robot moves
    all_lost, first_back = max(lost.values()), min(back.values())
    still = [pos for t, pos in w.states if all_lost < t < first_back]
    assert still, "no world state while the agents were cut off"
    for r in robots:
        assert max(math.dist(still[0][r], p[r]) for p in still) < 0.005, r
    # after: the swarm carries on (someone moves again)
    after = [pos for t, pos in w.states if t > max(back.values())]
    assert any(math.dist(after[0][r], after[-1][r]) > 0.05 for r in robots)
    print(
        f"\npartition 3.0 s: agents lost {min(lost.values()) - cut['from']:.2f}-"
        f"{all_lost - cut['from']:.2f} s after the cut, back "
        f"{first_back - cut['to']:.2f}-{max(back.values()) - cut['to']:.2f} s after it healed"
    )


def test_the_faulty_link_outlives_a_client_that_came_before_its_router():
    """The agents start before the world's router: the link drops their first connections
    (they retry) and forwards the ones that come once the router is up."""
    target = socket.create_server(("127.0.0.1", 0))
    port = target.getsockname()[1]
    target.close()  # nothing listens there yet
    link = FaultyLink(f"tcp/127.0.0.1:{port}")
    host, link_port = link.endpoint.removeprefix("tcp/").rsplit(":", 1)
    try:
        early = socket.create_connection((host, int(link_port)), timeout=5)
        early.settimeout(5)
        assert early.recv(1) == b""  # dropped: no router to forward to
        early.close()
        with socket.create_server(("127.0.0.1", port)) as router:
            late = socket.create_connection((host, int(link_port)), timeout=5)
            router.settimeout(5)
            served, _ = router.accept()
            late.sendall(b"hello")
            served.settimeout(5)
            assert served.recv(5) == b"hello"
            late.close()
            served.close()
    finally:
        link.close()
