"""Zenoh session plumbing shared by every process: the zenoh-style CLI flags and the Config.

Every swarm-twin process takes the same flags as zenoh's own examples: ``--mode``,
``--connect/-e``, ``--listen/-l``, ``--config/-c FILE.json5`` and ``--multicast-scouting``.
Secure by default: multicast scouting is off and nothing listens beyond loopback unless a flag or
a config file says so.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import zenoh

MODES = ("peer", "client", "router")
#: Liveliness lease for robotics: a dead process is noticed within about a second, not zenoh's 10 s.
LEASE_MS = 1000
#: Reconnection to a lost router: first retry after 250 ms, then at most every second.
RECONNECT = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
#: Lockstep re-sends of what a lossy or broken link swallowed (a frame, an Act, a peer message):
#: the first after 0.1 s, many round trips of a healthy loopback tick, then each twice as late up
#: to 0.4 s, so that an agent merely slow on a busy machine gets a few copies, not a flood.
RESEND_FIRST_S = 0.1
RESEND_MAX_S = 0.4


class PublisherQoS(TypedDict, total=False):
    """Keyword options of ``zenoh.Session.declare_publisher`` that several publishers share."""

    congestion_control: zenoh.CongestionControl
    reliability: zenoh.Reliability


def resend_delay(previous: float | None = None) -> float:
    """The wait before the next re-send, after one that waited ``previous`` (None: the first)."""
    return RESEND_FIRST_S if previous is None else min(2.0 * previous, RESEND_MAX_S)


def add_zenoh_args(parser: argparse.ArgumentParser, default_mode: str = "peer") -> None:
    """Add the zenoh flags every swarm-twin process understands."""
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--mode",
        "-m",
        choices=MODES,
        default=None,
        help=f"zenoh session mode (default: {default_mode}, or the config file's)",
    )
    g.add_argument(
        "--connect",
        "-e",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument("--config", "-c", metavar="FILE.json5", help="zenoh JSON5 config file")
    g.add_argument(
        "--multicast-scouting",
        action="store_true",
        help="enable multicast scouting (off by default: explicit endpoints only)",
    )
    g.add_argument(
        "--user",
        metavar="NAME",
        help="log in to the router as NAME (zenoh user/password auth; deploy/README.md)",
    )
    g.add_argument(
        "--password-file",
        metavar="FILE",
        help="file holding --user's password (kept off the command line, where ps shows it)",
    )
    parser.set_defaults(_default_mode=default_mode)


def zenoh_config(
    mode: str | None = None,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | os.PathLike | None = None,
    multicast_scouting: bool = False,
    default_mode: str = "peer",
    connect_timeout_ms: int = -1,
    user: str | None = None,
    password_file: str | os.PathLike | None = None,
) -> zenoh.Config:
    """A zenoh Config from the flags; a config file is the base, flags override it.

    ``connect_timeout_ms`` -1 (long-lived processes) keeps retrying until the router is up;
    one-shot tools pass a finite value so that they fail instead of waiting forever.
    ``user`` and ``password_file`` log in to a router that checks user/password credentials.
    """
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ValueError(f"--config: no such file {str(path)!r}")
        conf = zenoh.Config.from_file(str(path))
        if connect_timeout_ms != -1:  # a one-shot tool gives up even if the file says wait
            conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(mode or default_mode))
        conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
        # A client started before its router keeps retrying instead of failing at once.
        conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
        # ...and one that lost its router (restarted) is back within about a second of it,
        # not zenoh's up-to-4 s retry period.
        conf.insert_json5("connect/retry", json.dumps(RECONNECT))
    if mode is not None:
        if mode not in MODES:
            raise ValueError(f"--mode: must be one of {', '.join(MODES)}, got {mode!r}")
        conf.insert_json5("mode", json.dumps(mode))
    if config_file is None or multicast_scouting:
        conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    elif config_file is None:
        # Never listen on zenoh's default 0.0.0.0 port unless asked to.
        conf.insert_json5("listen/endpoints", "[]")
    if user is not None or password_file is not None:
        user_, password = read_credentials(user, password_file)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user_))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


def read_credentials(user: str | None, password_file: str | os.PathLike | None) -> tuple[str, str]:
    """``--user`` and the password in ``--password-file`` (first line), both required."""
    if not user:
        raise ValueError("--user: a user name is required with --password-file")
    if ":" in user:
        raise ValueError(f"--user: must not contain ':', got {user!r}")
    if password_file is None:
        raise ValueError("--password-file: required with --user")
    path = Path(password_file)
    if not path.is_file():
        raise ValueError(f"--password-file: no such file {str(path)!r}")
    lines = path.read_text(encoding="utf-8").splitlines()
    password = lines[0].strip() if lines else ""
    if not password:
        raise ValueError(f"--password-file: {str(path)!r} must hold a non-empty password")
    return user, password


def config_from_args(args: argparse.Namespace, connect_timeout_ms: int = -1) -> zenoh.Config:
    return zenoh_config(
        connect_timeout_ms=connect_timeout_ms,
        mode=args.mode,
        connect=args.connect,
        listen=args.listen,
        config_file=args.config,
        multicast_scouting=args.multicast_scouting,
        default_mode=getattr(args, "_default_mode", "peer"),
        user=getattr(args, "user", None),
        password_file=getattr(args, "password_file", None),
    )


_ENCODINGS: dict[str, zenoh.Encoding] = {}


def encoding(message: type) -> zenoh.Encoding:
    """The zenoh Encoding a wire message goes out with: msgpack, its schema the message's class
    name (``application/msgpack;SenseFrame``), so that a recorder or another client knows what
    a sample holds without guessing from its key."""
    name = message.__name__
    got = _ENCODINGS.get(name)
    if got is None:
        got = _ENCODINGS[name] = zenoh.Encoding("application/msgpack").with_schema(name)
    return got


def in_memory_config() -> zenoh.Config:
    """A session that talks to nobody but itself: one session shared by all components of a
    process routes their messages in memory, with no sockets."""
    return zenoh_config(mode="peer", listen=(), connect=())


def subscriber_callback(callback, inline: bool):
    """``callback`` for ``declare_subscriber``: as zenoh-python runs it by default (a thread of
    its own, one hand-over per sample) or, ``inline``, in the thread that delivers the sample
    (on one in-memory session: the publisher's, within its ``put``; about 2.5 us a sample
    against 85-105 us here). An inline callback must never block for long."""
    return zenoh.handlers.Callback(callback, indirect=False) if inline else callback


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` (loopback by default) that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A loopback TCP endpoint on a port that is free right now."""
    return f"tcp/{host}:{free_port(host)}"


def unix_endpoint(directory: str | None = None) -> str:
    """A unix-socket endpoint in a fresh private directory (loopback by construction)."""
    d = directory or tempfile.mkdtemp(prefix="swarm-twin-")
    return f"unixsock-stream/{os.path.join(d, 'z.sock')}"


def undeclare_all(entities: list) -> None:
    """Undeclare subscribers, queryables, publishers and tokens (before the session closes:
    a process that exits holding a callback subscriber can hang), forgetting each; an entity
    whose session is already gone is skipped."""
    while entities:
        e = entities.pop()
        try:
            e.undeclare()
        except Exception:  # zenoh raises if the session closed first; nothing left to undo
            pass
