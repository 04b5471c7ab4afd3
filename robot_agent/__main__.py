"""``python -m robot_agent --id N ...``: the same as ``swarm-twin agent --id N ...``.

The agent's own process entry (the world and the rest of the command line are twin.launch's):
the log level comes from ``$SWARM_TWIN_LOG``, SIGTERM takes the same clean path as Ctrl-C, and
the process exits through the entry every process shares (``twin.protocol.process``).
"""

import argparse
import logging
import os
import signal
import sys

from robot_agent.host import add_agent_args, run_agent
from twin.protocol.process import LOG_LEVELS, run_entry, terminate_as_interrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="swarm-twin agent")
    add_agent_args(parser)
    args = parser.parse_args(argv)
    level = os.environ.get("SWARM_TWIN_LOG", "WARNING")
    if level not in LOG_LEVELS:
        parser.error(
            f"$SWARM_TWIN_LOG: invalid choice: {level!r} (choose from "
            f"{', '.join(repr(v) for v in LOG_LEVELS)})"
        )
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, terminate_as_interrupt)
    try:
        return run_agent(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ValueError as e:  # e.g. a bad --config path or endpoint
        print(f"swarm-twin agent: {e}", file=sys.stderr)
        return 2


def entry(argv: list[str] | None = None) -> None:
    """``main``, then exit without interpreter finalisation."""
    run_entry(main, argv)


if __name__ == "__main__":
    entry(sys.argv[1:])
