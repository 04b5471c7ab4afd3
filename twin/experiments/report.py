"""A campaign's ``report.md``: its runs, the paper's outcomes against ours, the figures.

Written at the end of every ``swarm-twin campaign`` (local or on a cluster), and again from the
stored runs alone, running nothing, with ``swarm-twin campaign --report-only DIR``. The outcome
checks are ``twin.experiments.outcomes``' (the same as ``swarm-twin outcomes``): each of the paper's
outcomes (docs/MODEL_NOTES.md, last section) with our numbers and whether they reproduce it.
"""

from __future__ import annotations

import csv
import json
import math
import statistics
import sys
from pathlib import Path

from twin.experiments import figures, outcomes
from twin.experiments.files import atomic_write_bytes
from twin.protocol.config import _RULES

_NOT_GROUPING = {"seed", "run_id", "digest"}


def read_rows(out_dir: str | Path) -> list[dict]:
    with (Path(out_dir) / "runs.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _results(out_dir: Path, rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        if r.get("status") == "ok":
            path = out_dir / "runs" / f"{r['digest']}.json"
            try:
                out.append(json.loads(path.read_text()))
            except (OSError, ValueError):
                continue  # runs.csv older than the store: report what is readable
    return out


def _fmt(xs: list[float], digits: int = 1) -> str:
    xs = [x for x in xs if not math.isnan(x)]
    if not xs:
        return "-"
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return f"{statistics.fmean(xs):.{digits}f} ± {sd:.{digits}f}"


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def configurations_table(rows: list[dict]) -> str:
    """Means per configuration: rows grouped by every config field that varies (seed aside)."""
    fields = [k for k in _RULES if k not in _NOT_GROUPING and len({r.get(k) for r in rows}) > 1]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in fields), []).append(r)
    head = fields or ["(all runs)"]
    unrun = any(r.get("status") == "missing" for r in rows)
    lines = [
        "| "
        + " | ".join(head)
        + " | runs ok | failed |"
        + (" not run |" if unrun else "")
        + " blocks | power % | depleted (total) | detections / run |",
        "|" + "---|" * (len(head) + 6 + unrun),
    ]
    for key, rs in groups.items():
        ok = [r for r in rs if r.get("status") == "ok"]
        failed = sum(r.get("status") == "failed" for r in rs)
        dep = sum(int(_num(r["robots_depleted"])) for r in ok)
        det = statistics.fmean([_num(r["detections"]) for r in ok]) if ok else math.nan
        cells = list(key) if fields else ["all"]
        lines.append(
            "| "
            + " | ".join(str(c) for c in cells)
            + f" | {len(ok)} | {failed} |"
            + (f" {len(rs) - len(ok) - failed} |" if unrun else "")
            + f" {_fmt([_num(r['blocks_excavated']) for r in ok])} "
            f"| {_fmt([_num(r['power_consumed_pct']) for r in ok], 0)} | {dep} "
            f"| {'-' if math.isnan(det) else f'{det:.1f}'} |"
        )
    return "\n".join(lines)


def _sessions(out_dir: Path) -> tuple[str | None, str]:
    try:
        meta = json.loads((out_dir / "campaign.json").read_text())
    except (OSError, ValueError):
        return None, "wall time: not recorded"
    sessions = [s for s in meta.get("sessions", []) if isinstance(s, dict)]
    wall = sum(float(s.get("wall_s", 0.0)) for s in sessions)
    executed = sum(int(s.get("executed", 0)) for s in sessions)
    where = sorted({str(s.get("where", "?")) for s in sessions if s.get("executed")})
    codes = sorted({str(s["code"]) for s in sessions if s.get("executed") and s.get("code")})
    return meta.get("name"), (
        f"wall time: {wall:.0f} s over {len(sessions)} session(s), {executed} runs executed"
        + (f" ({'; '.join(where)})" if where else "")
        + (f"; made by the code at {' and '.join(codes)}" if codes else "")
    )


def render(out_dir: str | Path, rows: list[dict], name: str) -> str:
    """The report's text; also draws the figures into ``DIR/figures/``."""
    out = Path(out_dir)
    results = _results(out, rows)
    made = figures.write_all(
        out, rows, [d for r in results if r["config"]["pfddr"] for d in r["detections"]]
    )
    status = [r.get("status") for r in rows]
    _, wall = _sessions(out)
    failed = [r for r in rows if r.get("status") == "failed"]
    groups = {k: v for k, v in outcomes.group(results).items() if v}
    parts = [
        f"# Campaign {name}\n",
        f"{len(rows)} runs: {status.count('ok')} ok, {status.count('failed')} failed, "
        f"{status.count('missing')} not run yet. {wall}. One row per run, every config field "
        f"and metric: [`runs.csv`](runs.csv). Regenerate this report from the stored runs "
        f"(running nothing) with `swarm-twin campaign --report-only {out}`.\n",
    ]
    if failed:
        parts.append(
            "Failed runs (each tried twice; `swarm-twin campaign FILE --out DIR "
            "--retry-failed` tries them again):\n\n"
            + "\n".join(
                f"- `{r['digest']}` {r['scenario']} seed {r['seed']}: {r.get('error', '')[:200]}"
                for r in failed[:20]
            )
            + "\n"
        )
    parts.append(
        "## The paper's outcomes\n\n"
        "Each outcome the paper reports (docs/MODEL_NOTES.md, last section), checked "
        "on this campaign's runs of the headline experiments (isolation: all 5 robots "
        "faulty, and motor with 1 faulty robot). Each claim is judged against the "
        "tolerance in the last column (reasons: docs/model.md, section 5). "
        "`reproduced`: yes if every claim holds, partly if some do, no if none; a "
        "claim the campaign has no runs (or no results field) for is not measured."
        "\n\n" + outcomes.outcome_table(outcomes.group(results)) + "\n"
    )
    if groups:
        parts.append("## The headline experiments\n\n" + outcomes.table(groups) + "\n")
    parts.append(
        "## Every configuration\n\nMean ± standard deviation over replicates.\n\n"
        + configurations_table(rows)
        + "\n"
    )
    if made:
        parts.append(
            "## Figures\n\n"
            + "\n\n".join(
                f"![{caption}]({png})\n\n*{caption}* ([SVG]({png[:-4]}.svg))"
                for caption, png in made
            )
            + "\n"
        )
    else:
        parts.append("## Figures\n\nNo figure: no finished run yet.\n")
    return "\n".join(parts)


def write(out_dir: str | Path, name: str | None = None) -> Path:
    """Draw the figures and write ``DIR/report.md`` (atomically) from ``DIR/runs.csv``."""
    out = Path(out_dir)
    rows = read_rows(out)
    recorded, _ = _sessions(out)
    text = render(out, rows, name or recorded or out.name)
    path = out / "report.md"
    atomic_write_bytes(path, text.encode())
    return path


def main(out_dir: str, campaign=None) -> int:
    """``swarm-twin campaign --report-only DIR [FILE]``: with FILE, rebuild runs.csv from the
    stored runs first (after an interrupted campaign); run nothing."""
    out = Path(out_dir)
    if campaign is not None:
        from twin.experiments.runs import collect

        collect(campaign, out)
    elif not (out / "runs.csv").is_file():
        print(
            f"swarm-twin campaign: --report-only {out_dir}: no runs.csv there (give the "
            f"campaign FILE too, to rebuild it from {out / 'runs'})",
            file=sys.stderr,
        )
        return 2
    path = write(out, campaign.name if campaign is not None else None)
    print(f"report: {path}")
    return 0
