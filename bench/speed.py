"""Real-time factor of one 5-robot run: simulated seconds per wall second, per transport.

    python -m bench.speed [--duration 900] [--variants direct,in-memory,multiprocess]

Every variant runs the same World and RobotAgent code on the same config and seed; the results
must be identical, and the benchmark says so. The figures are ratios measured in one run, side
by side, so that they compare on any machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from twin.experiments.files import dumps_result
from twin.experiments.lockstep import run_direct
from twin.launch.runner import run_in_process, run_multiprocess
from twin.protocol.config import RunConfig

VARIANTS = {
    "direct": run_direct,  # one thread, no transport (campaigns)
    "in-memory": run_in_process,  # threads on one shared in-memory zenoh session
    "multiprocess": run_multiprocess,  # world + one agent OS process per robot over tcp loopback
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.speed",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--duration", type=float, default=900.0, help="simulated seconds per run")
    p.add_argument("--robots", type=int, default=5)
    p.add_argument("--scenario", default="combined")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--variants",
        default="direct,multiprocess",
        help=f"comma-separated, of {', '.join(VARIANTS)}",
    )
    args = p.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    for n in names:
        if n not in VARIANTS:
            p.error(f"argument --variants: {n!r} is not one of {', '.join(VARIANTS)}")
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}"
    )
    print(
        f"# {args.robots} robots, {args.scenario}, {args.duration:.0f} simulated s, "
        f"seed {args.seed}, lockstep"
    )
    print(f"{'variant':<14}{'wall s':>9}{'sim s / wall s':>17}{'ticks/s':>10}  result")
    results = {}
    rates = {}
    for n in names:
        config = RunConfig(
            scenario=args.scenario,
            robots=args.robots,
            seed=args.seed,
            duration=args.duration,
            run_id=f"bench-{n}-{os.getpid()}",
        )
        t0 = time.perf_counter()
        result = VARIANTS[n](config)
        wall = time.perf_counter() - t0
        result["config"].pop("run_id")
        results[n] = dumps_result(result)
        rates[n] = args.duration / wall
        print(
            f"{n:<14}{wall:9.1f}{rates[n]:17.1f}{rates[n] * 100:10.0f}  "
            f"blocks={result['blocks_excavated']} depleted={result['robots_depleted']}"
        )
    if len(names) > 1:
        base = names[0]
        for n in names[1:]:
            print(f"# {n} / {base}: {rates[n] / rates[base]:.3f}")
        same = len(set(results.values())) == 1
        print(f"# identical results across variants: {'yes' if same else 'NO'}")
        return 0 if same else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
