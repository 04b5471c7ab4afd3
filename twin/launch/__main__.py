"""``python -m twin.launch ...``: the same as ``swarm-twin ...``."""

from twin.launch.commands import entry

if __name__ == "__main__":
    entry()
