"""The dashboard's process shell: :func:`main` attaches a dashboard to a running twin.

``swarm-twin dashboard`` and ``python -m dashboard`` call it; ``swarm-twin up`` (twin.launch.up)
runs a world and its agents beside it.
"""

from __future__ import annotations

import argparse
import threading
import time

import zenoh


def wait_forever(until: threading.Thread | None = None) -> None:
    """Sleep in small steps (Ctrl-C stays responsive) until ``until`` ends, if given."""
    while until is None or until.is_alive():
        time.sleep(0.2)


def main(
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
            wait_forever()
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
    p.add_argument(
        "--port", type=_port, default=8080, help="dashboard port, [1, 65535] (default: 8080)"
    )
    p.add_argument(
        "--token",
        default="",
        help="operator token: asked of browser clients beyond loopback, sent with every command "
        "(default: one is generated and printed when --host is not loopback)",
    )
