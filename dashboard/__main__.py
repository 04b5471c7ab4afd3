"""Process shells of the dashboard: ``swarm-twin up`` and ``swarm-twin dashboard``.

python -m dashboard --connect tcp/127.0.0.1:7447 --run-id default   # attach to a twin
"""

from __future__ import annotations

import argparse
import secrets
import socket
import sys
import threading
import time

import zenoh

from dashboard.operator import is_loopback
from twin.config import RunConfig

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _endpoint_free(endpoint: str) -> bool:
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, int(port)))
        except OSError:
            return False
    return True


def _wait_forever(until: threading.Thread | None = None) -> None:
    """Sleep in small steps (Ctrl-C stays responsive) until ``until`` ends, if given."""
    while until is None or until.is_alive():
        time.sleep(0.2)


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
    from twin.runner import spawn_agents, stop_processes
    from twin.transport import free_tcp_endpoint, zenoh_config
    from twin.world_node import WorldNode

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
                _wait_forever(world)
            finally:
                node.stop()
                world.join(timeout=5.0)
                if app is not None:
                    app.stop()
                node.close()
    finally:
        stop_processes(procs)
    return 0


def serve_dashboard(
    conf: zenoh.Config,
    run_id: str,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    prefix: str | None = None,
    token: str = "",
) -> int:
    """Attach a dashboard to a running twin over ``conf``; until Ctrl-C."""
    from dashboard.app import DashboardApp

    with zenoh.open(conf) as session:
        app = DashboardApp(session, run_id, prefix=prefix, host=host, port=port, token=token)
        try:
            print(f"dashboard: {app.url} (run {run_id})", flush=True)
            if app.require_token:
                print(f"operator token: {app.token}", flush=True)
            _wait_forever()
        finally:
            app.stop()
    return 0


def _port(text: str) -> int:
    """A TCP port, checked at parse time: viser's server thread would otherwise raise an
    OverflowError after the world and agents are up, leaving a twin with no dashboard."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number: [1, 65535]") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port number: [1, 65535]")
    return port


def add_dashboard_args(p: argparse.ArgumentParser) -> None:
    """``--host``, ``--port`` and ``--token``, shared by ``up`` and ``dashboard``."""
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address the dashboard binds (default: 127.0.0.1, loopback only)",
    )
    p.add_argument("--port", type=_port, default=8080,
                   help="dashboard port, [1, 65535] (default: 8080)")
    p.add_argument(
        "--token",
        default="",
        help="operator token: asked of browser clients beyond loopback, sent with every command "
        "(default: one is generated and printed when --host is not loopback)",
    )


def main(argv: list[str] | None = None) -> int:
    from twin.transport import add_zenoh_args, config_from_args

    p = argparse.ArgumentParser(
        prog="python -m dashboard",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--run-id", default="default")
    p.add_argument("--prefix", default=None)
    add_dashboard_args(p)
    add_zenoh_args(p, "client")
    args = p.parse_args(argv)
    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    try:
        return serve_dashboard(
            config_from_args(args),
            args.run_id,
            host=args.host,
            port=args.port,
            prefix=args.prefix,
            token=args.token,
        )
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
