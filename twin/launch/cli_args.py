"""The flags and flag types the ``swarm-twin`` commands share (the parser: twin.launch.cli).

Each type names the allowed range in its error, so a bad argument says what it may be.
"""

from __future__ import annotations

import argparse

from twin.protocol.args import typed
from twin.protocol.config import _RULES, FIELD_HELP, RunConfig, allowed


def add_config_args(p: argparse.ArgumentParser) -> None:
    """One flag per RunConfig field (``--tunnel-width-m``...), defaults from RunConfig."""
    d = RunConfig()
    g = p.add_argument_group("experiment")
    for name, (kind, choices) in _RULES.items():
        flag = "--" + name.replace("_", "-")
        default = getattr(d, name)
        if kind == "bool":
            g.add_argument(
                flag,
                action=argparse.BooleanOptionalAction,
                default=default,
                help=f"{FIELD_HELP[name]} (default: {'on' if default else 'off'})",
            )
        elif kind == "choice":
            g.add_argument(
                flag,
                choices=choices,
                default=default,
                help=f"{FIELD_HELP[name]} (default: {default})",
            )
        else:
            g.add_argument(
                flag,
                type=typed(name),
                default=default,
                metavar=kind.upper(),
                help=f"{FIELD_HELP[name]}; {allowed(name)} (default: {default})",
            )


def field_help(name: str, default) -> str:
    """A RunConfig field's help with its allowed values and this command's default."""
    kind = _RULES[name][0]
    what = FIELD_HELP[name]
    if kind in ("int", "float"):
        what += f"; {allowed(name)}"
    return f"{what} (default: {default})"


def add_bus_args(p: argparse.ArgumentParser, default_mode: str) -> None:
    from twin.protocol.transport import add_zenoh_args

    add_zenoh_args(p, default_mode)
    p.add_argument("--prefix", default=None, help="key-expression prefix (default: swarm/@v1)")


def add_agents_per_process(p: argparse.ArgumentParser) -> None:
    """``--agents-per-process``: how many robots' agents share an OS process (issue 14)."""
    p.add_argument(
        "--agents-per-process",
        type=agents_per_process,
        default=1,
        metavar="K",
        help="host K robots' agents in each agent process, each with its own zenoh session, "
        "keys and liveliness token: for swarms larger than the machine's cores; an integer "
        "in [1, 1000] (default: 1, a process per robot)",
    )


def agents_per_process(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 1000:
        raise argparse.ArgumentTypeError(f"must be an integer in [1, 1000], got {text!r}")
    return int(text)


def replay_speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1000.0:
        raise argparse.ArgumentTypeError(
            f"must be a number in [0, 1000] (0: as fast as possible), got {text!r}"
        )
    return value


def replay_linger(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 86400.0:
        raise argparse.ArgumentTypeError(f"must be seconds in [0, 86400], got {text!r}")
    return value


def scheduler_url(text: str) -> str:
    from twin.experiments.runs import parse_scheduler

    try:
        return parse_scheduler(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def timeout_s(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 < value <= 3600.0:
        raise argparse.ArgumentTypeError(f"must be seconds in (0, 3600], got {text!r}")
    return value


def positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return int(text)


def add_deploy_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--deploy",
        metavar="FILE.toml",
        default=None,
        help="run and supervise this host's processes from a deploy file "
        "(see deploy/launch/); the other flags of `up` are then unused",
    )
