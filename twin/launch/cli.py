"""swarm-twin: the command line of the twin.

swarm-twin run --scenario motor --faulty 5 --no-pfddr --seed 3 --out result.json
swarm-twin world --scenario combined ...        # the world alone (router on 127.0.0.1:7447)
swarm-twin agent --id 3                          # one agent, connecting to that world
swarm-twin maintain --robot 3                    # operator: service robot 3's flagged parts
swarm-twin router -l tcp/0.0.0.0:7447            # multi-host: everyone else is a client
swarm-twin outcomes --seeds 10                   # the paper's experiments vs its outcomes
swarm-twin beyond                                # the beyond-the-paper page from its runs
"""

from __future__ import annotations

import argparse
import os

from twin import __version__
from twin.launch.cli_args import (
    add_agents_per_process,
    add_bus_args,
    add_config_args,
    add_deploy_arg,
    field_help,
    positive_int,
    replay_linger,
    replay_speed,
    scheduler_url,
    timeout_s,
)
from twin.protocol.args import robot_id, typed
from twin.protocol.config import FIELD_HELP, allowed
from twin.protocol.process import LOG_LEVELS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-twin", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--version", action="version", version=f"swarm-twin {__version__}")
    p.add_argument(
        "--log-level",
        default=os.environ.get("SWARM_TWIN_LOG", "WARNING"),
        choices=LOG_LEVELS,
        help="what the processes log to stderr (default: $SWARM_TWIN_LOG or WARNING)",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for add in (
        _add_run,
        _add_replay,
        _add_world_and_agent,
        _add_maintain,
        _add_outcomes,
        _add_campaign,
        _add_beyond,
        _add_up,
        _add_dashboard,
    ):
        add(sub)
    from twin.launch.router import add_router_parser

    add_router_parser(sub)
    return p


def subcommands(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """:func:`build_parser`'s command parsers by name (argparse keeps them in the private
    subparsers action, the only one of its positionals group)."""
    group = p._subparsers
    assert group is not None
    action = group._group_actions[0]
    assert isinstance(action, argparse._SubParsersAction)
    return action.choices


def _add_run(sub) -> None:
    """One whole run: the world and an agent per robot."""
    run = sub.add_parser("run", help="run one experiment: world + one agent process per robot")
    add_config_args(run)
    run.add_argument("--out", metavar="result.json", help="write the results file (atomically)")
    run.add_argument(
        "--in-process",
        action="store_true",
        help="world and agents in this process (same code, results identical)",
    )
    run.add_argument(
        "--transport",
        choices=["zenoh", "direct"],
        default="zenoh",
        help="with --in-process: one in-memory zenoh session, or direct hand-over "
        "(fastest, for campaigns)",
    )
    run.add_argument("--quiet", "-q", action="store_true", help="no progress line")
    run.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="record every message of the run's bus into this MCAP file "
        "(written atomically; replay it with swarm-twin replay)",
    )
    add_agents_per_process(run)
    add_bus_args(run, "router")


def _add_replay(sub) -> None:
    """A recorded run published back onto the bus."""
    from dashboard.serve import add_dashboard_args

    rep = sub.add_parser(
        "replay",
        help="publish a recorded run (swarm-twin run --record) back onto the bus, as if live",
    )
    rep.add_argument("file", metavar="FILE.mcap", help="a recording made by --record")
    rep.add_argument(
        "--run-id",
        default=None,
        type=typed("run_id"),
        help="publish under this run id (default: the recorded one)",
    )
    rep.add_argument(
        "--speed",
        type=replay_speed,
        default=1.0,
        help="times the recorded pace, in [0, 1000]; 0: as fast as possible (default: 1)",
    )
    rep.add_argument("--as-fast-as-possible", action="store_true", help="same as --speed 0")
    rep.add_argument("--loop", action="store_true", help="start again at the end")
    rep.add_argument(
        "--paused",
        action="store_true",
        help="start paused (resume with a ReplayCommand on <root>/replay/cmd)",
    )
    rep.add_argument(
        "--linger",
        type=replay_linger,
        default=5.0,
        metavar="SECONDS",
        help="stay up this long after the end (or until a stop command), so slow "
        "subscribers get the last messages (default: 5)",
    )
    rep.add_argument(
        "--stay",
        action="store_true",
        help="stay up after the end, until Ctrl-C or a stop command, so a dashboard's "
        "timeline can seek back (instead of --linger)",
    )
    rep.add_argument(
        "--dashboard",
        action="store_true",
        help="also serve the dashboard, with a timeline to seek, play and pause "
        "(implies --stay; see --host, --port)",
    )
    add_dashboard_args(rep)
    rep.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    add_bus_args(rep, "router")


def _add_world_and_agent(sub) -> None:
    """The processes of one run, each alone: the world, one agent."""
    from robot_agent.host import add_agent_args

    world = sub.add_parser("world", help="run the world process alone")
    add_config_args(world)
    world.add_argument(
        "--out", metavar="result.json", help="write the results file (atomically) when the run ends"
    )
    world.add_argument(
        "--operator-token",
        default=os.environ.get("SWARM_TWIN_TOKEN"),
        help="require this token on maintenance commands (default: $SWARM_TWIN_TOKEN, else none)",
    )
    world.add_argument("--quiet", "-q", action="store_true", help="no progress line")
    add_bus_args(world, "router")

    agent = sub.add_parser("agent", help="run one robot's agent process")
    add_agent_args(agent)


def _add_maintain(sub) -> None:
    """The operator's command: service a robot's flagged subsystems."""
    from twin.protocol import params as P

    maintain = sub.add_parser("maintain", help="operator: service a robot's flagged subsystems")
    maintain.add_argument(
        "--robot", type=robot_id, required=True, help="the robot to service (its id, from 1)"
    )
    maintain.add_argument(
        "--subsystem",
        action="append",
        choices=P.SUBSYSTEMS,
        help="only this subsystem (repeatable; default: all flagged)",
    )
    maintain.add_argument("--token", help="operator token (or $SWARM_TWIN_TOKEN)")
    maintain.add_argument(
        "--run-id",
        default="default",
        type=typed("run_id"),
        help="the run whose world services it (default: default)",
    )
    maintain.add_argument(
        "--timeout",
        type=timeout_s,
        default=5.0,
        metavar="SECONDS",
        help="how long to wait for the world's reply, in (0, 3600] (default: 5)",
    )
    add_bus_args(maintain, "client")


def _add_outcomes(sub) -> None:
    """The paper's experiments, checked against its outcomes."""
    from twin.protocol import params as P

    out = sub.add_parser("outcomes", help="the paper's experiments, checked against its outcomes")
    out.add_argument(
        "--seeds",
        type=positive_int,
        default=10,
        help="runs per experiment, seeds 0 to N-1, an integer >= 1 (default: 10)",
    )
    out.add_argument(
        "--duration",
        type=typed("duration"),
        default=P.RUN_DURATION,
        metavar="SECONDS",
        help=field_help("duration", P.RUN_DURATION),
    )
    out.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="local worker processes, an integer >= 1 (default: the core count)",
    )
    out.add_argument("--out", metavar="REPORT.md", help="also write the report here")
    out.add_argument(
        "--runs-dir",
        default="results/outcomes",
        metavar="DIR",
        help="one results file per run (a rerun resumes from them; default: results/outcomes)",
    )


