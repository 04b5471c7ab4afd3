"""``swarm-twin up``: the live twin in one command: a realtime world, one agent process per
robot and the dashboard, on this process's zenoh router."""

from __future__ import annotations

import logging
import secrets
import socket
import subprocess
import sys
import threading
import time

import zenoh

from dashboard.operator import is_loopback
from twin.launch.runner import agent_groups, spawn_agents, stop_processes
from twin.launch.supervisor import describe_exit
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.world.node import WorldNode

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
WATCH_S = 0.2

log = logging.getLogger("twin.up")


class PartFailed(RuntimeError):
    """A part of the twin failed to start or died for good: the whole of ``up`` stops."""


def _endpoint_free(endpoint: str) -> bool:
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    return _bindable(host, int(port)) is None


def _bindable(host: str, port: int) -> str | None:
    """Why the dashboard could not listen on ``host:port``, or None if it can."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as e:
        return f"--host {host}: {e.strerror or e}"
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as e:
            return f"--port {port}: cannot listen on {host}:{port}: {e.strerror or e}"
    return None


def _unusable(host: str, port: int, listen: str | None) -> str | None:
    """Why the dashboard's address or the router's ``--listen`` cannot be used, or None."""
    why = _bindable(host, port)
    if listen and why is None and listen.startswith("tcp/") and not _endpoint_free(listen):
        why = f"--listen {listen}: the address is in use"
    return why


def _world_thread(node: WorldNode) -> tuple[threading.Thread, list[BaseException]]:
    """The world's stepping thread (not started) and the list its failure lands in."""
    errors: list[BaseException] = []

    def run_world() -> None:
        try:
            node.run()
        except Exception as e:  # reported by the watch, in one line
            log.debug("world loop failed", exc_info=True)
            errors.append(e)

    return threading.Thread(target=run_world, name="world", daemon=True), errors


def _watch(world: threading.Thread, world_error: list, node, agents) -> None:
    """Until the run ends: raise :class:`PartFailed` naming the first part that failed (the
    world's loop raised, an agent process exited before the run ended, or an agent never
    joined and the world started without it)."""
    while world.is_alive():
        for robots, p in agents:
            rc = p.poll()
            if rc is not None and not (rc == 0 and node.status == "ended"):  # (its run ended)
                which = f"agent {robots[0]}" if len(robots) == 1 else f"the agents {_ids(robots)}"
                raise PartFailed(f"{which} {describe_exit(rc)} before the run ended")
        if node.status == "running":
            absent = node.never_joined()
            if absent:
                raise PartFailed(
                    f"agent{'s' if len(absent) > 1 else ''} {', '.join(map(str, absent))} "
                    f"did not join within {node.agent_wait_s:.0f} s (its process runs, "
                    "but it never reached the bus)"
                )
        time.sleep(WATCH_S)
    if world_error:
        e = world_error[0]
        raise PartFailed(f"the world stopped: {type(e).__name__}: {e}")


def _print_banner(config: RunConfig, endpoint: str, demo: bool, app) -> None:
    """What ``up`` is running and where: the swarm, the dashboard's address, its token."""
    print(
        f"swarm-twin up: {config.robots} robots, scenario {config.scenario}, "
        f"seed {config.seed}, zenoh {endpoint}" + (", demo mode" if demo else ""),
        flush=True,
    )
    print(f"dashboard: {app.url}", flush=True)
    # a browser drawing in software (no GPU) keeps up better with a quarter the pixels
    print(f"  (no GPU? {app.url.rstrip('/')}/?fixedDpr=0.5)", flush=True)
    if app.require_token:
        print(f"operator token: {app.token}", flush=True)


def _ids(robots: list[int]) -> str:
    return (
        f"{robots[0]}-{robots[-1]}"
        if robots == list(range(robots[0], robots[-1] + 1))
        else (", ".join(map(str, robots)))
    )


def _serve(
    session: zenoh.Session,
    node: WorldNode,
    agents: list[tuple[list[int], subprocess.Popen]],
    config: RunConfig,
    endpoint: str,
    prefix: str | None,
    host: str,
    port: int,
    operator_token: str,
    demo: bool,
) -> None:
    """The world's thread and the dashboard beside it, watched until one fails or Ctrl-C;
    then both stopped (the agents are the caller's)."""
    from dashboard.app import DashboardApp

    world, world_error = _world_thread(node)
    app = None
    try:
        world.start()
        try:
            app = DashboardApp(
                session, config.run_id, prefix=prefix, host=host, port=port, token=operator_token
            )
        except Exception as e:
            raise PartFailed(f"the dashboard failed to start on {host}:{port}: {e}") from e
        _print_banner(config, endpoint, demo, app)
        _watch(world, world_error, node, agents)
    finally:
        node.stop()
        world.join(timeout=5.0)
        if app is not None:
            app.stop()
        node.close()


def serve_up(
    config: RunConfig,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    listen: str | None = None,
    prefix: str | None = None,
    operator_token: str = "",
    log_level: str = "WARNING",
    demo: bool = False,
    agents_per_process: int = 1,
) -> int:
    """World (realtime), one agent process per robot (or per ``agents_per_process`` robots)
    and the dashboard; until Ctrl-C.

    The world and the dashboard share this process's zenoh session, a router listening on
    ``listen`` (``tcp/127.0.0.1:7447`` if free, else a free loopback port); the agents connect
    to it as clients, spawned before zenoh is opened here (a child forked after the parent
    opened a session hangs). ``demo`` lets the operator raise a robot's degradation. One unit:
    a part that fails stops every part (exit 1); an unusable address starts none (exit 2)."""
    if (why := _unusable(host, port, listen)) is not None:  # before anything starts
        print(f"swarm-twin up: {why}", file=sys.stderr)
        return 2
    if not operator_token and not is_loopback(host):
        operator_token = secrets.token_urlsafe(12)  # the world and the dashboard share it
    endpoint = listen or (
        DEFAULT_ENDPOINT if _endpoint_free(DEFAULT_ENDPOINT) else free_tcp_endpoint()
    )
    agent_host = endpoint.replace("0.0.0.0", "127.0.0.1")
    procs = spawn_agents(config, agent_host, prefix, log_level, agents_per_process)
    agents = list(zip(agent_groups(config.robots, agents_per_process), procs, strict=True))
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(
                session, config, prefix=prefix, operator_token=operator_token, demo=demo
            )
            _serve(
                session, node, agents, config, endpoint, prefix, host, port, operator_token, demo
            )
    except PartFailed as e:
        print(f"swarm-twin up: {e}; every part stopped", file=sys.stderr, flush=True)
        return 1
    except zenoh.ZError as e:
        print(
            f"swarm-twin up: the world's router failed on {endpoint}: {e}; every part stopped",
            file=sys.stderr,
            flush=True,
        )
        return 1
    finally:
        stop_processes(procs)
    return 0
