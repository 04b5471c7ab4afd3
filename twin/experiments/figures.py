"""The paper's figures from a campaign's runs.csv, as PNG and SVG in ``DIR/figures/``.

- ``blocks_vs_faulty``: blocks excavated vs number of faulty robots, one panel per fault type
  (sensor, excavation, motor), PFDDR off and on: mean ± standard deviation over replicates, each
  replicate a dot; the ideal control's mean as a dashed line.
- ``power_vs_faulty``: the swarm's power consumed (% of one battery), same layout.
- ``combination``: ideal vs combined vs combined + PFDDR: blocks, power, robots depleted.
- ``dc_at_detection``: dc of the flagged subsystem when PFDDR raised the flag, per subsystem.

Each figure is drawn only from the runs that exist: a custom campaign without some groups gets
the figures (and panels) it has data for. Drawn with matplotlib's Agg canvas (no display, no
global pyplot state); files are written atomically.
"""

from __future__ import annotations

import io
import math
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from twin.experiments.files import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FAULT_TYPES = ("sensor", "excavation", "motor")
SUBSYSTEMS = ("sensor", "motor", "excavation")
PFDDR_STYLE = {False: ("no PFDDR", "tab:red", "o"), True: ("PFDDR", "tab:blue", "s")}


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _bool(v) -> bool:
    return v is True or str(v).lower() == "true"


def _ok(rows: Iterable[dict]) -> list[dict]:
    return [r for r in rows if r.get("status") == "ok"]


def _mean_sd(xs: list[float]) -> tuple[float, float]:
    xs = [x for x in xs if not math.isnan(x)]
    if not xs:
        return math.nan, math.nan
    return statistics.fmean(xs), statistics.stdev(xs) if len(xs) > 1 else 0.0


def _save(fig: Figure, figures: Path, stem: str) -> list[str]:
    names = []
    for ext, meta in (("png", {"Software": None}), ("svg", {"Date": None, "Creator": None})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=120, bbox_inches="tight", metadata=meta)
        atomic_write_bytes(figures / f"{stem}.{ext}", buf.getvalue())
        names.append(f"{stem}.{ext}")
    return names


def _ideal(rows: list[dict], metric: str) -> float:
    return _mean_sd([_num(r[metric]) for r in rows if r["scenario"] == "ideal"])[0]


def _vs_faulty(rows: list[dict], metric: str, ylabel: str, title: str) -> Figure | None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    panels = [t for t in FAULT_TYPES if any(r["scenario"] == t for r in rows)]
    if not panels:
        return None
    fig = Figure(figsize=(4.2 * len(panels), 3.6), layout="constrained")
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    ideal = _ideal(rows, metric)
    for ax, fault in zip(axes, panels, strict=True):
        mine = [r for r in rows if r["scenario"] == fault]
        for pf, (label, colour, marker) in PFDDR_STYLE.items():
            sel = [r for r in mine if _bool(r["pfddr"]) == pf]
            if not sel:
                continue
            xs = sorted({int(_num(r["faulty"])) for r in sel})
            shift = -0.08 if not pf else 0.08
            stats = [
                _mean_sd([_num(r[metric]) for r in sel if int(_num(r["faulty"])) == x]) for x in xs
            ]
            ax.errorbar(
                [x + shift for x in xs],
                [m for m, _ in stats],
                yerr=[sd for _, sd in stats],
                color=colour,
                marker=marker,
                capsize=3,
                label=label,
            )
            ax.scatter(
                [int(_num(r["faulty"])) + shift for r in sel],
                [_num(r[metric]) for r in sel],
                color=colour,
                alpha=0.25,
                s=10,
            )
        if not math.isnan(ideal):
            ax.axhline(ideal, color="grey", linestyle="--", linewidth=1, label="ideal")
        ax.set_title(f"{fault} faults")
        ax.set_xlabel("faulty robots")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        counts = [int(_num(r["faulty"])) for r in mine]
        # whole robots: half a robot either side, even with one count (not 4.92-5.08)
        ax.set_xlim(min(counts) - 0.5, max(counts) + 0.5)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[-1].legend(loc="best", fontsize="small")
    fig.suptitle(title)
    return fig


