"""A reading on trial: the paper campaign's own runs again with run options set.

A reading of the paper that would change the model is measured before it is taken: this reruns
the named experiments on a campaign's stored configs (the same seeds, so each run is paired with
its stored run) with ``--set FIELD=VALUE`` applied (any ``RunConfig`` field, checked by its
rules), and prints each run's figures beside the stored run's, the means of both per experiment,
and the sensor dc at detection pooled over every detection (as the report judges it).

    python -m twin.experiments.option_trial --set handshake_states=peer_tick \
        --experiments combined:0:1 sensor:0:1 sensor:5:1 --seeds 10

(model version 9's sensing array against the stored runs of model version 10, whose default
is ``averaged``.)

Nothing is stored; the campaign's results are untouched (a reading taken into the model is a
model version of its own, with the campaign rerun). ``python -m twin.experiments.fix_links_trial``
is this trial with ``--set fix_links=...``.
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
from twin.protocol.config import ConfigError, RunConfig


def _run(config: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    return config, run_direct(RunConfig(**config))


def _key(config: dict[str, Any]) -> tuple:
    """A run of the campaign: its experiment and seed (what pairs a rerun with its stored run)."""
    return config["scenario"], config["faulty"], config["pfddr"], config["seed"]


def _line(label: str, s: dict[str, float]) -> str:
    return f"{label} " + " ".join(f"{k} {v:.3g}" for k, v in s.items())


def _setting(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE``, the value typed as the field's default is (checked by the field's rules)."""
    name, sep, raw = text.partition("=")
    fields = RunConfig().to_dict()
    if not sep or name not in fields:
        raise argparse.ArgumentTypeError(
            f"--set {text!r}: expected FIELD=VALUE with FIELD one of {', '.join(sorted(fields))}"
        )
    default = fields[name]
    value: Any = raw
    try:
        if isinstance(default, bool):
            value = {"true": True, "false": False, "1": True, "0": False}[raw.lower()]
        elif isinstance(default, int):
            value = int(raw)
        elif isinstance(default, float):
            value = float(raw)
        RunConfig().replace(**{name: value})
    except (KeyError, ValueError, ConfigError) as e:
        raise argparse.ArgumentTypeError(f"--set {text!r}: {e}") from None
    return name, value


def _pooled_sensor_dc(group: list[dict[str, float]]) -> float:
    n = sum(g["sensor_detections"] for g in group)
    total = sum(g["sensor_dc"] * g["sensor_detections"] for g in group if g["sensor_detections"])
    return total / n if n else float("nan")


def main(
    argv: list[str] | None = None, prog: str = "python -m twin.experiments.option_trial"
) -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--set",
        dest="settings",
        type=_setting,
        action="append",
        required=True,
        metavar="FIELD=VALUE",
        help="a run option to set in every rerun (repeatable), e.g. handshake_states=peer_tick",
    )
    ap.add_argument(
        "--experiments",
        type=_experiment,
        nargs="+",
        default=[("ideal", 0, False), ("sensor", 5, False), ("sensor", 5, True)],
        help="SCENARIO:FAULTY:PFDDR, e.g. sensor:5:1 (combined runs are stored with faulty 0)",
    )
    ap.add_argument("--seeds", type=int, default=10, help="stored seeds per experiment")
    ap.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="a campaign's runs/ folder")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    settings = dict(args.settings)
    label = ",".join(str(v) for v in settings.values())
    stored = {_key(run["config"]): summarise(run) for run in read_runs(args.runs)[0]}
    configs = [dict(c, **settings) for c in stored_configs(args.runs, args.experiments, args.seeds)]
    rows: dict[str, list[tuple[dict[str, float], dict[str, float]]]] = {}
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for config, result in pool.imap(_run, configs):
            name = f"{config['scenario']}:{config['faulty']}:{int(config['pfddr'])}"
            new = summarise(result)
            old = stored[_key(config)]
            rows.setdefault(name, []).append((new, old))
            seed = str(config["seed"])[:8]
            print(_line(f"{name:14s} seed {seed:8s} {label}", new), flush=True)
            print(_line(f"{name:14s} seed {seed:8s} stored ", old), flush=True)
    print(f"\nmeans per experiment: {label} against the stored runs of the same seeds")
    for name, pairs in sorted(rows.items()):
        for what, k in ((label, 0), ("stored", 1)):
            group = [p[k] for p in pairs]
            means = {key: statistics.fmean(g[key] for g in group) for key in group[0]}
            means["pooled_sensor_dc"] = _pooled_sensor_dc(group)
            print(_line(f"{name:14s} runs {len(group)} {what:8s}", means))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
