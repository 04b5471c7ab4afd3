"""The fix-links trial: the paper campaign's own runs again with the links for a fix set.

Section 6 of docs/model.md asks whether a fix should count only over a link that works both ways
(``RunConfig.fix_links = "two_way"``: the reference, beacon or neighbour, also confirms hearing
the robot), on the strength of "an unbroken communication link" and "the root cause of failure
occurs when sensing range drops below 2m". It would make sensor-faulty robots lose their fix as
the paper reports, but might cost more blocks than "sensor degradation [...] has the least
impact on performance" allows. This trial reruns the named experiments on the stored configs
(the same seeds, so each run is paired with its stored run) with ``fix_links`` set, and
prints each run's figures beside the stored run's, and the means of both per experiment.

    python -m twin.experiments.fix_links_trial \
        --experiments ideal:0:0 sensor:5:0 sensor:5:1 combined:0:0 combined:0:1 --seeds 10

The trial was run on the one-way runs of model version 8; the reading was taken into the model
as version 9 (two-way is the default since), so on today's stored runs ``--fix-links one_way``
is the comparison and the default, ``two_way``, reruns each stored run bit for bit.

Nothing is stored; the campaign's results are untouched (a reading taken into the model is a
model version of its own, with the campaign rerun).
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
from pathlib import Path
from typing import Any

from twin.experiments.beyond.read import read_runs
from twin.experiments.cruise_trial import DEFAULT_RUNS, _experiment, stored_configs, summarise
from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig


def _run(config: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    return config, run_direct(RunConfig(**config))


def _key(config: dict[str, Any]) -> tuple:
    """A run of the campaign: its experiment and seed (what pairs a rerun with its stored run)."""
    return config["scenario"], config["faulty"], config["pfddr"], config["seed"]


def _line(label: str, s: dict[str, float]) -> str:
    return f"{label} " + " ".join(f"{k} {v:.3g}" for k, v in s.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m twin.experiments.fix_links_trial", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument(
        "--experiments",
        type=_experiment,
        nargs="+",
        default=[("ideal", 0, False), ("sensor", 5, False), ("sensor", 5, True)],
        help="SCENARIO:FAULTY:PFDDR, e.g. sensor:5:1 (combined runs are stored with faulty 0)",
    )
    ap.add_argument("--seeds", type=int, default=10, help="stored seeds per experiment")
    ap.add_argument("--fix-links", default="two_way", choices=["one_way", "two_way"])
    ap.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="a campaign's runs/ folder")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    stored = {_key(run["config"]): summarise(run) for run in read_runs(args.runs)[0]}
    configs = [
        dict(c, fix_links=args.fix_links)
        for c in stored_configs(args.runs, args.experiments, args.seeds)
    ]
    rows: dict[str, list[tuple[dict[str, float], dict[str, float]]]] = {}
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for config, result in pool.imap(_run, configs):
            name = f"{config['scenario']}:{config['faulty']}:{int(config['pfddr'])}"
            new = summarise(result)
            old = stored[_key(config)]
            rows.setdefault(name, []).append((new, old))
            seed = str(config["seed"])[:8]
            print(_line(f"{name:14s} seed {seed:8s} {args.fix_links}", new), flush=True)
            print(_line(f"{name:14s} seed {seed:8s} stored ", old), flush=True)
    print(f"\nmeans per experiment: {args.fix_links} against the stored runs of the same seeds")
    for name, pairs in sorted(rows.items()):
        for label, k in ((args.fix_links, 0), ("stored", 1)):
            group = [p[k] for p in pairs]
            means = {key: statistics.fmean(g[key] for g in group) for key in group[0]}
            print(_line(f"{name:14s} runs {len(group)} {label:8s}", means))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
