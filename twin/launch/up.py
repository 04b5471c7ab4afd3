"""``swarm-twin up``: the live twin in one command: a realtime world, one agent process per
robot and the dashboard, on this process's zenoh router."""

from __future__ import annotations

import secrets
import socket
import threading

import zenoh

from dashboard.operator import is_loopback
from dashboard.serve import wait_forever
from twin.launch.runner import spawn_agents, stop_processes
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.world.node import WorldNode

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _endpoint_free(endpoint: str) -> bool:
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, int(port)))
        except OSError:
            return False
    return True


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
) -> int:
    """World (realtime), one agent process per robot and the dashboard; until Ctrl-C.

    The world and the dashboard share this process's zenoh session, a router listening on
    ``listen`` (``tcp/127.0.0.1:7447`` if free, else a free loopback port); the agents connect
    to it as clients. Agents are spawned before zenoh is opened here (a child forked after the
    parent opened a session hangs). ``demo`` lets the operator raise a robot's degradation.
    """
    from dashboard.app import DashboardApp

    if not operator_token and not is_loopback(host):
        operator_token = secrets.token_urlsafe(12)  # the world and the dashboard share it
    endpoint = listen or (
        DEFAULT_ENDPOINT if _endpoint_free(DEFAULT_ENDPOINT) else free_tcp_endpoint()
    )
    procs = spawn_agents(config, endpoint.replace("0.0.0.0", "127.0.0.1"), prefix, log_level)
    try:
        with zenoh.open(zenoh_config(mode="router", listen=[endpoint])) as session:
            node = WorldNode(
                session, config, prefix=prefix, operator_token=operator_token, demo=demo
            )
            world = threading.Thread(target=node.run, name="world", daemon=True)
            app = None
            try:
                world.start()
                app = DashboardApp(
                    session,
                    config.run_id,
                    prefix=prefix,
                    host=host,
                    port=port,
                    token=operator_token,
                )
                _print_banner(config, endpoint, demo, app)
                wait_forever(world)
            finally:
                node.stop()
                world.join(timeout=5.0)
                if app is not None:
                    app.stop()
                node.close()
    finally:
        stop_processes(procs)
    return 0
