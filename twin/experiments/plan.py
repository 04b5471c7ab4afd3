"""A campaign's plan: a grid of runs from a small TOML file, each with its derived seed.

    name = "motor-sweep"
    replicates = 10          # seeds derived from the campaign seed
    seed = 0                 # the campaign seed (default 0)
    [base]                   # any `swarm-twin run` option (RunConfig field)
    robots = 5
    duration = 900
    [grid]                   # every combination of these
    scenario = ["motor", "excavation"]
    faulty = [0, 1, 2, 3, 4, 5]
    pfddr = [true, false]

``grid`` may also be an array of tables (``[[grid]]``): the runs are then the union of each
table's combinations (each over ``[base]``), a configuration listed twice run once -- a design like
"controls with pfddr off, plus each detector with pfddr on" wastes no run. A ``[[grid]]`` table
may set its own ``replicates = N`` (an integer, not a list) for its points, in place of the
top-level count: replicate ``r`` of a point has the same seed whatever the count, so raising it
keeps every stored run (a point listed in two tables gets the larger count). A top-level
``paired = ["detector", "pfddr"]`` leaves those fields out of the seed derivation: runs that differ
only in them share their world seed per replicate (paired comparisons, the same degradation
rates). Without ``paired`` seeds are derived as always.

A run's seed is derived from the campaign seed, its config and its replicate index, and written
into its config, so ``swarm-twin run`` with that config reproduces it alone. Running the plan:
:mod:`twin.experiments.runs`; the command: :mod:`twin.experiments.campaign`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.protocol.config import _RULES, ConfigError, RunConfig

_TOP_KEYS = {"name", "replicates", "seed", "base", "grid", "paired"}


class CampaignError(ValueError):
    """A campaign file that cannot be run; the text names the key."""


@dataclass(frozen=True)
class Campaign:
    name: str
    runs: list[RunConfig]


def derive_seed(
    campaign_seed: int, config: RunConfig, replicate: int, paired: tuple[str, ...] = ()
) -> int:
    """A run's seed from the campaign seed, its config (seed and the ``paired`` fields aside)
    and its replicate index."""
    fields = {**config.stable_dict(), "seed": None, "run_id": None}
    for k in paired:
        fields.pop(k, None)  # absent, not None: a later field at its default is absent too
    key = json.dumps(fields, sort_keys=True)
    h = hashlib.sha256(f"{campaign_seed}:{replicate}:{key}".encode()).hexdigest()
    return int(h[:15], 16)


def _options_text() -> str:
    return ", ".join(n for n in _RULES if n != "seed")


def _check_table(section: str, table: Any) -> None:
    if not isinstance(table, dict):
        raise CampaignError(f"{section}: must be a table")
    for k in table:
        if k not in _RULES or k == "seed":
            raise CampaignError(f"{section}.{k}: not a run option (options: {_options_text()})")


def _grid_tables(grid: Any, replicates: int) -> list[tuple[str, dict, int]]:
    """``[grid]`` or ``[[grid]]`` as (name for messages, run options, replicates) triples: a
    ``[[grid]]`` table's own ``replicates``, else the top-level ``replicates``."""
    if isinstance(grid, dict):
        tables = [("grid", grid)]
    elif isinstance(grid, list) and grid:
        tables = [(f"grid[{i}]", t) for i, t in enumerate(grid, start=1)]
    else:
        raise CampaignError(
            "grid: must be a table ([grid]) or a non-empty array of tables ([[grid]])"
        )
    out = []
    for section, table in tables:
        options = {k: v for k, v in table.items() if k != "replicates"}
        count = replicates
        if "replicates" in table:
            if section == "grid":
                raise CampaignError("grid.replicates: a [grid] table uses the top-level replicates")
            count = _replicates(f"{section}.replicates", table["replicates"])
        _check_table(section, options)
        for k, values in options.items():
            if not isinstance(values, list) or not values:
                raise CampaignError(f"{section}.{k}: must be a non-empty list")
        out.append((section, options, count))
    return out