def _add_campaign(sub) -> None:
    """A grid of experiments from a TOML file, or the paper's 390 runs."""
    camp = sub.add_parser(
        "campaign",
        help="run a grid of experiments from a TOML file "
        "(or 'paper': the paper's 390 runs), resumable",
    )
    camp.add_argument(
        "file",
        metavar="FILE.toml|paper",
        nargs="?",
        help="a campaign file (a grid over run options: twin/experiments/plan.py) "
        "or paper (the paper's 390 runs)",
    )
    camp.add_argument("--out", metavar="DIR", help="runs/, runs.csv, figures/, report.md")
    camp.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="local worker processes (default: the core count)",
    )
    camp.add_argument(
        "--scheduler",
        type=scheduler_url,
        metavar="tcp://HOST:PORT",
        help="run on this Dask distributed scheduler instead (pip install "
        "'swarm-twin[cluster]'; workers need swarm-twin installed)",
    )
    camp.add_argument(
        "--report-only",
        metavar="DIR",
        help="rewrite DIR's figures and report.md from its stored runs, run "
        "nothing (with FILE: rebuild runs.csv from DIR/runs/ first)",
    )
    camp.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the runs recorded as failed (a resume skips them)",
    )


def _add_beyond(sub) -> None:
    """The beyond-the-paper page, from the stored runs of its campaigns."""
    bey = sub.add_parser(
        "beyond",
        help="write the beyond-the-paper page (detectors, scaling) "
        "from the stored runs of its campaigns, running nothing",
    )
    bey.add_argument(
        "--results",
        default="docs/results/beyond",
        metavar="DIR",
        help="holds detectors/runs/, scaling/runs/, rtf.json; figures go to "
        "DIR/figures/ (default: docs/results/beyond)",
    )
    bey.add_argument(
        "--out",
        default="docs/results/beyond.md",
        metavar="PAGE.md",
        help="the page (default: docs/results/beyond.md)",
    )


