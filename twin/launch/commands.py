"""What each ``swarm-twin`` command does, and the process entry point.

The parser is :mod:`twin.launch.cli`; a run's progress line, :mod:`twin.launch.run_progress`.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import signal
import sys

from twin.launch import cli
from twin.launch.run_progress import run_progress
from twin.protocol.config import _RULES, ConfigError, RunConfig
from twin.protocol.process import interrupted, run_entry, terminate_as_interrupt

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def config_from_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> RunConfig:
    values = {name: getattr(args, name) for name in _RULES}
    try:
        return RunConfig(**values)
    except ConfigError as e:
        field, _, why = str(e).partition(": ")
        p.error(f"argument --{field.replace('_', '-')}: {why}")


def _summary(result: dict) -> str:
    return (
        f"blocks_excavated={result['blocks_excavated']} "
        f"power_consumed_pct={result['power_consumed_pct']:.1f} "
        f"robots_depleted={result['robots_depleted']} "
        f"detections={len(result['detections'])} "
        f"tunnel_depth_m={result['tunnel_depth_m']:.2f}"
    )


def _check_out(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``--out`` is checked before the run: a bad path fails at once, not after the work."""
    from twin.experiments.files import unwritable

    if why := args.out and unwritable(args.out):
        p.error(f"argument --out: {why}")


def _write_out(args: argparse.Namespace, result: dict) -> int:
    from twin.experiments.files import save_result

    if interrupted():  # (Ctrl-C that a native call swallowed ended the loop early: no result)
        raise KeyboardInterrupt
    if not args.out:
        return 0
    where = save_result(args.out, result)
    if str(where) != str(args.out):
        print(f"could not write {args.out}; the result is in {where}", file=sys.stderr)
        return 1
    return 0


