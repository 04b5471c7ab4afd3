"""Process shells of the dashboard: ``swarm-twin up`` and ``swarm-twin dashboard``.

python -m dashboard --connect tcp/127.0.0.1:7447 --run-id default   # attach to a twin
"""

from __future__ import annotations

import argparse
import sys

from dashboard.serve import add_dashboard_args
from dashboard.serve import main as serve

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def main(argv: list[str] | None = None) -> int:
    from twin.protocol.transport import add_zenoh_args, config_from_args

    p = argparse.ArgumentParser(
        prog="python -m dashboard",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--run-id", default="default")
    p.add_argument("--prefix", default=None)
    add_dashboard_args(p)
    add_zenoh_args(p, "client")
    args = p.parse_args(argv)
    if not args.connect and not args.listen and not args.config:
        args.connect = [DEFAULT_ENDPOINT]
    try:
        return serve(
            config_from_args(args),
            args.run_id,
            host=args.host,
            port=args.port,
            prefix=args.prefix,
            token=args.token,
        )
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
