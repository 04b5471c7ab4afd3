"""The calibration's cruise trial: rerun experiments of the paper campaign at other cruise speeds.

The cruise speed is the one calibrated parameter that sets the swarm's throughput (docs/model.md,
section 4). This trial answers the question section 6 asks of it: would a faster cruise bring
the PFDDR outcomes closer to the paper's while the ideal control still meets the calibration's
observables (about one recharge per robot, deepest point at most 1.6 m)? It reruns the named
experiments on the paper campaign's own seeds at each cruise fraction of v_max, with the PFDDR
thresholds held at the current model's (``threshold_dc`` as stored), so that only the speed
differs, and prints one row per run and a mean per experiment and speed.

    python -m twin.experiments.cruise_trial --cruise 0.3 0.6 \
        --experiments ideal:0:0 sensor:5:1 sensor:5:0 --seeds 2

The speed is a module constant of the model (``twin.protocol.params.CRUISE_FRACTION``): each run
goes to a fresh worker process that sets it before the agents' modules are imported. Nothing is
stored; the campaign's results are untouched.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import sys
from pathlib import Path
from typing import Any

from twin.experiments.beyond.read import read_runs
from twin.protocol import params as P
from twin.protocol.config import RunConfig

DEFAULT_RUNS = Path("docs/results/paper/runs")


def _run(job: tuple[float, dict[str, Any]]) -> tuple[float, dict[str, Any], dict[str, Any]]:
    fraction, config = job
    if "robot_agent.trips" in sys.modules:  # the constant is bound at import: too late
        raise RuntimeError("cruise_trial: agent modules imported before the cruise was set")
    P.CRUISE_FRACTION = fraction
    P.CRUISE_MPS = fraction * P.V_MAX
    from twin.experiments.lockstep import run_direct  # (imports the agents: after the speed)

    return fraction, config, run_direct(RunConfig(**config))


def summarise(result: dict[str, Any]) -> dict[str, float]:
    """The figures the trial compares: blocks, recharges per robot, deepest point, robots
    that lost their fix, robots depleted, detections, the mean sensor dc at detection and the
    number of sensor detections it is the mean of."""
    robots = result["robots"]
    sensor = [d["dc"] for d in result["detections"] if d["subsystem"] == "sensor"]
    return {
        "blocks": result["blocks_excavated"],
        "power_pct": result["power_consumed_pct"],
        "recharges": sum(r["recharges"] for r in robots) / len(robots),
        "deepest_m": result["tunnel_max_depth_m"],
        "unlocalised_robots": sum(1 for r in robots if r["time_unlocalised_s"] > 0),
        "depleted": result["robots_depleted"],
        "detections": len(result["detections"]),
        "sensor_dc": statistics.fmean(sensor) if sensor else float("nan"),
        "sensor_detections": len(sensor),
    }


def _experiment(text: str) -> tuple[str, int, bool]:
    try:
        scenario, faulty, pfddr = text.split(":")
        return scenario, int(faulty), pfddr in ("1", "true", "True")
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"experiment {text!r}: expected SCENARIO:FAULTY:PFDDR, e.g. sensor:5:1"
        ) from None


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.05 <= value <= 1.0:
        raise argparse.ArgumentTypeError(
            f"cruise: {value} is outside 0.05..1 (a fraction of v_max)"
        )
    return value


def stored_configs(runs: Path, experiments, seeds: int) -> list[dict[str, Any]]:
    """The first ``seeds`` stored configs (by seed) of each experiment, as the campaign ran them."""
    found: dict[tuple[str, int, bool], list[dict[str, Any]]] = {}
    for run in read_runs(runs)[0]:
        config = run["config"]
        found.setdefault((config["scenario"], config["faulty"], config["pfddr"]), []).append(config)
    out = []
    for key in experiments:
        have = sorted(found.get(key, []), key=lambda c: c["seed"])
        if not have:
            raise SystemExit(f"cruise_trial: no stored run of {key} in {runs}")
        out.extend(have[:seeds])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m twin.experiments.cruise_trial", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--cruise", type=_fraction, nargs="+", default=[P.CRUISE_FRACTION, 0.6])
    ap.add_argument(
        "--experiments",
        type=_experiment,
        nargs="+",
        default=[("ideal", 0, False), ("sensor", 5, True), ("sensor", 5, False)],
    )
    ap.add_argument("--seeds", type=int, default=2, help="stored seeds per experiment")
    ap.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="a campaign's runs/ folder")
    ap.add_argument("--duration", type=float, default=None, help="override the runs' duration")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    configs = stored_configs(args.runs, args.experiments, args.seeds)
    if args.duration is not None:
        configs = [dict(c, duration=args.duration) for c in configs]
    jobs = [(f, c) for f in args.cruise for c in configs]
    rows: dict[tuple[float, str], list[dict[str, float]]] = {}
    # spawn, not fork: each worker imports the agents' modules only after setting the speed
    with multiprocessing.get_context("spawn").Pool(args.workers, maxtasksperchild=1) as pool:
        for fraction, config, result in pool.imap(_run, jobs):
            name = f"{config['scenario']}:{config['faulty']}:{int(config['pfddr'])}"
            s = summarise(result)
            rows.setdefault((fraction, name), []).append(s)
            print(
                f"cruise {fraction:.2f} {name:14s} seed {str(config['seed'])[:8]:8s} "
                + " ".join(f"{k} {v:.3g}" for k, v in s.items()),
                flush=True,
            )
    print("\nmeans per cruise fraction and experiment")
    for (fraction, name), group in sorted(rows.items()):
        means = {k: statistics.fmean(g[k] for g in group) for k in group[0]}
        print(
            f"cruise {fraction:.2f} {name:14s} runs {len(group)} "
            + " ".join(f"{k} {v:.3g}" for k, v in means.items())
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
