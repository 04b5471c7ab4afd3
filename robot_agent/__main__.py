"""``python -m robot_agent --id N ...``: the same as ``swarm-twin agent --id N ...``.

The agent's own process entry (the world and the rest of the command line are twin.launch's):
the log level comes from ``$SWARM_TWIN_LOG``, SIGTERM takes the same clean path as Ctrl-C, and
the process exits without interpreter finalisation, as ``twin.launch.commands.entry`` does.
"""

import argparse
import logging
import os
import signal
import sys

from robot_agent.node import add_agent_args, run_agent

LOG_LEVELS = ["DEBUG", "INFO", "WARNING", "ERROR"]


def _terminate(signum, frame):  # SIGTERM -> the same clean path as Ctrl-C
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="swarm-twin agent")
    add_agent_args(parser)
    args = parser.parse_args(argv)
    level = os.environ.get("SWARM_TWIN_LOG", "WARNING")
    if level not in LOG_LEVELS:
        parser.error(f"$SWARM_TWIN_LOG: invalid choice: {level!r} (choose from "
                     f"{', '.join(repr(v) for v in LOG_LEVELS)})")
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return run_agent(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ValueError as e:  # e.g. a bad --config path or endpoint
        print(f"swarm-twin agent: {e}", file=sys.stderr)
        return 2


def entry(argv: list[str] | None = None) -> None:
    """``main``, then exit without interpreter finalisation (see twin.launch.commands.entry)."""
    try:
        code = main(argv)
    except SystemExit as e:  # argparse errors and --help
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except KeyboardInterrupt:  # a second SIGTERM / Ctrl-C while main was already unwinding
        code = 130
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.stdout.flush()
    sys.stderr.flush()
    logging.shutdown()
    os._exit(code)


if __name__ == "__main__":
    entry(sys.argv[1:])
