"""The beyond-the-paper page's figures: matplotlib ``Figure`` objects drawn from stored runs,
and their PNG files written atomically, with no metadata that varies between runs."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING

from twin.experiments.beyond.stats import (
    CONTROL,
    LATE_DC,
    MEDIAN,
    MEDIAN_DIAG,
    METRIC_GETTERS,
    REACTIVE,
    SUBSYSTEMS,
    TREND,
    TREND_DIAG,
    Arm,
    cfg,
    label,
    mean_sd,
    repair_delays,
    rtf_modes,
    run_detections,
    scaling_variant,
    values,
)
from twin.experiments.files import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

COLOURS = {
    CONTROL: "tab:red",
    MEDIAN: "tab:blue",
    REACTIVE: "tab:orange",
    TREND: "tab:green",
    MEDIAN_DIAG: "tab:purple",
    TREND_DIAG: "tab:olive",
}


def save_png(fig: Figure, figures: Path, stem: str) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    path = figures / f"{stem}.png"
    atomic_write_bytes(path, buf.getvalue())
    return path


def spread(n: int) -> list[float]:
    # a deterministic strip spread: the same runs draw the same file
    return [((k * 0.618034) % 1.0 - 0.5) * 0.3 for k in range(n)]


def _metric_bars(axes, metrics, arms: list[Arm], combined: dict[Arm, list[dict]]) -> None:
    """One panel per metric: a bar (mean ± sd) per arm, each run a dot."""
    for ax, (key, ylabel) in zip(axes[:3], metrics, strict=True):
        for i, a in enumerate(arms):
            ys = values(combined.get(a, []), METRIC_GETTERS[key])
            m = mean_sd(ys)
            if m is None:
                continue
            ax.bar(i, m[0], yerr=m[1], color=COLOURS.get(a, "tab:grey"), alpha=0.7, capsize=4)
            ax.scatter(
                [i + j for j in spread(len(ys))], ys, color="black", s=8, alpha=0.5, zorder=3
            )
        ax.set_xticks(
            range(len(arms)), [label(a).replace(" (", "\n(") for a in arms], fontsize="small"
        )
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)


def _dc_at_detection_boxes(ax, arms: list[Arm], combined: dict[Arm, list[dict]]) -> None:
    """Boxes of the dc at detection per subsystem, one per detecting arm, dotted at LATE_DC."""
    detecting = [a for a in arms if a[0]]
    width = 0.8 / max(1, len(detecting))
    for k, a in enumerate(detecting):
        data, pos = [], []
        for s, sub in enumerate(SUBSYSTEMS):
            xs = [float(d["dc"]) for r in combined.get(a, []) for d in run_detections(r, sub)]
            if xs:
                data.append(xs)
                pos.append(s + (k - (len(detecting) - 1) / 2) * width)
        if data:
            bp = ax.boxplot(
                data,
                positions=pos,
                widths=width * 0.9,
                showfliers=False,
                patch_artist=True,
                manage_ticks=False,
            )
            for box in bp["boxes"]:
                box.set_facecolor(COLOURS.get(a, "tab:grey"))
                box.set_alpha(0.6)
            ax.plot(
                [], [], color=COLOURS.get(a, "tab:grey"), linewidth=6, alpha=0.6, label=label(a)
            )
    ax.axhline(LATE_DC, color="grey", linestyle=":", linewidth=1)
    ax.set_xticks(range(len(SUBSYSTEMS)), SUBSYSTEMS)
    ax.set_ylabel("dc at detection")
    ax.grid(axis="y", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="x-small", loc="best")


def _repair_delay_boxes(ax, delays: list) -> None:
    """Boxes (each repair a dot) of the time from detection to repair, per arm."""
    ax.boxplot([xs for _, xs in delays], showfliers=False)
    for i, (a, xs) in enumerate(delays, start=1):
        ax.scatter(
            [i + j for j in spread(len(xs))],
            xs,
            s=6,
            alpha=0.3,
            color=COLOURS.get(a, "tab:grey"),
            zorder=3,
        )
    ax.set_xticks(
        range(1, len(delays) + 1),
        [label(a).replace(" (", "\n(") for a, _ in delays],
        fontsize="small",
    )
    ax.set_ylabel("detection to repair (s)")
    ax.grid(axis="y", alpha=0.3)


def fig_compare(arms: list[Arm], combined: dict[Arm, list[dict]]) -> Figure:
    """Bars (mean ± sd, each run a dot) of blocks, power, depleted, and the dc at detection."""
    from matplotlib.figure import Figure

    metrics = [
        ("blocks", "blocks excavated"),
        ("power", "power consumed (% of a battery)"),
        ("depleted", "robots depleted per run"),
    ]
    delays = [(a, [x for r in combined.get(a, []) for x in repair_delays(r)]) for a in arms]
    delays = [(a, xs) for a, xs in delays if xs]
    fig = Figure(figsize=(15 + 3 * bool(delays), 3.8), layout="constrained")
    axes = fig.subplots(
        1, 4 + bool(delays), gridspec_kw={"width_ratios": [1, 1, 1, 1.6] + [1] * bool(delays)}
    )
    _metric_bars(axes, metrics, arms, combined)
    _dc_at_detection_boxes(axes[3], arms, combined)
    if delays:
        _repair_delay_boxes(axes[4], delays)
    fig.suptitle(
        "combined scenario: mean ± sd over seeds (dots: runs); dc at detection per "
        "subsystem (dotted: dc 0.3)" + ("; time from detection to repair" if delays else "")
    )
    return fig


def fig_excavation(arms: list[Arm], combined: dict[Arm, list[dict]]) -> Figure | None:
    from matplotlib.figure import Figure

    data = [
        (a, [float(d["dc"]) for r in combined.get(a, []) for d in run_detections(r, "excavation")])
        for a in arms
    ]
    data = [(a, xs) for a, xs in data if xs]
    if not data:
        return None
    fig = Figure(figsize=(2.0 * len(data) + 2.5, 3.8), layout="constrained")
    ax = fig.subplots()
    ax.boxplot([xs for _, xs in data], showfliers=False)
    for i, (a, xs) in enumerate(data, start=1):
        ax.scatter(
            [i + j for j in spread(len(xs))],
            xs,
            s=8,
            alpha=0.4,
            color=COLOURS.get(a, "tab:grey"),
            zorder=3,
        )
    ax.set_xticks(
        range(1, len(data) + 1),
        [label(a).replace(" + ", "\n+ ") + f"\n(n={len(xs)})" for a, xs in data],
        fontsize="small",
    )
    ax.axhline(LATE_DC, color="grey", linestyle=":", linewidth=1)
    ax.set_ylabel("excavation dc at detection")
    ax.set_title("excavation faults: dc when flagged (combined; dotted: dc 0.3)")
    ax.grid(axis="y", alpha=0.3)
    return fig


SCALING_PANELS = (
    ("blocks", "blocks excavated"),
    ("blocks_per_robot", "blocks per robot"),
    ("energy_per_block", "energy per block (% of a battery)"),
    ("depleted", "robots depleted"),
    ("chain_breaks", "comm-chain breaks"),
    ("localisation_losses", "localisation losses"),
)


def fig_scaling(runs: list[dict]) -> Figure:
    from matplotlib.figure import Figure

    variant = scaling_variant(runs)
    variants = sorted({variant(r) for r in runs})
    colours = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")
    fig = Figure(figsize=(15, 8), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    sizes = sorted({int(cfg(r, "robots", 0)) for r in runs})
    lines = [(v, pf) for v in variants for pf in (False, True)]
    for ax, (key, ylabel) in zip(axes, SCALING_PANELS, strict=True):
        for k, (v, pf) in enumerate(lines):
            sel = [r for r in runs if bool(cfg(r, "pfddr", True)) == pf and variant(r) == v]
            means = [
                (
                    n,
                    mean_sd(
                        values(
                            [r for r in sel if int(cfg(r, "robots", 0)) == n], METRIC_GETTERS[key]
                        )
                    ),
                )
                for n in sizes
            ]
            pts = [(n, m) for n, m in means if m is not None]
            if not pts:
                continue
            # a small sideways shift keeps equal means of the lines all visible
            shift = 1.0 + 0.06 * (k - (len(lines) - 1) / 2) / max(1, len(lines) - 1)
            name = ("PFDDR" if pf else "no PFDDR") + (f" ({v})" if v else "")
            if v == "scenario ideal":
                name = "ideal control"
            ax.errorbar(
                [n * shift for n, _ in pts],
                [m[0] for _, m in pts],
                yerr=[m[1] for _, m in pts],
                marker="s" if pf else "o",
                color=colours[k % len(colours)],
                linestyle="-" if pf else "--",
                capsize=3,
                label=name,
            )
        ax.set_xscale("log")
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        label_panel(ax, "robots", ylabel)
    fig.suptitle("swarm size: mean ± sd over seeds")
    return fig


def label_panel(ax, xlabel: str, ylabel: str) -> None:
    """A panel's axis labels, grid and (if it has lines) a small legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")


def fig_rtf(rows: list[dict]) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for mode in rtf_modes(rows):
        pts = sorted(
            (r["robots"], r["rtf"]) for r in rows if r["mode"] == mode and not math.isnan(r["rtf"])
        )
        ax.plot([n for n, _ in pts], [x for _, x in pts], marker="o", label=mode)
    ax.axhline(1.0, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("robots")
    ax.set_ylabel("real-time factor (simulated s / wall s)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title("real-time factor of the twin against swarm size")
    return fig
