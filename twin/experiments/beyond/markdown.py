"""The beyond-the-paper page's frame and tables: the page being assembled (lines, headline,
missing parts, figure links, the commands that regenerate it), cell formats, markdown tables and
the arm comparison table."""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from twin.experiments.beyond.plots import save_png
from twin.experiments.beyond.stats import (
    LATE_DC,
    METRIC_GETTERS,
    SUBSYSTEMS,
    Arm,
    false_alarms,
    mean_sd,
    run_mean_dc,
    run_repair_delay,
    share_below,
    unrepaired,
    values,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DETECTORS_CMD = "swarm-twin campaign campaigns/detectors.toml --out {results}/detectors"
SCALING_CMD = "swarm-twin campaign campaigns/scaling.toml --out {results}/scaling"
RTF_CMD = "python -m bench.scaling --out {results}/rtf.json --plot {results}/rtf.png"
PAGE_CMD = "swarm-twin beyond --results {results} --out {out}"


class Page:
    def __init__(self, results: Path, out: Path):
        self.results, self.out = results, out
        self.figures = results / "figures"
        self.lines: list[str] = []
        self.missing: list[str] = []
        self.headline: list[str] = []

    def link(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.out.parent)).as_posix()

    def figure(self, fig: Figure | None, stem: str, caption: str) -> None:
        if fig is None:
            return
        path = save_png(fig, self.figures, stem)
        self.lines += ["", f"![{caption}]({self.link(path)})"]

    def cmd(self, template: str) -> str:
        return template.format(results=self.results.as_posix(), out=self.out.as_posix())


def fmt(xs: list[float], digits: int = 1) -> str:
    """mean ± sd; one run has no spread to show, so its value alone."""
    m = mean_sd(xs)
    if m is None:
        return "-"
    return f"{m[0]:.{digits}f}" if len(xs) == 1 else f"{m[0]:.{digits}f} ± {m[1]:.{digits}f}"


def pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def share_cell(share: float | None, n: int) -> str:
    return f"{pct(share)} ({n})"


def md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def arm_rows(
    arms: list[Arm], combined: dict[Arm, list[dict]], ideal: dict[Arm, list[dict]]
) -> list[list[str]]:
    """The comparison table's rows (one per metric), a column per arm."""

    def cell(a: Arm, f: Callable[[list[dict]], str]) -> str:
        return f(combined.get(a, []))

    rows = [
        ["runs (combined)"] + [str(len(combined.get(a, []))) for a in arms],
        ["blocks excavated"]
        + [cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["blocks"]))) for a in arms],
        ["power consumed, % of a battery"]
        + [cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["power"]), 0)) for a in arms],
        ["robots depleted per run"]
        + [cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["depleted"]), 2)) for a in arms],
    ]
    for sub in SUBSYSTEMS:  # (no cell(): mypy cannot type a lambda's s=sub, mypy#15459)
        dc_of = partial(run_mean_dc, subsystem=sub)
        rows.append(
            [f"dc at detection, {sub}"] + [fmt(values(combined.get(a, []), dc_of), 3) for a in arms]
        )
        rows.append(
            [f"{sub} detections with dc < {LATE_DC} (n)"]
            + [share_cell(*share_below(combined.get(a, []), sub)) for a in arms]
        )
    rows.append(
        ["detection to repair, s"]
        + [cell(a, lambda rs: fmt(values(rs, run_repair_delay))) for a in arms]
    )
    rows.append(
        ["detections never repaired"]
        + [cell(a, lambda rs: "-" if unrepaired(rs) is None else str(unrepaired(rs))) for a in arms]
    )
    rows.append(
        ["false alarms, combined runs"] + [cell(a, lambda rs: str(false_alarms(rs))) for a in arms]
    )
    rows.append(
        ["false alarms, ideal runs (runs)"]
        + [
            f"{false_alarms(ideal[a])} ({len(ideal[a])})" if ideal.get(a) else "- (no ideal runs)"
            for a in arms
        ]
    )
    return rows
