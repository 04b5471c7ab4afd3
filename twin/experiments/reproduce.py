"""``python -m twin.experiments.reproduce DIR``: rerun stored runs and compare, field by field.

A campaign's stored results are only worth keeping while the code that made them still makes
them: a refactor must leave every stored run bit for bit the same, and a model change must bump
``MODEL_VERSION``. This reruns an evenly spread sample of ``DIR/runs/*.json`` (each file's own
``config``, lockstep, no transport) and reports each run ``identical`` or the fields that differ.
Exit status 1 when any run differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from twin.experiments.lockstep import run_direct
from twin.protocol.config import RunConfig


def differing_fields(stored: dict) -> list[str]:
    """The top-level results fields in which a rerun of ``stored``'s config differs from it.
    The rerun's config is the stored one by construction, so it is not compared: its dict
    holds fields added since the run was stored, at their defaults (which leave the model as
    it was)."""
    fresh = json.loads(json.dumps(run_direct(RunConfig(**stored["config"]))))
    return sorted(
        k for k in (set(stored) | set(fresh)) - {"config"} if stored.get(k) != fresh.get(k)
    )


def _check(path: str) -> tuple[str, list[str]]:
    return path, differing_fields(json.loads(Path(path).read_text()))


def sample(files: list[Path], n: int) -> list[Path]:
    """``n`` files spread evenly over the sorted list (all of them when there are fewer)."""
    if n >= len(files):
        return files
    step = len(files) / n
    return [files[int(k * step)] for k in range(n)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m twin.experiments.reproduce", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("results", type=Path, help="a campaign's output folder (holds runs/)")
    ap.add_argument("--runs", type=int, default=4, help="how many stored runs to rerun (>= 1)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes (>= 1)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.workers < 1:
        ap.error("--runs and --workers must be at least 1")
    files = sorted((args.results / "runs").glob("*.json"))
    if not files:
        ap.error(f"no stored runs in {args.results / 'runs'}")
    picked = [str(p) for p in sample(files, args.runs)]
    bad = 0
    with ProcessPoolExecutor(args.workers) as pool:
        for path, diff in pool.map(_check, picked):
            bad += bool(diff)
            verdict = "identical" if not diff else "DIFFERS in " + ", ".join(diff)
            print(f"{Path(path).name}: {verdict}", flush=True)
    print(f"{len(picked) - bad} of {len(picked)} stored runs reproduced bit for bit")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