def cmd_run(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin.experiments.lockstep import run_direct
    from twin.launch import runner

    config = config_from_args(p, args)
    _check_out(p, args)
    progress = run_progress(args.quiet)
    if args.record and args.in_process and args.transport == "direct":
        p.error(
            "argument --record: --transport direct has no bus to record; use --in-process "
            "alone (records its in-memory zenoh session) or the default multi-process run"
        )
    if args.in_process and args.agents_per_process != 1:
        p.error(
            "argument --agents-per-process: for agent processes; --in-process runs every "
            "agent in this one process already"
        )
    if args.in_process and args.transport == "direct":
        result = run_direct(config, progress=progress)
    elif args.in_process and args.record:
        from twin.launch import record

        result = record.record_in_process(config, args.record, progress=progress)
    elif args.in_process:
        result = runner.run_in_process(config, progress=progress)
    else:
        if args.mode not in (None, "router"):
            p.error("argument --mode: run hosts the agents' router; allowed: router")
        if args.user or args.password_file:
            p.error(
                "argument --user: run hosts its own router for its agents; log in to "
                "another router with swarm-twin world/agent --user"
            )
        run_multiprocess = runner.run_multiprocess
        if args.record:
            from functools import partial

            from twin.launch import record

            run_multiprocess = partial(record.record_multiprocess, path=args.record)
        result = run_multiprocess(
            config,
            listen=args.listen,
            connect=args.connect,
            config_file=args.config,
            prefix=args.prefix,
            progress=progress,
            log_level=args.log_level,
            agents_per_process=args.agents_per_process,
        )
    rc = _write_out(args, result)
    print(_summary(result))
    return rc


def cmd_replay(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.launch.recording import Recording, ReplayError
    from twin.launch.replay import Replay
    from twin.protocol.transport import config_from_args as zconf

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
            replay = Replay(
                session,
                recording,
                run_id=args.run_id,
                prefix=args.prefix,
                speed=speed,
                loop=args.loop,
                paused=args.paused,
                progress=None if args.quiet else _replay_progress,
            )
            if not args.quiet:
                print(
                    f"replaying {args.file} ({recording.total} messages, "
                    f"{recording.duration_s:.1f} s) on {replay.keys.root}; "
                    f"control: {replay.keys.replay_cmd}",
                    file=sys.stderr,
                )
            linger = math.inf if args.stay or args.dashboard else args.linger
            with _replay_dashboard(args, session, replay):
                status = replay.run(linger_s=linger)
    except ReplayError as e:
        print(f"swarm-twin replay: {e}", file=sys.stderr)
        return 2
    finally:
        recording.close()
    print(f"replayed {status.messages} of {status.total} messages")
    return 0


@contextlib.contextmanager
def _replay_dashboard(args: argparse.Namespace, session, replay):
    """With ``--dashboard``: a dashboard on the replay's own session while it runs."""
    if not args.dashboard:
        yield None
        return
    from dashboard.app import DashboardApp

    app = DashboardApp(
        session,
        replay.keys.run,
        prefix=replay.keys.prefix,
        host=args.host,
        port=args.port,
        token=args.token,
    )
    print(f"dashboard: {app.url} (replay of run {replay.keys.run})", flush=True)
    try:
        yield app
    finally:
        app.stop()


def _replay_progress(s) -> None:
    state = "done" if s.done else "paused" if s.paused else f"{s.speed:g}x" if s.speed else "max"
    sys.stderr.write(
        f"  replay {s.position_s:7.1f} / {s.duration_s:.1f} s  t = {s.t:7.1f} s  "
        f"{s.messages}/{s.total} messages  {state}\n"
    )
    sys.stderr.flush()


def cmd_world(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.protocol.transport import config_from_args as zconf
    from twin.world.node import WorldNode

    config = config_from_args(p, args)
    _check_out(p, args)
    if not args.listen and not args.connect and not args.config:
        args.listen = [DEFAULT_ENDPOINT]
    with zenoh.open(zconf(args)) as session:
        node = WorldNode(
            session,
            config,
            prefix=args.prefix,
            operator_token=args.operator_token or "",
            progress=run_progress(args.quiet),
        )
        try:
            result = node.run()
        finally:
            node.close()
    rc = _write_out(args, result)
    print(_summary(result))
    return rc


def cmd_agent(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from robot_agent.host import run_agent

    return run_agent(args)


def cmd_maintain(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import zenoh

    from twin.protocol.transport import config_from_args as zconf
    from twin.protocol.transport import encoding
    from twin.protocol.wire import CommandReply, Keys, MaintainCommand, WireError, decode

    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    keys = Keys(args.run_id, args.prefix) if args.prefix else Keys(args.run_id)
    cmd = MaintainCommand(
        robot=args.robot,
        subsystems=args.subsystem or [],
        token=args.token or os.environ.get("SWARM_TWIN_TOKEN", ""),
    )
    try:
        session = zenoh.open(zconf(args, connect_timeout_ms=int(args.timeout * 1000)))
    except zenoh.ZError as e:
        print(f"cannot reach the world at {', '.join(args.connect)}: {e}", file=sys.stderr)
        return 2
    with session:
        for reply in session.get(
            keys.cmd_maintain,
            payload=cmd.to_msgpack(),
            encoding=encoding(MaintainCommand),
            timeout=args.timeout,
        ):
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
    from twin.experiments import campaign

    if args.report_only is not None:
        if args.out is not None or args.scheduler is not None:
            p.error(
                "campaign --report-only DIR: takes no --out or --scheduler (DIR is the "
                "campaign's --out)"
            )
    elif args.file is None or args.out is None:
        p.error("campaign: FILE.toml|paper and --out DIR are required (or --report-only DIR)")
    else:
        from twin.experiments.files import unwritable

        why = unwritable(args.out, directory=True)
        if why:
            p.error(f"argument --out: {why}")
    return campaign.main(
        args.file,
        args.out,
        args.workers,
        scheduler=args.scheduler,
        report_only=args.report_only,
        retry_failed=args.retry_failed,
    )


def cmd_outcomes(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin.experiments import outcomes

    return outcomes.main(args.seeds, args.duration, args.workers, args.out, args.runs_dir)


def cmd_beyond(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin.experiments.beyond import page as beyond

    return beyond.main(args.results, args.out)


def cmd_up(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from twin.launch.up import serve_up

    if args.deploy:
        from twin.launch import supervisor

        return supervisor.main(args.deploy, log_level=args.log_level)
    config = RunConfig(
        scenario=args.scenario,
        robots=args.robots,
        seed=args.seed,
        speed=args.speed,
        duration=args.duration,
        run_id=args.run_id,
        clock="realtime",
        maintenance=args.maintenance,
        pfddr=args.pfddr,
        spacing_patience_s=args.spacing_patience_s,
    )
    return serve_up(
        config,
        host=args.host,
        port=args.port,
        listen=args.listen,
        operator_token=args.token,
        log_level=args.log_level,
        demo=args.demo,
        agents_per_process=args.agents_per_process,
    )


def cmd_dashboard(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from dashboard.serve import main as serve_dashboard
    from twin.protocol.transport import config_from_args as zconf

    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    return serve_dashboard(
        zconf(args),
        args.run_id,
        host=args.host,
        port=args.port,
        prefix=args.prefix,
        token=args.token,
    )


COMMANDS = {
    "run": cmd_run,
    "replay": cmd_replay,
    "world": cmd_world,
    "agent": cmd_agent,
    "maintain": cmd_maintain,
    "outcomes": cmd_outcomes,
    "campaign": cmd_campaign,
    "beyond": cmd_beyond,
    "up": cmd_up,
    "dashboard": cmd_dashboard,
}


def build_parser() -> argparse.ArgumentParser:
    """The parser of :mod:`twin.launch.cli`, each command bound to what it does."""
    p = cli.build_parser()
    sub = cli.subcommands(p)
    for name, func in COMMANDS.items():
        sub[name].set_defaults(func=func)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=args.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    signal.signal(signal.SIGTERM, terminate_as_interrupt)
    sub = cli.subcommands(parser)[args.command]
    try:
        return args.func(sub, args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ValueError as e:  # e.g. a bad --config path or endpoint
        print(f"swarm-twin {args.command}: {e}", file=sys.stderr)
        return 2


def entry(argv: list[str] | None = None) -> None:
    """The process entry: ``main``, then exit without finalisation (``process.run_entry``)."""
    run_entry(main, argv)
