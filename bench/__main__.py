"""``python -m bench`` (or ``./swarm-twin bench``): run every benchmark of this folder."""

import sys

from bench import speed

if __name__ == "__main__":
    sys.exit(speed.main(sys.argv[1:]))
