"""``swarm-twin router``: a zenoh router from the Python binding, for multi-host deployments.

The world, the agents, the dashboards and the operator connect to it as clients; with the
configs in deploy/multi-host it authenticates each of them and enforces the access-control
table. No separate zenohd binary is needed: this is zenoh's router mode in this process.
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path

import zenoh

from twin.protocol.transport import zenoh_config

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def router_config(
    listen: list[str] | tuple[str, ...] = (),
    config_file: str | None = None,
    credentials: str | None = None,
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """Router mode; loopback unless ``listen`` or the config file says otherwise."""
    if not listen and config_file is None:
        listen = [DEFAULT_LISTEN]
    conf = zenoh_config(
        mode="router", listen=listen, config_file=config_file, multicast_scouting=multicast_scouting
    )
    if credentials is not None:
        if not Path(credentials).is_file():
            raise ValueError(f"--credentials: no such file {credentials!r}")
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials)))
    return conf


def serve(conf: zenoh.Config, stop: threading.Event, out=sys.stdout) -> None:
    """Route until ``stop`` is set or Ctrl-C (SIGTERM too: the CLI turns it into Ctrl-C)."""
    endpoints = _get(conf, "listen/endpoints")
    if isinstance(endpoints, dict):  # zenoh's per-mode form {router: [...], peer: [...]}
        endpoints = endpoints.get("router", [])
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as e:
        raise ValueError(f"cannot start the router on {', '.join(endpoints)}: {e}") from None
    with session:
        acl = _acl_summary(conf)
        print(
            f"swarm-twin router {session.info.zid()} listening on {', '.join(endpoints)} ({acl})",
            file=out,
            flush=True,
        )
        try:
            stop.wait()
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (the CLI turns it into this)
            pass
    print("swarm-twin router: stopped", file=out, flush=True)


def _get(conf: zenoh.Config, key: str):
    return json.loads(conf.get_json(key))


def _acl_summary(conf: zenoh.Config) -> str:
    auth = _get(conf, "transport/auth/usrpwd/dictionary_file")
    acl = _get(conf, "access_control/enabled")
    parts = [
        "user/password auth" if auth else "no auth",
        "access control on" if acl else "no access control",
    ]
    return ", ".join(parts)


def add_router_parser(sub) -> None:
    """The ``router`` subcommand of ``swarm-twin``."""
    p = sub.add_parser(
        "router",
        help="a zenoh router for multi-host deployments "
        "(world, agents and dashboards connect to it as clients)",
    )
    p.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default: {DEFAULT_LISTEN}, or the "
        "config file's); tcp/0.0.0.0:7447 serves other machines",
    )
    p.add_argument(
        "--config",
        "-c",
        metavar="FILE.json5",
        help="zenoh JSON5 config, e.g. deploy/multi-host/router.json5",
    )
    p.add_argument(
        "--credentials",
        metavar="FILE",
        help="user:password lines for user/password auth (overrides the config's)",
    )
    p.add_argument(
        "--multicast-scouting",
        action="store_true",
        help="answer multicast scouting (off by default)",
    )
    p.set_defaults(func=cmd_router)


def cmd_router(parser, args) -> int:
    conf = router_config(args.listen, args.config, args.credentials, args.multicast_scouting)
    serve(conf, threading.Event())
    return 0
