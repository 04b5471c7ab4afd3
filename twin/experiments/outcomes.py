"""The paper's headline experiments and its stated outcomes, checked against this twin.

    swarm-twin outcomes --seeds 10 --duration 900 --out docs/results.md

Runs ``ideal``; ``motor``, ``excavation``, ``sensor`` with 5 faulty robots with and without PFDDR;
``motor`` with 1 faulty robot without; ``combined`` with and without PFDDR; each over ``--seeds``
seeds, in local worker processes with the direct transport (the same world and agent code as
every other mode). Prints a markdown table of means and, for each outcome the paper reports
(docs/MODEL_NOTES.md, last section), whether our numbers reproduce it: each claim judged against a
numeric tolerance (``twin.experiments.claims``; the reasons in docs/model.md, section 5). Every run
is kept as a results file under ``--runs-dir`` (a campaign: see ``twin.experiments.campaign``), so
an interrupted report resumes where it stopped.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from twin.experiments.claims import GROUPS, judge
from twin.protocol.config import RunConfig


def run_all(seeds: int, duration: float, workers: int, runs_dir: Path) -> dict[str, list[dict]]:
    """Every group over seeds 0..seeds-1, as a campaign (stored per run, resumable)."""
    from twin.experiments.plan import Campaign
    from twin.experiments.runs import run_campaign

    jobs = [
        (name, RunConfig(seed=seed, duration=duration, run_id="outcomes", **fields))
        for name, fields in GROUPS
        for seed in range(seeds)
    ]
    run_campaign(Campaign("outcomes", [cfg for _, cfg in jobs]), runs_dir, workers)
    out: dict[str, list[dict]] = {name: [] for name, _ in GROUPS}
    for name, cfg in jobs:
        path = Path(runs_dir) / "runs" / f"{cfg.digest()}.json"
        if path.is_file():
            out[name].append(json.loads(path.read_text()))
    return out


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else float("nan")


def table(groups: dict[str, list[dict]]) -> str:
    lines = [
        "| experiment | runs | blocks | power % | depleted (total) | detections / run "
        "| mean dc at detection (sensor / motor / excavation) | tunnel depth m "
        "| unlocalised s/robot |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in groups.items():
        det = [d for r in runs for d in r["detections"]]

        def dc(sub: str, det: list = det) -> str:
            xs = [d["dc"] for d in det if d["subsystem"] == sub]
            return f"{_mean(xs):.2f}" if xs else "-"

        unloc = _mean([rb["time_unlocalised_s"] for r in runs for rb in r["robots"]])
        lines.append(
            f"| {name} | {len(runs)} | {_mean([r['blocks_excavated'] for r in runs]):.1f} "
            f"| {_mean([r['power_consumed_pct'] for r in runs]):.0f} "
            f"| {sum(r['robots_depleted'] for r in runs)} "
            f"| {len(det) / max(1, len(runs)):.1f} | {dc('sensor')} / {dc('motor')} / "
            f"{dc('excavation')} | {_mean([r['tunnel_depth_m'] for r in runs]):.2f} "
            f"| {unloc:.0f} |"
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class Outcome:
    """One outcome the paper reports, and what our runs show."""

    statement: str  # as MODEL_NOTES (last section) states it, or the paper where it does not
    status: str  # "yes", "no", "partly" or "not measured"
    figure: str  # our numbers, claim by claim
    tolerance: str = ""  # each claim's tolerance (docs/model.md, section 5)


def checks(g: dict[str, list[dict]]) -> list[Outcome]:
    """Each outcome the paper states, our figures, and whether they reproduce it: ``yes`` if
    every measured claim holds within its tolerance (``twin.experiments.claims``), ``no`` if
    none does,
    ``partly`` otherwise; a claim whose runs or results field the results lack is ``not
    measured`` (a custom campaign, older results), and so is an outcome with no claim measured."""
    out = []
    for statement, verdicts in judge(g):
        held = [v.held for v in verdicts if v.held is not None]
        status = (
            "not measured"
            if not held
            else "yes"
            if all(held)
            else "no"
            if not any(held)
            else "partly"
        )
        if held and len(held) < len(verdicts):
            status += f" ({len(held)} of {len(verdicts)} claims measured)"
        figure = "; ".join(
            f"{v.label}: {v.figure}" + ("" if v.held is None else " ✓" if v.held else " ✗")
            for v in verdicts
        )
        tolerance = "; ".join(f"{v.label}: {v.tolerance}" for v in verdicts)
        out.append(Outcome(statement, status, figure, tolerance))
    return out


def outcome_table(groups: dict[str, list[dict]]) -> str:
    """The outcomes as a markdown table, each claim's tolerance in the last column."""
    rows = "\n".join(
        f"| {o.statement} | {'**no**' if o.status == 'no' else o.status} "
        f"| {o.figure} | {o.tolerance} |"
        for o in checks(groups)
    )
    return (
        "| outcome (docs/MODEL_NOTES.md) | reproduced | our figures "
        "| tolerance (docs/model.md, section 5) |\n|---|---|---|---|\n" + rows
    )


def group(results: list[dict]) -> dict[str, list[dict]]:
    """Results files sorted into the headline groups by their config (a run may be in none)."""
    return {
        name: [r for r in results if all(r["config"].get(k) == v for k, v in fields.items())]
        for name, fields in GROUPS
    }


def report(
    groups: dict[str, list[dict]], seeds: int, duration: float, wall_s: float, made_by: str = ""
) -> str:
    made = f" Made by the code at {made_by}." if made_by else ""
    return (
        f"# The paper's outcomes, reproduced\n\n"
        f"{seeds} seeds per experiment, {duration:.0f} simulated s, 5 robots, lockstep "
        f"(direct transport; identical to the multi-process twin). Wall time {wall_s:.0f} s on "
        f"{os.cpu_count()} cores.{made} Regenerate with "
        f"`swarm-twin outcomes --seeds {seeds} --duration {duration:.0f}`.\n\n"
        f"{table(groups)}\n\n{outcome_table(groups)}\n"
    )


def _sessions(runs_dir: Path) -> list[dict]:
    """The sessions that ran some of the stored runs (a rerun that found them all runs none)."""
    from twin.experiments.runs import recorded_sessions

    return [x for x in recorded_sessions(runs_dir) if x.get("executed")]


def made_by(runs_dir: Path) -> str:
    """The code (commit, model version) of every session that ran the stored runs."""
    codes = dict.fromkeys(x.get("code", "code not recorded") for x in _sessions(runs_dir))
    return "; ".join(codes)


def wall_time_s(runs_dir: Path, this_session_s: float) -> float:
    """Wall time over the sessions that ran the stored runs (this one's if none is recorded)."""
    return sum(x.get("wall_s", 0.0) for x in _sessions(runs_dir)) or this_session_s


def main(seeds: int, duration: float, workers: int, out: str | None, runs_dir: str) -> int:
    t0 = time.monotonic()
    groups = run_all(seeds, duration, workers, Path(runs_dir))
    text = report(
        groups,
        seeds,
        duration,
        wall_time_s(Path(runs_dir), time.monotonic() - t0),
        made_by(Path(runs_dir)),
    )
    print(text)
    if out:
        from twin.experiments.files import atomic_write_bytes

        atomic_write_bytes(out, text.encode())
    return 0