def _combination(rows: list[dict]) -> Figure | None:
    from matplotlib.figure import Figure

    picks = [
        ("ideal", lambda r: r["scenario"] == "ideal"),
        ("combined", lambda r: r["scenario"] == "combined" and not _bool(r["pfddr"])),
        ("combined\n+ PFDDR", lambda r: r["scenario"] == "combined" and _bool(r["pfddr"])),
    ]
    bars = [(name, [r for r in rows if pick(r)]) for name, pick in picks]
    bars = [(name, sel) for name, sel in bars if sel]
    if not any(name.startswith("combined") for name, _ in bars):
        return None
    metrics = [
        ("blocks_excavated", "blocks excavated"),
        ("power_consumed_pct", "power consumed (% of a battery)"),
        ("robots_depleted", "robots depleted per run"),
    ]
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    axes = fig.subplots(1, len(metrics))
    colours = {"ideal": "tab:grey", "combined": "tab:red", "combined\n+ PFDDR": "tab:blue"}
    for ax, (metric, label) in zip(axes, metrics, strict=True):
        for i, (name, sel) in enumerate(bars):
            ys = [_num(r[metric]) for r in sel]
            m, sd = _mean_sd(ys)
            ax.bar(i, m, yerr=sd, color=colours[name], alpha=0.7, capsize=4)
            ax.scatter([i] * len(ys), ys, color="black", s=8, alpha=0.5, zorder=3)
        ax.set_xticks(range(len(bars)), [name for name, _ in bars])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("faults in combination: mean ± sd over replicates")
    return fig


def _dc_at_detection(detections: list[dict]) -> Figure | None:
    from matplotlib.figure import Figure

    data = [
        (sub, [d["dc"] for d in detections if d["subsystem"] == sub and not d.get("false_alarm")])
        for sub in SUBSYSTEMS
    ]
    data = [(sub, xs) for sub, xs in data if xs]
    if not data:
        return None
    fig = Figure(figsize=(2.2 * len(data) + 2, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.boxplot([xs for _, xs in data], showfliers=False)
    for i, (_, xs) in enumerate(data, start=1):
        # a deterministic spread of the strip (no random jitter: the same runs, the same file)
        jitter = [((k * 0.618034) % 1.0 - 0.5) * 0.3 for k in range(len(xs))]
        ax.scatter([i + j for j in jitter], xs, s=6, alpha=0.3, color="tab:blue", zorder=3)
    ax.set_xticks(range(1, len(data) + 1), [f"{sub}\n(n={len(xs)})" for sub, xs in data])
    ax.axhline(0.3, color="grey", linestyle=":", linewidth=1)
    ax.set_ylabel("dc at detection")
    ax.set_title("degradation when PFDDR flagged the subsystem")
    ax.grid(axis="y", alpha=0.3)
    return fig


def write_all(
    out_dir: str | Path, rows: list[dict], detections: list[dict] | None = None
) -> list[tuple[str, str]]:
    """Draw every figure the runs have data for; returns (caption, PNG path relative to
    out_dir) for each. ``rows``: runs.csv rows (strings or typed); ``detections``: every
    detection of every run (from the results files), for the dc plot."""
    figures = Path(out_dir) / "figures"
    rows = _ok(rows)
    made = []
    plans = [
        (
            "blocks_vs_faulty",
            "Blocks excavated vs number of faulty robots, PFDDR off and on",
            lambda: _vs_faulty(
                rows,
                "blocks_excavated",
                "blocks excavated",
                "faults in isolation: blocks excavated",
            ),
        ),
        (
            "power_vs_faulty",
            "Swarm power consumed vs number of faulty robots, PFDDR off and on",
            lambda: _vs_faulty(
                rows,
                "power_consumed_pct",
                "power consumed (% of a battery)",
                "faults in isolation: power consumed",
            ),
        ),
        ("combination", "Ideal vs combined vs combined + PFDDR", lambda: _combination(rows)),
        (
            "dc_at_detection",
            "dc at detection per subsystem (PFDDR runs)",
            lambda: _dc_at_detection(detections or []),
        ),
    ]
    for stem, caption, draw in plans:
        fig = draw()
        if fig is None:
            continue
        _save(fig, figures, stem)
        made.append((caption, f"figures/{stem}.png"))
    return made