def _replicates(where: str, value: Any) -> int:
    if type(value) is not int or not 1 <= value <= 10_000:
        raise CampaignError(f"{where}: must be an integer in [1, 10000], got {value!r}")
    return value


def _paired(doc: dict) -> tuple[str, ...]:
    paired = doc.get("paired", [])
    if not isinstance(paired, list) or not all(isinstance(k, str) for k in paired):
        raise CampaignError(f"paired: must be a list of run option names, got {paired!r}")
    for k in paired:
        if k not in _RULES or k in ("seed", "run_id"):
            raise CampaignError(
                f"paired: {k!r} is not a run option (options: "
                f"{', '.join(n for n in _RULES if n not in ('seed', 'run_id'))})"
            )
    return tuple(paired)


def load(text: str) -> Campaign:
    """Parse and expand a campaign file."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"not valid TOML: {e}") from None
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise CampaignError(f"{unknown[0]}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    name = doc.get("name", "campaign")
    replicates = _replicates("replicates", doc.get("replicates", 1))
    seed = doc.get("seed", 0)
    if type(seed) is not int or seed < 0:
        raise CampaignError(f"seed: must be a non-negative integer, got {seed!r}")
    paired = _paired(doc)
    if "grid" not in doc and "base" not in doc:
        # an empty (or truncated) file must not quietly run one default 900 s experiment
        raise CampaignError(
            "no runs: give a [base] table and/or [grid] tables of run options "
            "(see campaigns/*.toml)"
        )
    base = doc.get("base", {})
    _check_table("base", base)
    tables = _grid_tables(doc.get("grid", {}), replicates)
    several = isinstance(doc.get("grid"), list)  # one [grid] table expands exactly as it did
    points: list[tuple[RunConfig, int]] = []  # each configuration and its replicates
    index: dict[str, int] = {}  # digest -> its place in points
    for section, grid, count in tables:
        keys = sorted(grid)
        for point in itertools.product(*(grid[k] for k in keys)):
            fields = {**base, **dict(zip(keys, point, strict=True)), "run_id": "campaign"}
            try:
                config = RunConfig.from_dict(fields)
            except (ConfigError, TypeError) as e:
                where = ", ".join(f"{k}={v!r}" for k, v in zip(keys, point, strict=True))
                label = "grid point" if section == "grid" else f"{section} point"
                raise CampaignError(f"{label} {where or '(base)'}: {e}") from None
            digest = config.digest()
            if several and digest in index:
                # the same configuration from two tables is one run (seed not yet set: equal)
                i = index[digest]
                points[i] = (config, max(points[i][1], count))
                continue
            index[digest] = len(points)
            points.append((config, count))
    runs = [
        config.replace(seed=derive_seed(seed, config, r, paired))
        for config, count in points
        for r in range(count)
    ]
    return Campaign(name=name, runs=runs)


PAPER = """
name = "paper-isolation"
replicates = 10
[base]
robots = 5
duration = 900
[grid]
scenario = ["sensor", "excavation", "motor"]
faulty = [0, 1, 2, 3, 4, 5]
pfddr = [false, true]
"""


PAPER_COMBINATION = """
name = "paper-combination"
replicates = 10
[base]
robots = 5
duration = 900
[grid]
scenario = ["combined"]
pfddr = [false, true]
"""


def paper() -> Campaign:
    """The paper's evaluation: faults in isolation (360 runs) and in combination (30 runs:
    ideal control, combined without and with PFDDR)."""
    iso = load(PAPER)
    combo = load(PAPER_COMBINATION)
    ideal = load(
        PAPER_COMBINATION.replace('["combined"]', '["ideal"]').replace(
            "pfddr = [false, true]", "pfddr = [false]"
        )
    )
    return Campaign(name="paper", runs=iso.runs + ideal.runs + combo.runs)


def load_named(path: str) -> Campaign:
    """``paper`` or a campaign file."""
    return paper() if path == "paper" else load(Path(path).read_text())
