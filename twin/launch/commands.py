"""``swarm-twin``: the command line of the twin.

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
import logging
import os
import signal
import sys
import time
from typing import Any

from twin import __version__
from twin.config import _RULES, ConfigError, RunConfig, allowed

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _typed(name: str):
    """argparse type for config field ``name``: validates with the config's own rule."""
    kind, _ = _RULES[name]

    def parse(text: str) -> Any:
        try:
            value: Any = int(text) if kind == "int" else float(text) if kind == "float" else text
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {kind} in {allowed(name)}, got {text!r}"
            ) from None
        from twin.config import _check

        try:
            _check(name, value)
        except ConfigError as e:
            raise argparse.ArgumentTypeError(str(e).split(": ", 1)[1]) from None
        return value

    parse.__name__ = kind
    return parse


def add_config_args(p: argparse.ArgumentParser) -> None:
    """One flag per RunConfig field (``--tunnel-width-m``...), defaults from RunConfig."""
    d = RunConfig()
    g = p.add_argument_group("experiment")
    for name, (kind, choices) in _RULES.items():
        flag = "--" + name.replace("_", "-")
        default = getattr(d, name)
        if kind == "bool":
            g.add_argument(flag, action=argparse.BooleanOptionalAction, default=default,
                           help=f"(default: {default})")
        elif kind == "choice":
            g.add_argument(flag, choices=choices, default=default, help=f"(default: {default})")
        else:
            g.add_argument(flag, type=_typed(name), default=default, metavar=kind.upper(),
                           help=f"{allowed(name)} (default: {default})")


def config_from_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> RunConfig:
    values = {name: getattr(args, name) for name in _RULES}
    try:
        return RunConfig(**values)
    except ConfigError as e:
        field, _, why = str(e).partition(": ")
        p.error(f"argument --{field.replace('_', '-')}: {why}")


def _zenoh(p: argparse.ArgumentParser, default_mode: str) -> None:
    from twin.transport import add_zenoh_args

    add_zenoh_args(p, default_mode)
    p.add_argument("--prefix", default=None, help="key-expression prefix (default: swarm/@v1)")


def _progress_printer(quiet: bool):
    if quiet:
        return None
    start = time.monotonic()
    tty = sys.stderr.isatty()
    last = [-1]

    def show(t: float, duration: float) -> None:
        pct = int(100 * t / duration)
        if not tty and pct // 10 == last[0] // 10:
            return
        last[0] = pct
        wall = time.monotonic() - start
        rate = t / wall if wall > 0 else 0.0
        eta = (duration - t) / rate if rate > 0 else 0.0
        end = "\r" if tty and t < duration else "\n"
        sys.stderr.write(f"  t = {t:7.1f} / {duration:.0f} s  {pct:3d}%  "
                         f"{rate:6.1f}x real time  ETA {eta:5.0f} s{end}")
        sys.stderr.flush()

    return show


def _summary(result: dict) -> str:
    return (f"blocks_excavated={result['blocks_excavated']} "
            f"power_consumed_pct={result['power_consumed_pct']:.1f} "
            f"robots_depleted={result['robots_depleted']} "
            f"detections={len(result['detections'])} "
            f"tunnel_depth_m={result['tunnel_depth_m']:.2f}")


