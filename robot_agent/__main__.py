"""``python -m robot_agent --id N ...``: the same as ``swarm-twin agent --id N ...``."""

import sys

from twin.cli import main

if __name__ == "__main__":
    sys.exit(main(["agent", *sys.argv[1:]]))