def _add_up(sub) -> None:
    """The live twin on one machine: world, agents and the dashboard."""
    from dashboard.serve import add_dashboard_args

    up = sub.add_parser("up", help="the live twin: realtime world, agents and the dashboard")
    _add_up_run_flags(up)
    up.add_argument(
        "--listen",
        default=None,
        metavar="ENDPOINT",
        help="zenoh router endpoint (default: tcp/127.0.0.1:7447 if free)",
    )
    up.add_argument(
        "--demo",
        action="store_true",
        help="demo mode: the operator may raise a robot's degradation (default: off)",
    )
    add_agents_per_process(up)
    add_dashboard_args(up)
    add_deploy_arg(up)


def _add_up_run_flags(up: argparse.ArgumentParser) -> None:
    """``up``'s run: the RunConfig fields it offers, with the live twin's defaults."""
    from twin.protocol import params as P

    up.add_argument(
        "--robots", type=typed("robots"), default=P.N_ROBOTS, help=field_help("robots", P.N_ROBOTS)
    )
    up.add_argument(
        "--scenario",
        choices=P.SCENARIOS,
        default="combined",
        help=field_help("scenario", "combined"),
    )
    up.add_argument("--seed", type=typed("seed"), default=0, help=field_help("seed", 0))
    up.add_argument(
        "--speed",
        type=typed("speed"),
        default=1.0,
        help=f"real-time factor (2: twice as fast as real time); {allowed('speed')} (default: 1)",
    )
    up.add_argument(
        "--duration",
        type=typed("duration"),
        default=86400.0,
        metavar="SECONDS",
        help="simulated seconds; " + allowed("duration") + " (default: 86400, a day)",
    )
    # auto: a newcomer who touches nothing sees the swarm keep digging; the operator panel's
    # "automatic maintenance" box hands servicing to a person at any time (README)
    up.add_argument(
        "--maintenance",
        choices=("auto", "operator"),
        default="auto",
        help=field_help("maintenance", "auto"),
    )
    up.add_argument(
        "--pfddr",
        action=argparse.BooleanOptionalAction,
        default=True,
        help=FIELD_HELP["pfddr"] + " (default: on)",
    )
    up.add_argument(
        "--run-id", default="default", type=typed("run_id"), help=field_help("run_id", "default")
    )
    up.add_argument(
        "--spacing-patience-s",
        type=typed("spacing_patience_s"),
        default=0.0,
        metavar="SECONDS",
        help="no longer has any effect (kept for scripts): robots "
        "heading home never hold an outgoing one, by rule (docs/model.md, Traffic)",
    )


def _add_dashboard(sub) -> None:
    """A dashboard attached to a running twin."""
    from dashboard.serve import add_dashboard_args

    dash = sub.add_parser("dashboard", help="attach a dashboard to a running twin")
    dash.add_argument(
        "--run-id",
        default="default",
        type=typed("run_id"),
        help="the run to show (default: default)",
    )
    add_dashboard_args(dash)
    add_bus_args(dash, "client")
