"""Ways to run one experiment; all run the same World and RobotAgent code.

- :func:`run_multiprocess`: the world in this process (an embedded zenoh router on a loopback or
  unix-socket endpoint) and one agent OS process per robot. The default of ``swarm-twin run``.
- :func:`run_in_process`: world and agents as threads on ONE shared zenoh session, which routes
  their messages in memory with no sockets (the integration tests' transport).
- :func:`twin.experiments.lockstep.run_direct`: world and agents in one thread, messages handed
  over as objects with the same lockstep schedule; no transport at all, for campaigns. Same
  results as the others.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from robot_agent.host import stop_agents
from robot_agent.node import AgentNode
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, in_memory_config, zenoh_config
from twin.world.node import WorldNode

log = logging.getLogger("twin.runner")

Progress = Callable[[float, float], None]


def run_in_process(
    config: RunConfig,
    session: zenoh.Session | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """World and agents on one zenoh session (in memory unless ``session`` says otherwise).

    Every callback runs in the thread that delivers its message (``inline``), so a lockstep tick
    is the world's thread alone: its frames' puts step the agents, whose Acts are in before the
    puts return. That thread is not the main one: Ctrl-C (a KeyboardInterrupt in the main
    thread) would otherwise land inside a zenoh callback, which zenoh logs and swallows."""
    own = session is None
    if session is None:  # (own)
        session = zenoh.open(in_memory_config())
    world_node = WorldNode(session, config, progress=progress, inline=True)
    agent_nodes = [AgentNode(session, r, config, inline=True) for r in range(1, config.robots + 1)]
    threads = [
        threading.Thread(target=n.run, name=f"agent-{n.robot_id}", daemon=True) for n in agent_nodes
    ]
    outcome: dict[str, Any] = {}

    def world_loop() -> None:
        try:
            outcome["result"] = world_node.run()
        except BaseException as e:  # handed to the main thread, raised there
            outcome["error"] = e

    world_thread = threading.Thread(target=world_loop, name="world", daemon=True)
    try:
        for t in threads:
            t.start()
        world_thread.start()
        while world_thread.is_alive():
            world_thread.join(0.2)  # (a short join: the main thread stays interruptible)
        if "error" in outcome:
            raise outcome["error"]
        return outcome["result"]
    except BaseException:  # Ctrl-C, SIGTERM: the run stops where it is, and has not ended
        world_node.interrupt()
        raise
    finally:
        world_node.close()
        world_thread.join(10.0)
        stop_agents(agent_nodes, threads)
        if own:
            session.close()


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def agent_command(robot: int, config: RunConfig, endpoint: str, prefix: str | None) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "robot_agent",
        "--id",
        str(robot),
        "--run-id",
        config.run_id,
        "--mode",
        "client",
        "--connect",
        endpoint,
    ]
    if prefix:
        cmd += ["--prefix", prefix]
    return cmd


def agents_command(
    robots: list[int], config: RunConfig, endpoint: str, prefix: str | None
) -> list[str]:
    """The command of one agent process serving ``robots`` (``--ids`` when several)."""
    if len(robots) == 1:
        return agent_command(robots[0], config, endpoint, prefix)
    cmd = agent_command(robots[0], config, endpoint, prefix)
    i = cmd.index("--id")
    cmd[i : i + 2] = ["--ids", ",".join(map(str, robots))]
    return cmd


def agent_groups(robots: int, per_process: int = 1) -> list[list[int]]:
    """The robots each agent process serves: ``per_process`` consecutive ids a process."""
    if per_process < 1:
        raise ValueError(f"agents per process: must be at least 1, got {per_process}")
    ids = list(range(1, robots + 1))
    return [ids[i : i + per_process] for i in range(0, robots, per_process)]


#: How much lower ``spawn_agents(..., niceness=AGENT_NICENESS)`` starts the agent processes than
#: the world beside them (``os.nice``), for a realtime swarm larger than the machine's cores serve
#: at one priority. The world is the twin's clock: waiting its turn behind thirty agents it falls
#: behind the wall clock, while an agent that waits a little still answers in time (it steps the
#: newest frame). Measured (realtime at 1x, 30 robots, a process each, 2 cores,
#: docs/performance.md): the world kept 0.80-0.98 of the wall clock at one priority, 0.98-1.00
#: with the agents 5 lower, their Acts as fresh (1.9 ticks). Not the default: below the priority
#: of other work on a busy machine the agents are the ones that fall behind (a lockstep run under
#: 8 CPU hogs took 2.7 times as long; the realtime fault tests, two side by side, 68 s against
#: 60), and a twin whose agents lag is wrong where one whose world lags is only slow.
AGENT_NICENESS = 5


def _niced_child(niceness: int) -> Callable[[], None]:
    def child() -> None:  # runs in the child between fork and exec
        _die_with_parent()
        with contextlib.suppress(OSError):
            os.nice(niceness)

    return child


def spawn_agents(
    config: RunConfig,
    endpoint: str,
    prefix: str | None = None,
    log_level: str = "WARNING",
    per_process: int = 1,
    niceness: int = 0,
) -> list[subprocess.Popen]:
    """Start the agent processes: one per robot, or one per ``per_process`` robots (their
    robots: :func:`agent_groups`), ``niceness`` below this process (see ``AGENT_NICENESS``).
    Call before opening zenoh in this process."""
    env = dict(os.environ, SWARM_TWIN_LOG=log_level)
    linux = sys.platform.startswith("linux")
    child = _niced_child(niceness) if niceness > 0 else _die_with_parent
    procs = []
    for robots in agent_groups(config.robots, per_process):
        procs.append(
            subprocess.Popen(
                agents_command(robots, config, endpoint, prefix),
                stdin=subprocess.DEVNULL,
                env=env,
                preexec_fn=child if linux else None,
            )
        )
    return procs


def stop_processes(procs: Sequence[subprocess.Popen], grace_s: float = 5.0) -> None:
    """Ask each process to stop, then make sure: nothing is left behind."""
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _watch_start_up(
    node: WorldNode,
    procs: Sequence[subprocess.Popen],
    groups: list[list[int]],
    done: threading.Event,
) -> None:
    """While the world waits for its agents: those whose process ended will not come."""
    from twin.launch.supervisor import describe_exit

    while node.status == "waiting" and not done.is_set():
        for robots, p in zip(groups, procs, strict=True):
            rc = p.poll()
            if rc is not None:
                for robot in robots:
                    node.abandon(robot, describe_exit(rc))
        time.sleep(0.05)


def run_multiprocess(
    config: RunConfig,
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | None = None,
    prefix: str | None = None,
    progress: Progress | None = None,
    log_level: str = "WARNING",
    attach: Callable[[zenoh.Session], contextlib.AbstractContextManager] | None = None,
    agent_wait_s: float = 120.0,
    agents_per_process: int = 1,
    agent_niceness: int = 0,
) -> dict[str, Any]:
    """World here, one agent OS process per robot (or per ``agents_per_process`` robots),
    over zenoh on loopback.

    ``attach(session)``: a context manager entered on the world's router session before the
    world declares anything (a recorder that must miss nothing) and left after the run.
    An agent whose process ends before it joined is not waited for (``agent_wait_s`` is for
    the slow ones): the run starts without it at once.
    """
    endpoints = list(listen) or [free_tcp_endpoint()]
    agent_endpoint = endpoints[0].replace("0.0.0.0", "127.0.0.1")
    groups = agent_groups(config.robots, agents_per_process)
    procs = spawn_agents(
        config, agent_endpoint, prefix, log_level, agents_per_process, agent_niceness
    )
    try:
        conf = zenoh_config(
            mode="router", listen=endpoints, connect=connect, config_file=config_file
        )
        with zenoh.open(conf) as session, attach(session) if attach else contextlib.nullcontext():
            node = WorldNode(
                session, config, prefix=prefix, progress=progress, agent_wait_s=agent_wait_s
            )
            started = threading.Event()
            threading.Thread(
                target=_watch_start_up, args=(node, procs, groups, started), daemon=True
            ).start()
            try:
                result = node.run()
            finally:
                started.set()
                node.close()
        # Agents leave by themselves once they hear the run ended; then make sure.
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and any(p.poll() is None for p in procs):
            time.sleep(0.02)
        return result
    finally:
        stop_processes(procs)