def _check_out(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``--out`` is checked before the run: a bad path fails at once, not after the work."""
    from twin.results import unwritable

    why = args.out and unwritable(args.out)
    if why:
        p.error(f"argument --out: {why}")


def _write_out(args: argparse.Namespace, result: dict) -> int:
    from twin.results import save_result

    if not args.out:
        return 0
    where = save_result(args.out, result)
    if str(where) != str(args.out):
        print(f"could not write {args.out}; the result is in {where}", file=sys.stderr)
        return 1
    return 0


def cmd_run(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin import runner

    config = config_from_args(p, args)
    _check_out(p, args)
    progress = _progress_printer(args.quiet)
    if args.record and args.in_process and args.transport == "direct":
        p.error("argument --record: --transport direct has no bus to record; use --in-process "
                "alone (records its in-memory zenoh session) or the default multi-process run")
    if args.in_process and args.transport == "direct":
        result = runner.run_direct(config, progress=progress)
    elif args.in_process and args.record:
        from twin import record

        result = record.record_in_process(config, args.record, progress=progress)
    elif args.in_process:
        result = runner.run_in_process(config, progress=progress)
    else:
        if args.mode not in (None, "router"):
            p.error("argument --mode: run hosts the agents' router; allowed: router")
        if args.user or args.password_file:
            p.error("argument --user: run hosts its own router for its agents; log in to "
                    "another router with swarm-twin world/agent --user")
        run_multiprocess = runner.run_multiprocess
        if args.record:
            from functools import partial

            from twin import record

            run_multiprocess = partial(record.record_multiprocess, path=args.record)
        result = run_multiprocess(
            config, listen=args.listen, connect=args.connect, config_file=args.config,
            prefix=args.prefix, progress=progress, log_level=args.log_level,
        )
    rc = _write_out(args, result)
    print(_summary(result))
    return rc


def cmd_replay(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.replay import Recording, Replay, ReplayError
    from twin.transport import config_from_args as zconf

    try:
        recording = Recording(args.file)
    except ReplayError as e:
        print(f"swarm-twin replay: {e}", file=sys.stderr)
        return 2
    if not args.listen and not args.connect and not args.config:
        args.listen = [DEFAULT_ENDPOINT]
    speed = 0.0 if args.as_fast_as_possible else args.speed
    try:
        with zenoh.open(zconf(args)) as session:
            replay = Replay(session, recording, run_id=args.run_id, prefix=args.prefix,
                            speed=speed, loop=args.loop, paused=args.paused,
                            progress=None if args.quiet else _replay_progress)
            if not args.quiet:
                print(f"replaying {args.file} ({recording.total} messages, "
                      f"{recording.duration_s:.1f} s) on {replay.keys.root}; "
                      f"control: {replay.keys.replay_cmd}", file=sys.stderr)
            status = replay.run(linger_s=args.linger)
    except ReplayError as e:
        print(f"swarm-twin replay: {e}", file=sys.stderr)
        return 2
    finally:
        recording.close()
    print(f"replayed {status.messages} of {status.total} messages")
    return 0


def _replay_progress(s) -> None:
    state = "done" if s.done else "paused" if s.paused else f"{s.speed:g}x" if s.speed else "max"
    sys.stderr.write(f"  replay {s.position_s:7.1f} / {s.duration_s:.1f} s  t = {s.t:7.1f} s  "
                     f"{s.messages}/{s.total} messages  {state}\n")
    sys.stderr.flush()


def _replay_speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1000.0:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1000] (0: as fast as "
                                         f"possible), got {text!r}")
    return value


def _replay_linger(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 86400.0:
        raise argparse.ArgumentTypeError(f"must be seconds in [0, 86400], got {text!r}")
    return value


def cmd_world(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.transport import config_from_args as zconf
    from twin.world_node import WorldNode

    config = config_from_args(p, args)
    _check_out(p, args)
    if not args.listen and not args.connect and not args.config:
        args.listen = [DEFAULT_ENDPOINT]
    with zenoh.open(zconf(args)) as session:
        node = WorldNode(session, config, prefix=args.prefix,
                         operator_token=args.operator_token or "",
                         progress=_progress_printer(args.quiet))
        try:
            result = node.run()
        finally:
            node.close()
    rc = _write_out(args, result)
    print(_summary(result))
    return rc


def cmd_agent(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from robot_agent.node import AgentNode
    from twin.transport import config_from_args as zconf

    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    with zenoh.open(zconf(args)) as session:
        node = AgentNode(session, args.id, run_id=args.run_id, prefix=args.prefix)
        try:
            node.run()
        finally:
            node.close()
    return 0


def cmd_maintain(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.transport import config_from_args as zconf
    from twin.wire import CommandReply, Keys, MaintainCommand, WireError, decode

    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    keys = Keys(args.run_id, args.prefix) if args.prefix else Keys(args.run_id)
    cmd = MaintainCommand(robot=args.robot, subsystems=args.subsystem or [],
                          token=args.token or os.environ.get("SWARM_TWIN_TOKEN", ""))
    try:
        session = zenoh.open(zconf(args, connect_timeout_ms=int(args.timeout * 1000)))
    except zenoh.ZError as e:
        print(f"cannot reach the world at {', '.join(args.connect)}: {e}", file=sys.stderr)
        return 2
    with session:
        for reply in session.get(keys.cmd_maintain, payload=cmd.to_msgpack(), timeout=args.timeout):
            if reply.ok is None:
                continue
            try:
                answer = decode(CommandReply, reply.ok.payload.to_bytes())
            except WireError as e:
                print(f"invalid reply from the world: {e}", file=sys.stderr)
                return 2
            print(("ok: " if answer.ok else "refused: ") + answer.reason)
            return 0 if answer.ok else 1
    print(f"no world answered on {keys.cmd_maintain} within {args.timeout} s", file=sys.stderr)
    return 2


def cmd_campaign(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin import campaign

    if args.report_only is not None:
        if args.out is not None or args.scheduler is not None:
            p.error("campaign --report-only DIR: takes no --out or --scheduler (DIR is the "
                    "campaign's --out)")
    elif args.file is None or args.out is None:
        p.error("campaign: FILE.toml|paper and --out DIR are required (or --report-only DIR)")
    else:
        from twin.results import unwritable

        why = unwritable(args.out, directory=True)
        if why:
            p.error(f"argument --out: {why}")
    return campaign.main(args.file, args.out, args.workers, scheduler=args.scheduler,
                         report_only=args.report_only, retry_failed=args.retry_failed)


def _scheduler(text: str) -> str:
    from twin.campaign import parse_scheduler

    try:
        return parse_scheduler(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def cmd_outcomes(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin import outcomes

    return outcomes.main(args.seeds, args.duration, args.workers, args.out, args.runs_dir)


def cmd_beyond(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin import beyond

    return beyond.main(args.results, args.out)


def build_parser() -> argparse.ArgumentParser:
    from twin import params as P

    p = argparse.ArgumentParser(prog="swarm-twin", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"swarm-twin {__version__}")
    p.add_argument("--log-level", default=os.environ.get("SWARM_TWIN_LOG", "WARNING"),
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run one experiment: world + one agent process per robot")
    add_config_args(run)
    run.add_argument("--out", metavar="result.json", help="write the results file (atomically)")
    run.add_argument("--in-process", action="store_true",
                     help="world and agents in this process (same code, results identical)")
    run.add_argument("--transport", choices=["zenoh", "direct"], default="zenoh",
                     help="with --in-process: one in-memory zenoh session, or direct hand-over "
                          "(fastest, for campaigns)")
    run.add_argument("--quiet", "-q", action="store_true", help="no progress line")
    run.add_argument("--record", metavar="FILE.mcap",
                     help="record every message of the run's bus into this MCAP file "
                          "(written atomically; replay it with swarm-twin replay)")
    _zenoh(run, "router")
    run.set_defaults(func=cmd_run)

    rep = sub.add_parser("replay", help="publish a recorded run (swarm-twin run --record) back "
                         "onto the bus, as if live")
    rep.add_argument("file", metavar="FILE.mcap")
    rep.add_argument("--run-id", default=None, type=_typed("run_id"),
                     help="publish under this run id (default: the recorded one)")
    rep.add_argument("--speed", type=_replay_speed, default=1.0,
                     help="times the recorded pace, in [0, 1000]; 0: as fast as possible "
                          "(default: 1)")
    rep.add_argument("--as-fast-as-possible", action="store_true", help="same as --speed 0")
    rep.add_argument("--loop", action="store_true", help="start again at the end")
    rep.add_argument("--paused", action="store_true",
                     help="start paused (resume with a ReplayCommand on <root>/replay/cmd)")
    rep.add_argument("--linger", type=_replay_linger, default=5.0, metavar="SECONDS",
                     help="stay up this long after the end (or until a stop command), so slow "
                          "subscribers get the last messages (default: 5)")
    rep.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    _zenoh(rep, "router")
    rep.set_defaults(func=cmd_replay)

    world = sub.add_parser("world", help="run the world process alone")
    add_config_args(world)
    world.add_argument("--out", metavar="result.json")
    world.add_argument("--operator-token", default=os.environ.get("SWARM_TWIN_TOKEN"),
                       help="require this token on maintenance commands")
    world.add_argument("--quiet", "-q", action="store_true")
    _zenoh(world, "router")
    world.set_defaults(func=cmd_world)

    agent = sub.add_parser("agent", help="run one robot's agent process")
    agent.add_argument("--id", type=_robot_id, required=True, help="robot id, 1..N")
    agent.add_argument("--run-id", default="default", type=_typed("run_id"))
    _zenoh(agent, "client")
    agent.set_defaults(func=cmd_agent)

    maintain = sub.add_parser("maintain", help="operator: service a robot's flagged subsystems")
    maintain.add_argument("--robot", type=_robot_id, required=True)
    maintain.add_argument("--subsystem", action="append", choices=P.SUBSYSTEMS,
                          help="only this subsystem (repeatable; default: all flagged)")
    maintain.add_argument("--token", help="operator token (or $SWARM_TWIN_TOKEN)")
    maintain.add_argument("--run-id", default="default", type=_typed("run_id"))
    maintain.add_argument("--timeout", type=float, default=5.0)
    _zenoh(maintain, "client")
    maintain.set_defaults(func=cmd_maintain)
    out = sub.add_parser("outcomes", help="the paper's experiments, checked against its outcomes")
    out.add_argument("--seeds", type=_positive_int, default=10)
    out.add_argument("--duration", type=_typed("duration"), default=P.RUN_DURATION)
    out.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1)
    out.add_argument("--out", metavar="REPORT.md", help="also write the report here")
    out.add_argument("--runs-dir", default="results/outcomes",
                     help="one results file per run (a rerun resumes from them)")
    out.set_defaults(func=cmd_outcomes)

    camp = sub.add_parser("campaign", help="run a grid of experiments from a TOML file "
                          "(or 'paper': the paper's 390 runs), resumable")
    camp.add_argument("file", metavar="FILE.toml|paper", nargs="?")
    camp.add_argument("--out", metavar="DIR", help="runs/, runs.csv, figures/, report.md")
    camp.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                      help="local worker processes (default: the core count)")
    camp.add_argument("--scheduler", type=_scheduler, metavar="tcp://HOST:PORT",
                      help="run on this Dask distributed scheduler instead (pip install "
                           "'swarm-twin[cluster]'; workers need swarm-twin installed)")
    camp.add_argument("--report-only", metavar="DIR",
                      help="rewrite DIR's figures and report.md from its stored runs, run "
                           "nothing (with FILE: rebuild runs.csv from DIR/runs/ first)")
    camp.add_argument("--retry-failed", action="store_true",
                      help="run again the runs recorded as failed (a resume skips them)")
    camp.set_defaults(func=cmd_campaign)
    bey = sub.add_parser("beyond", help="write the beyond-the-paper page (detectors, scaling) "
                         "from the stored runs of its campaigns, running nothing")
    bey.add_argument("--results", default="docs/results/beyond", metavar="DIR",
                     help="holds detectors/runs/, scaling/runs/, rtf.json; figures go to "
                          "DIR/figures/ (default: docs/results/beyond)")
    bey.add_argument("--out", default="docs/results/beyond.md", metavar="PAGE.md",
                     help="the page (default: docs/results/beyond.md)")
    bey.set_defaults(func=cmd_beyond)
    _add_dashboard_parsers(sub)
    from twin.router import add_router_parser

    add_router_parser(sub)
    return p


def cmd_up(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from dashboard.__main__ import serve_up

    if args.deploy:
        from twin import supervisor

        return supervisor.main(args.deploy, log_level=args.log_level)
    config = RunConfig(scenario=args.scenario, robots=args.robots, seed=args.seed,
                       speed=args.speed, duration=args.duration, run_id=args.run_id,
                       clock="realtime", maintenance="operator", pfddr=True,
                       spacing_patience_s=args.spacing_patience_s)
    return serve_up(config, host=args.host, port=args.port, listen=args.listen,
                    operator_token=args.token, log_level=args.log_level, demo=args.demo)


def cmd_dashboard(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from dashboard.__main__ import serve_dashboard
    from twin.transport import config_from_args as zconf

    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    return serve_dashboard(zconf(args), args.run_id, host=args.host, port=args.port,
                           prefix=args.prefix, token=args.token)


def _add_dashboard_parsers(sub) -> None:
    from dashboard.__main__ import add_dashboard_args
    from twin import params as P

    up = sub.add_parser("up", help="the live twin: realtime world, agents and the dashboard")
    up.add_argument("--robots", type=_typed("robots"), default=P.N_ROBOTS)
    up.add_argument("--scenario", choices=P.SCENARIOS, default="combined")
    up.add_argument("--seed", type=_typed("seed"), default=0)
    up.add_argument("--speed", type=_typed("speed"), default=1.0, help="real-time factor")
    up.add_argument("--duration", type=_typed("duration"), default=86400.0,
                    help="simulated seconds (default: a day)")
    up.add_argument("--run-id", default="default", type=_typed("run_id"))
    up.add_argument("--listen", default=None, metavar="ENDPOINT",
                    help="zenoh router endpoint (default: tcp/127.0.0.1:7447 if free)")
    up.add_argument("--spacing-patience-s", type=_typed("spacing_patience_s"), default=0.0,
                    metavar="SECONDS", help="no longer has any effect (kept for scripts): robots "
                    "heading home never hold an outgoing one, by rule (docs/model.md, Traffic)")
    up.add_argument("--demo", action="store_true",
                    help="demo mode: the operator may raise a robot's degradation (default: off)")
    add_dashboard_args(up)
    from twin.supervisor import add_deploy_arg

    add_deploy_arg(up)
    up.set_defaults(func=cmd_up)

    dash = sub.add_parser("dashboard", help="attach a dashboard to a running twin")
    dash.add_argument("--run-id", default="default", type=_typed("run_id"))
    add_dashboard_args(dash)
    _zenoh(dash, "client")
    dash.set_defaults(func=cmd_dashboard)


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return int(text)


def _robot_id(text: str) -> int:
    from twin.wire import MAX_ROBOT_ID

    if not text.isdigit() or not 1 <= int(text) <= MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f"must be an integer in [1, {MAX_ROBOT_ID}], got {text!r}")
    return int(text)


def _terminate(signum, frame):  # SIGTERM -> the same clean path as Ctrl-C
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _terminate)
    sub = parser._subparsers._group_actions[0].choices[args.command]
    try:
        return args.func(sub, args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ValueError as e:  # e.g. a bad --config path or endpoint
        print(f"swarm-twin {args.command}: {e}", file=sys.stderr)
        return 2


def entry(argv: list[str] | None = None) -> None:
    """The process entry point: ``main``, then exit without interpreter finalisation.

    Every file has been written (atomically) and every session closed by then; what finalisation
    would add is the killing of zenoh's native callback threads, which aborts the process now and
    then ("FATAL: exception not rethrown") instead of exiting with its code.
    """
    try:
        code = main(argv)
    except SystemExit as e:  # argparse errors and --help
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except KeyboardInterrupt:  # a second SIGTERM / Ctrl-C while main was already unwinding
        code = 130
    # nothing is left to interrupt: a signal now must not print a traceback from a flush
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.stdout.flush()
    sys.stderr.flush()
    logging.shutdown()
    os._exit(code)


if __name__ == "__main__":
    entry()
