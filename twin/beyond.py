"""``docs/results/beyond.md``: beyond the paper (issue 6), from the stored runs of its campaigns.

    swarm-twin beyond [--results docs/results/beyond] [--out docs/results/beyond.md]

Reads whatever exists of

- ``RESULTS/detectors/runs/*.json`` (``campaigns/detectors.toml``): items 1-3, the reactive
  baseline, periodic self-diagnosis and the trend predictor against the paper's PFDDR;
- ``RESULTS/scaling/runs/*.json`` (``campaigns/scaling.toml``): item 4, swarm size;
- ``RESULTS/rtf.json`` (``python -m bench.scaling --out``): the twin's real-time factor against
  swarm size, ``{"host": ..., "runs": [{"robots": n, "mode": "direct"|"lockstep"|"realtime"|
  "realtime-1x", "clock": ..., "rtf": x, "keeps_up": bool (realtime modes)}, ...]}`` (a
  ``"rows"`` list, or rows without ``mode``, keyed by ``clock``, are read too), and the
  benchmark's ``RESULTS/rtf.png`` beside it if present;

and writes the page (atomically) with its tables, its PNG figures under ``RESULTS/figures/`` and
a list of what is missing and the command that makes it. It runs nothing. Runs stored before a
field existed (``repaired_t``, ``localisation_losses``, ``comm_chain_breaks``) show ``-`` there.

Statistics: "a ± b" is the mean and sample standard deviation over the runs (seeds) of one
configuration (a lone run: its value); a per-run figure of a subsystem (mean dc at detection,
detection-to-repair time) is first averaged within the run. Shares below a dc are pooled over
every detection of the configuration's runs. dc at detection leaves out false alarms (true
dc < 0.05, counted apart), as the paper's figure does.
"""

from __future__ import annotations

import io
import json
import math
import os
import statistics
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from twin import params as P
from twin.results import atomic_write_bytes

SUBSYSTEMS = P.SUBSYSTEMS
LATE_DC = 0.3  # the paper's "caught late" line and the trend detector's horizon
TARGET_DC = 0.2
TARGET_POWER_X = 1.3
TARGET_BLOCKS_X = 0.9
TARGET_EXCAVATION_SHARE = 0.9

DETECTORS_CMD = "swarm-twin campaign campaigns/detectors.toml --out {results}/detectors"
SCALING_CMD = "swarm-twin campaign campaigns/scaling.toml --out {results}/scaling"
RTF_CMD = "python -m bench.scaling --out {results}/rtf.json --plot {results}/rtf.png"
PAGE_CMD = "swarm-twin beyond --results {results} --out {out}"

Arm = tuple[bool, str, str]  # (pfddr, detector, diagnostics)
CONTROL: Arm = (False, "median", "off")
MEDIAN: Arm = (True, "median", "off")
REACTIVE: Arm = (True, "reactive", "off")
TREND: Arm = (True, "trend", "off")
MEDIAN_DIAG: Arm = (True, "median", "periodic")
TREND_DIAG: Arm = (True, "trend", "periodic")
ARM_ORDER = (CONTROL, MEDIAN, REACTIVE, TREND, MEDIAN_DIAG, TREND_DIAG)
COLOURS = {CONTROL: "tab:red", MEDIAN: "tab:blue", REACTIVE: "tab:orange", TREND: "tab:green",
           MEDIAN_DIAG: "tab:purple", TREND_DIAG: "tab:olive"}


# ---------------------------------------------------------------- reading runs


def read_runs(runs_dir: Path) -> tuple[list[dict], list[str]]:
    """Every stored run of ``runs_dir`` (failed-run records aside) and the files not readable."""
    runs, bad = [], []
    if not runs_dir.is_dir():
        return runs, bad
    for path in sorted(runs_dir.glob("*.json")):
        if path.name.endswith(".failed.json"):
            continue
        try:
            run = json.loads(path.read_text())
        except (OSError, ValueError):
            bad.append(path.name)
            continue
        if isinstance(run, dict) and isinstance(run.get("config"), dict):
            runs.append(run)
        else:
            bad.append(path.name)
    return runs, bad


def _cfg(run: dict, key: str, default: Any) -> Any:
    return run.get("config", {}).get(key, default)


def arm(run: dict) -> Arm:
    return (bool(_cfg(run, "pfddr", True)), str(_cfg(run, "detector", "median")),
            str(_cfg(run, "diagnostics", "off")))


def label(a: Arm) -> str:
    pfddr, detector, diagnostics = a
    if not pfddr:
        name = "no PFDDR (control)" if detector == "median" else f"no PFDDR ({detector})"
    else:
        name = {"median": "PFDDR (median)"}.get(detector, detector)
    return name + (" + periodic diagnostics" if diagnostics == "periodic" else "")


def by_arm(runs: Iterable[dict], scenario: str) -> dict[Arm, list[dict]]:
    out: dict[Arm, list[dict]] = {}
    for r in runs:
        if _cfg(r, "scenario", "") == scenario:
            out.setdefault(arm(r), []).append(r)
    order = {a: i for i, a in enumerate(ARM_ORDER)}
    return dict(sorted(out.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))


# ---------------------------------------------------------------- per-run and per-group numbers


def _detections(run: dict, subsystem: str | None = None, false_alarms: bool = False) -> list:
    return [d for d in run.get("detections", []) if isinstance(d, dict)
            and (subsystem is None or d.get("subsystem") == subsystem)
            and bool(d.get("false_alarm", False)) == false_alarms]


def run_mean_dc(run: dict, subsystem: str) -> float | None:
    xs = [float(d["dc"]) for d in _detections(run, subsystem) if "dc" in d]
    return statistics.fmean(xs) if xs else None


def repair_delays(run: dict) -> list[float]:
    return [float(d["repaired_t"]) - float(d["t"]) for d in _detections(run)
            if d.get("repaired_t") is not None and "t" in d]


def run_repair_delay(run: dict) -> float | None:
    xs = repair_delays(run)
    return statistics.fmean(xs) if xs else None


def unrepaired(runs: list[dict]) -> int | None:
    """Detections never repaired, or None if the runs' detections do not record repairs (runs
    stored before ``repaired_t``)."""
    dets = [d for r in runs for d in _detections(r)]
    if dets and not any("repaired_t" in d for d in dets):
        return None
    return sum(1 for d in dets if "repaired_t" in d and d["repaired_t"] is None)


def false_alarms(runs: list[dict]) -> int:
    return sum(len(_detections(r, false_alarms=True)) for r in runs)


def share_below(runs: list[dict], subsystem: str, dc: float = LATE_DC) -> tuple[float | None, int]:
    """Share of the (non-false-alarm) detections of ``subsystem`` with dc below ``dc``, and n."""
    xs = [float(d["dc"]) for r in runs for d in _detections(r, subsystem) if "dc" in d]
    return (sum(x < dc for x in xs) / len(xs) if xs else None), len(xs)


def values(runs: list[dict], get: Callable[[dict], Any]) -> list[float]:
    out = []
    for r in runs:
        v = get(r)
        if v is not None:
            out.append(float(v))
    return out


def mean_sd(xs: list[float]) -> tuple[float, float] | None:
    if not xs:
        return None
    return statistics.fmean(xs), statistics.stdev(xs) if len(xs) > 1 else 0.0


def fmt(xs: list[float], digits: int = 1) -> str:
    """mean ± sd; one run has no spread to show, so its value alone."""
    m = mean_sd(xs)
    if m is None:
        return "-"
    return f"{m[0]:.{digits}f}" if len(xs) == 1 else f"{m[0]:.{digits}f} ± {m[1]:.{digits}f}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def _share_cell(share: float | None, n: int) -> str:
    return f"{_pct(share)} ({n})"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
            *("| " + " | ".join(r) + " |" for r in rows)]


METRIC_GETTERS = {
    "blocks": lambda r: r.get("blocks_excavated"),
    "power": lambda r: r.get("power_consumed_pct"),
    "depleted": lambda r: r.get("robots_depleted"),
    "chain_breaks": lambda r: r.get("comm_chain_breaks"),
    "localisation_losses": lambda r: r.get("localisation_losses"),
}


def arm_rows(arms: list[Arm], combined: dict[Arm, list[dict]],
             ideal: dict[Arm, list[dict]]) -> list[list[str]]:
    """The comparison table's rows (one per metric), a column per arm."""
    def cell(a: Arm, f: Callable[[list[dict]], str]) -> str:
        return f(combined.get(a, []))

    rows = [["runs (combined)"] + [str(len(combined.get(a, []))) for a in arms],
            ["blocks excavated"] + [cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["blocks"])))
                                    for a in arms],
            ["power consumed, % of a battery"] + [
                cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["power"]), 0)) for a in arms],
            ["robots depleted per run"] + [
                cell(a, lambda rs: fmt(values(rs, METRIC_GETTERS["depleted"]), 2)) for a in arms]]
    for sub in SUBSYSTEMS:
        rows.append([f"dc at detection, {sub}"] + [
            cell(a, lambda rs, s=sub: fmt(values(rs, lambda r: run_mean_dc(r, s)), 3))
            for a in arms])
        rows.append([f"{sub} detections with dc < {LATE_DC} (n)"] + [
            cell(a, lambda rs, s=sub: _share_cell(*share_below(rs, s))) for a in arms])
    rows.append(["detection to repair, s"] + [
        cell(a, lambda rs: fmt(values(rs, run_repair_delay))) for a in arms])
    rows.append(["detections never repaired"] + [
        cell(a, lambda rs: "-" if unrepaired(rs) is None else str(unrepaired(rs))) for a in arms])
    rows.append(["false alarms, combined runs"] + [cell(a, lambda rs: str(false_alarms(rs)))
                                                   for a in arms])
    rows.append(["false alarms, ideal runs (runs)"] + [
        f"{false_alarms(ideal[a])} ({len(ideal[a])})" if ideal.get(a) else "- (no ideal runs)"
        for a in arms])
    return rows


# ---------------------------------------------------------------- item 3: targets


@dataclass(frozen=True)
class Target:
    name: str
    value: str
    met: bool | None  # None: cannot be decided (no data)

    @property
    def verdict(self) -> str:
        return "no data" if self.met is None else "met" if self.met else "not met"


def targets(combined: list[dict], ideal: list[dict], control: list[dict]) -> list[Target]:
    """Item 3's targets for one detector: its combined runs, its ideal runs, and the ideal
    control (scenario ideal, PFDDR off)."""
    out = []
    if combined:
        dep = sum(values(combined, METRIC_GETTERS["depleted"]))
        out.append(Target("0 robots depleted (combined)", f"{dep:.0f}", dep == 0))
    else:
        out.append(Target("0 robots depleted (combined)", "no combined runs", None))
    if ideal:
        fa = false_alarms(ideal)
        out.append(Target("0 false alarms (ideal runs)", str(fa), fa == 0))
    else:
        out.append(Target("0 false alarms (ideal runs)", "no ideal runs", None))
    for sub in SUBSYSTEMS:
        name = f"mean dc at detection < {TARGET_DC}, {sub}"
        m = mean_sd(values(combined, lambda r, s=sub: run_mean_dc(r, s)))
        if not combined:
            out.append(Target(name, "no combined runs", None))
        elif m is None:
            # every subsystem degrades in `combined`: never flagging one is a miss, not a pass
            out.append(Target(name, "never detected", False))
        else:
            out.append(Target(name, f"{m[0]:.3f}", m[0] < TARGET_DC))
    ref_power = mean_sd(values(control, METRIC_GETTERS["power"]))
    ref_blocks = mean_sd(values(control, METRIC_GETTERS["blocks"]))
    power = mean_sd(values(combined, METRIC_GETTERS["power"]))
    blocks = mean_sd(values(combined, METRIC_GETTERS["blocks"]))
    name = f"power ≤ {TARGET_POWER_X}× ideal control"
    if power is None or ref_power is None or ref_power[0] <= 0:
        out.append(Target(name, "no ideal control" if power else "no combined runs", None))
    else:
        x = power[0] / ref_power[0]
        out.append(Target(name, f"{x:.2f}× ({power[0]:.0f} % vs {ref_power[0]:.0f} %)",
                          x <= TARGET_POWER_X))
    name = f"blocks ≥ {TARGET_BLOCKS_X:.0%} of ideal control"
    if blocks is None or ref_blocks is None or ref_blocks[0] <= 0:
        out.append(Target(name, "no ideal control" if blocks else "no combined runs", None))
    else:
        x = blocks[0] / ref_blocks[0]
        out.append(Target(name, f"{x:.0%} ({blocks[0]:.1f} vs {ref_blocks[0]:.1f})",
                          x >= TARGET_BLOCKS_X))
    return out


# ---------------------------------------------------------------- figures


def _save(fig: Figure, figures: Path, stem: str) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    path = figures / f"{stem}.png"
    atomic_write_bytes(path, buf.getvalue())
    return path


def _spread(n: int) -> list[float]:
    # a deterministic strip spread: the same runs draw the same file
    return [((k * 0.618034) % 1.0 - 0.5) * 0.3 for k in range(n)]


def fig_compare(arms: list[Arm], combined: dict[Arm, list[dict]]) -> Figure:
    """Bars (mean ± sd, each run a dot) of blocks, power, depleted, and the dc at detection."""
    metrics = [("blocks", "blocks excavated"), ("power", "power consumed (% of a battery)"),
               ("depleted", "robots depleted per run")]
    delays = [(a, [x for r in combined.get(a, []) for x in repair_delays(r)]) for a in arms]
    delays = [(a, xs) for a, xs in delays if xs]
    fig = Figure(figsize=(15 + 3 * bool(delays), 3.8), layout="constrained")
    axes = fig.subplots(1, 4 + bool(delays),
                        gridspec_kw={"width_ratios": [1, 1, 1, 1.6] + [1] * bool(delays)})
    for ax, (key, ylabel) in zip(axes[:3], metrics, strict=True):
        for i, a in enumerate(arms):
            ys = values(combined.get(a, []), METRIC_GETTERS[key])
            m = mean_sd(ys)
            if m is None:
                continue
            ax.bar(i, m[0], yerr=m[1], color=COLOURS.get(a, "tab:grey"), alpha=0.7, capsize=4)
            ax.scatter([i + j for j in _spread(len(ys))], ys, color="black", s=8, alpha=0.5,
                       zorder=3)
        ax.set_xticks(range(len(arms)), [label(a).replace(" (", "\n(") for a in arms],
                      fontsize="small")
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    ax = axes[3]
    detecting = [a for a in arms if a[0]]
    width = 0.8 / max(1, len(detecting))
    for k, a in enumerate(detecting):
        data, pos = [], []
        for s, sub in enumerate(SUBSYSTEMS):
            xs = [float(d["dc"]) for r in combined.get(a, []) for d in _detections(r, sub)]
            if xs:
                data.append(xs)
                pos.append(s + (k - (len(detecting) - 1) / 2) * width)
        if data:
            bp = ax.boxplot(data, positions=pos, widths=width * 0.9, showfliers=False,
                            patch_artist=True, manage_ticks=False)
            for box in bp["boxes"]:
                box.set_facecolor(COLOURS.get(a, "tab:grey"))
                box.set_alpha(0.6)
            ax.plot([], [], color=COLOURS.get(a, "tab:grey"), linewidth=6, alpha=0.6,
                    label=label(a))
    ax.axhline(LATE_DC, color="grey", linestyle=":", linewidth=1)
    ax.set_xticks(range(len(SUBSYSTEMS)), SUBSYSTEMS)
    ax.set_ylabel("dc at detection")
    ax.grid(axis="y", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="x-small", loc="best")
    if delays:
        ax = axes[4]
        ax.boxplot([xs for _, xs in delays], showfliers=False)
        for i, (a, xs) in enumerate(delays, start=1):
            ax.scatter([i + j for j in _spread(len(xs))], xs, s=6, alpha=0.3,
                       color=COLOURS.get(a, "tab:grey"), zorder=3)
        ax.set_xticks(range(1, len(delays) + 1),
                      [label(a).replace(" (", "\n(") for a, _ in delays], fontsize="small")
        ax.set_ylabel("detection to repair (s)")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("combined scenario: mean ± sd over seeds (dots: runs); dc at detection per "
                 "subsystem (dotted: dc 0.3)" + ("; time from detection to repair" if delays
                                                 else ""))
    return fig


def fig_excavation(arms: list[Arm], combined: dict[Arm, list[dict]]) -> Figure | None:
    data = [(a, [float(d["dc"]) for r in combined.get(a, [])
                 for d in _detections(r, "excavation")]) for a in arms]
    data = [(a, xs) for a, xs in data if xs]
    if not data:
        return None
    fig = Figure(figsize=(2.0 * len(data) + 2.5, 3.8), layout="constrained")
    ax = fig.subplots()
    ax.boxplot([xs for _, xs in data], showfliers=False)
    for i, (a, xs) in enumerate(data, start=1):
        ax.scatter([i + j for j in _spread(len(xs))], xs, s=8, alpha=0.4,
                   color=COLOURS.get(a, "tab:grey"), zorder=3)
    ax.set_xticks(range(1, len(data) + 1),
                  [label(a).replace(" + ", "\n+ ") + f"\n(n={len(xs)})" for a, xs in data],
                  fontsize="small")
    ax.axhline(LATE_DC, color="grey", linestyle=":", linewidth=1)
    ax.set_ylabel("excavation dc at detection")
    ax.set_title("excavation faults: dc when flagged (combined; dotted: dc 0.3)")
    ax.grid(axis="y", alpha=0.3)
    return fig


SCALING_PANELS = (("blocks", "blocks excavated"), ("depleted", "robots depleted"),
                  ("chain_breaks", "comm-chain breaks"),
                  ("localisation_losses", "localisation losses"))


_NOT_VARIANT = {"robots", "pfddr", "seed", "run_id", "clock", "speed"}


def scaling_variant(runs: list[dict]) -> Callable[[dict], str]:
    """What else varies between the scaling runs (scenario, corridor...) as a short text; ""
    for the plain robots x PFDDR design."""
    keys = sorted({k for r in runs for k in r.get("config", {})} - _NOT_VARIANT)
    varying = [k for k in keys if len({json.dumps(_cfg(r, k, None)) for r in runs}) > 1]
    return lambda r: ", ".join(f"{k} {_cfg(r, k, '-')}" for k in varying)


def fig_scaling(runs: list[dict]) -> Figure:
    variant = scaling_variant(runs)
    variants = sorted({variant(r) for r in runs})
    colours = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    sizes = sorted({int(_cfg(r, "robots", 0)) for r in runs})
    lines = [(v, pf) for v in variants for pf in (False, True)]
    for ax, (key, ylabel) in zip(axes, SCALING_PANELS, strict=True):
        for k, (v, pf) in enumerate(lines):
            sel = [r for r in runs if bool(_cfg(r, "pfddr", True)) == pf and variant(r) == v]
            pts = [(n, mean_sd(values([r for r in sel if int(_cfg(r, "robots", 0)) == n],
                                      METRIC_GETTERS[key]))) for n in sizes]
            pts = [(n, m) for n, m in pts if m is not None]
            if not pts:
                continue
            # a small sideways shift keeps equal means of the lines all visible
            shift = 1.0 + 0.06 * (k - (len(lines) - 1) / 2) / max(1, len(lines) - 1)
            name = ("PFDDR" if pf else "no PFDDR") + (f" ({v})" if v else "")
            ax.errorbar([n * shift for n, _ in pts], [m[0] for _, m in pts],
                        yerr=[m[1] for _, m in pts], marker="s" if pf else "o",
                        color=colours[k % len(colours)], linestyle="-" if pf else "--",
                        capsize=3, label=name)
        ax.set_xscale("log")
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_xlabel("robots")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    fig.suptitle("swarm size: mean ± sd over seeds")
    return fig


RTF_MODES = ("direct", "lockstep", "realtime", "realtime-1x")


def fig_rtf(rows: list[dict]) -> Figure:
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for mode in _modes(rows):
        pts = sorted((r["robots"], r["rtf"]) for r in rows
                     if r["mode"] == mode and not math.isnan(r["rtf"]))
        ax.plot([n for n, _ in pts], [x for _, x in pts], marker="o", label=mode)
    ax.axhline(1.0, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("robots")
    ax.set_ylabel("real-time factor (simulated s / wall s)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title("real-time factor of the twin against swarm size")
    return fig


def _modes(rows: list[dict]) -> list[str]:
    found = list(dict.fromkeys(r["mode"] for r in rows))
    return [m for m in RTF_MODES if m in found] + [m for m in found if m not in RTF_MODES]


def _rtf_doc(path: Path) -> tuple[list[dict], str] | None:
    """bench.scaling's measurements: rows {robots, mode, rtf, keeps_up}, and the host line."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    rows = doc.get("runs", doc.get("rows"))
    if not isinstance(rows, list):
        return None
    ok = []
    for r in rows:
        try:
            mode = str(r.get("mode") or r["clock"])
            ok.append({"robots": int(r["robots"]), "mode": mode, "rtf": float(r["rtf"]),
                       "keeps_up": r.get("keeps_up")})
        except (AttributeError, KeyError, TypeError, ValueError):
            continue
    how = str(doc.get("host", ""))
    if isinstance(doc.get("duration_s"), int | float):
        how += f"; {doc['duration_s']:g} simulated s per run"
    if isinstance(doc.get("speed"), int | float):
        how += f"; `realtime` asked {doc['speed']:g}x"
    return (ok, how.strip("; ")) if ok else None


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
        path = _save(fig, self.figures, stem)
        self.lines += ["", f"![{caption}]({self.link(path)})"]

    def cmd(self, template: str) -> str:
        return template.format(results=self.results.as_posix(), out=self.out.as_posix())


def _section_detectors(page: Page, runs: list[dict]) -> None:
    combined, ideal = by_arm(runs, "combined"), by_arm(runs, "ideal")
    L = page.lines
    present = list(dict.fromkeys([*combined, *ideal]))
    absent = []
    for a in ARM_ORDER:
        scens = [s for s, got in (("combined", combined), ("ideal", ideal)) if a not in got]
        if scens:
            absent.append(f"{label(a)} ({', '.join(scens)})")
    if absent:
        page.missing.append(f"detectors: no runs of {'; '.join(absent)} "
                            f"(`{page.cmd(DETECTORS_CMD)}`)")
    control = ideal.get(CONTROL, [])

    L += ["", "## 1. Reactive FDDR baseline against the paper's PFDDR", "",
          "Scenario `combined` (every subsystem of every robot degrading at its own rate); "
          "false alarms from the `ideal` runs of the same detector. Runs that differ only in "
          "the detector share their seeds (same degradation rates)."]
    arms1 = [a for a in (CONTROL, MEDIAN, REACTIVE) if a in combined or a in ideal]
    if REACTIVE in combined and MEDIAN in combined:
        b = {a: mean_sd(values(combined[a], METRIC_GETTERS["blocks"])) for a in (MEDIAN, REACTIVE)}
        p = {a: mean_sd(values(combined[a], METRIC_GETTERS["power"])) for a in (MEDIAN, REACTIVE)}
        d = {a: sum(values(combined[a], METRIC_GETTERS["depleted"])) for a in (MEDIAN, REACTIVE)}
        page.headline.append(
            f"**Reactive vs PFDDR** (combined, {len(combined[REACTIVE])} / "
            f"{len(combined[MEDIAN])} runs): blocks {b[REACTIVE][0]:.1f} vs {b[MEDIAN][0]:.1f}, "
            f"power {p[REACTIVE][0]:.0f} % vs {p[MEDIAN][0]:.0f} %, robots depleted "
            f"{d[REACTIVE]:.0f} vs {d[MEDIAN]:.0f} (in total).")
    if arms1:
        L += [""] + _table(["", *(label(a) for a in arms1)], arm_rows(arms1, combined, ideal))
        page.figure(fig_compare(arms1, combined) if any(a in combined for a in arms1) else None,
                    "reactive_vs_pfddr", "reactive vs PFDDR on combined")
    else:
        L += ["", "_No runs of these detectors yet._"]

    L += ["", "## 2. Periodic self-diagnosis of the dig tool", "",
          f"Target: ≥ {TARGET_EXCAVATION_SHARE:.0%} of excavation detections below dc_E "
          f"{LATE_DC} (combined runs), 0 false alarms in ideal runs."]
    pairs = [(a, b) for a, b in ((MEDIAN, MEDIAN_DIAG), (TREND, TREND_DIAG))
             if any(x in combined or x in ideal for x in (a, b))]
    rows, arms2 = [], []
    for pair in pairs:
        for a in pair:
            arms2.append(a)
            share, n = share_below(combined.get(a, []), "excavation")
            fa = false_alarms(ideal[a]) if a in ideal else None
            m = values(combined.get(a, []), lambda r: run_mean_dc(r, "excavation"))
            rows.append([label(a), str(len(combined.get(a, []))), str(n), fmt(m, 3),
                         _pct(share), "no data" if share is None else
                         "met" if share >= TARGET_EXCAVATION_SHARE else "not met",
                         "-" if fa is None else str(fa),
                         "no data" if fa is None else "met" if fa == 0 else "not met"])
            if a[2] == "periodic" and share is not None:
                off, n_off = share_below(combined.get(pair[0], []), "excavation")
                page.headline.append(
                    f"**{label(a)}**: {share:.0%} of {n} excavation detections below dc_E "
                    f"{LATE_DC} (target ≥ {TARGET_EXCAVATION_SHARE:.0%}: "
                    f"{'met' if share >= TARGET_EXCAVATION_SHARE else 'not met'}; without "
                    f"diagnostics {_pct(off)} of {n_off}); false alarms in ideal runs: "
                    f"{'-' if fa is None else fa} (target 0).")
    if rows:
        L += [""] + _table(["detector", "runs", "excavation detections", "mean dc_E",
                            f"share < {LATE_DC}", f"target ≥ {TARGET_EXCAVATION_SHARE:.0%}",
                            "false alarms (ideal)", "target 0"], rows)
        page.figure(fig_excavation(arms2, combined), "excavation_dc",
                    "excavation dc at detection, diagnostics off and periodic")
    else:
        L += ["", "_No runs of these detectors yet._"]

    L += ["", "## 3. Each detector against the targets", "",
          f"Targets on `combined`: 0 robots depleted, 0 false alarms in ideal runs, mean dc at "
          f"detection < {TARGET_DC} for every subsystem, swarm power ≤ {TARGET_POWER_X}× and "
          f"blocks ≥ {TARGET_BLOCKS_X:.0%} of the ideal control (scenario `ideal`, PFDDR off"
          + (f", {len(control)} runs" if control else ": **no runs**") + ")."]
    detectors = [a for a in present if a[0]]
    if detectors:
        table = {a: targets(combined.get(a, []), ideal.get(a, []), control) for a in detectors}
        names = [t.name for t in table[detectors[0]]]
        rows = [[n] + [f"{table[a][i].value}: **{table[a][i].verdict}**" for a in detectors]
                for i, n in enumerate(names)]
        rows.append(["targets met"] + [f"{sum(t.met is True for t in table[a])} of {len(names)}"
                                       for a in detectors])
        L += [""] + _table(["target", *(label(a) for a in detectors)], rows)
        for a in detectors:
            miss = [t.name for t in table[a] if t.met is not True]
            page.headline.append(
                f"**{label(a)}**: {sum(t.met is True for t in table[a])} of {len(names)} "
                "targets met" + (f"; not met or no data: {'; '.join(miss)}." if miss else "."))
    else:
        L += ["", "_No detector runs yet._"]

    if present:
        L += ["", "### Every configuration of the campaign", ""]
        L += _table(["", *(label(a) for a in present)], arm_rows(present, combined, ideal))
    others = sorted({_cfg(r, "scenario", "?") for r in runs} - {"combined", "ideal"})
    if others:
        L += ["", f"(Runs of other scenarios in the store, not used here: {', '.join(others)}.)"]


def _section_scaling(page: Page, runs: list[dict]) -> None:
    L = page.lines
    L += ["", "## 4. Scaling: swarm size", ""]
    if not runs:
        L += ["_No scaling runs yet._"]
        page.missing.append(f"scaling: no runs (`{page.cmd(SCALING_CMD)}`)")
    else:
        durations = sorted({float(_cfg(r, "duration", 0)) for r in runs})
        widths = sorted({float(_cfg(r, "tunnel_width_m", 0)) for r in runs})
        scen = sorted({str(_cfg(r, "scenario", "?")) for r in runs})
        L += [f"Scenario {', '.join(f'`{s}`' for s in scen)}, "
              f"{' / '.join(f'{d:g}' for d in durations)} s simulated, corridor "
              f"{' / '.join(f'{w:g}' for w in widths)} m; mean ± sd over seeds.", ""]
        variant = scaling_variant(runs)
        groups: dict[tuple[str, int, bool], list[dict]] = {}
        for r in runs:
            groups.setdefault((variant(r), int(_cfg(r, "robots", 0)),
                               bool(_cfg(r, "pfddr", True))), []).append(r)
        several = len({v for v, _, _ in groups}) > 1
        rows = []
        for (v, n, pf), rs in sorted(groups.items()):
            rows.append([v] * several + [str(n), "on" if pf else "off", str(len(rs)),
                         fmt(values(rs, METRIC_GETTERS["blocks"])),
                         fmt(values(rs, METRIC_GETTERS["depleted"]), 2),
                         fmt(values(rs, METRIC_GETTERS["chain_breaks"])),
                         fmt(values(rs, METRIC_GETTERS["localisation_losses"])),
                         fmt(values(rs, METRIC_GETTERS["power"]), 0)])
        L += _table(["variant"] * several + [
            "robots", "PFDDR", "runs", "blocks", "robots depleted", "comm-chain breaks",
            "localisation losses", "power %"], rows)
        page.figure(fig_scaling(runs), "scaling", "scaling: metrics against swarm size")
        big = max(n for _, n, _ in groups)
        parts = []
        for v, n, pf in sorted(groups):
            if n == big:
                rs = groups[v, n, pf]
                b = mean_sd(values(rs, METRIC_GETTERS["blocks"]))
                parts.append(f"PFDDR {'on' if pf else 'off'}{f' ({v})' if v else ''}: "
                             + (f"{b[0]:.1f} blocks" if b else "-") + ", "
                             f"{sum(values(rs, METRIC_GETTERS['depleted'])):.0f} depleted in "
                             f"{len(rs)} runs")
        page.headline.append(f"**Scaling** at {big} robots: " + "; ".join(parts) + ".")
        have = {(n, pf) for _, n, pf in groups}
        absent = [f"{want} robots PFDDR {'on' if pf else 'off'}" for want in (5, 10, 20, 50)
                  for pf in (False, True) if (want, pf) not in have]
        if absent:
            page.missing.append(f"scaling: no runs of {', '.join(absent)} "
                                f"(`{page.cmd(SCALING_CMD)}`)")

    L += ["", "### Real-time factor against swarm size", ""]
    rtf_json, rtf_png = page.results / "rtf.json", page.results / "rtf.png"
    doc = _rtf_doc(rtf_json) if rtf_json.is_file() else None
    if doc is None:
        why = "unreadable" if rtf_json.is_file() else "absent"
        L += [f"_`{rtf_json.as_posix()}` is {why}._"]
        page.missing.append(f"real-time factor: `{rtf_json.as_posix()}` {why} "
                            f"(`{page.cmd(RTF_CMD)}`)")
    else:
        rows, host = doc
        modes, ns = _modes(rows), sorted({r["robots"] for r in rows})
        by = {(r["robots"], r["mode"]): r for r in rows}

        def cell(n: int, m: str) -> str:
            r = by.get((n, m))
            if r is None or math.isnan(r["rtf"]):
                return "-"
            tag = {True: " (keeps up)", False: " (slow)"}.get(r["keeps_up"], "")
            return f"{r['rtf']:.2f}{tag}"

        L += ["Simulated seconds per wall-clock second (> 1: faster than real time), "
              "`bench.scaling`" + (f" on {host}" if host else "") + ". `direct`: one thread, no "
              "transport (what campaigns run); `lockstep`: agent processes over zenoh; "
              "`realtime`: paced to the wall clock at the speed asked (keeps up: reached 95% "
              "of it).", ""]
        L += _table(["robots", *modes], [[str(n)] + [cell(n, m) for m in modes] for n in ns])
        if rtf_png.is_file():
            L += ["", f"![real-time factor against swarm size]({page.link(rtf_png)})"]
        else:
            page.figure(fig_rtf(rows), "rtf", "real-time factor against swarm size")
        page.headline.append("**Real-time factor** at {} robots: {}.".format(
            ns[-1], ", ".join(f"{m} {cell(ns[-1], m)}" for m in modes
                              if cell(ns[-1], m) != "-")))


def build(results: str | Path, out: str | Path) -> tuple[str, list[str]]:
    """The page's markdown (figures written on the way) and the list of what is missing."""
    results, out = Path(results), Path(out)
    page = Page(results, out)
    det_runs, det_bad = read_runs(results / "detectors" / "runs")
    sc_runs, sc_bad = read_runs(results / "scaling" / "runs")
    if det_runs:
        _section_detectors(page, det_runs)
    else:
        page.lines += ["", "## 1-3. Detectors", "", "_No detector runs yet._"]
        page.missing.insert(0, f"detectors (items 1-3): no runs in "
                               f"`{(results / 'detectors' / 'runs').as_posix()}` "
                               f"(`{page.cmd(DETECTORS_CMD)}`)")
    _section_scaling(page, sc_runs)
    for name, bad in (("detectors", det_bad), ("scaling", sc_bad)):
        if bad:
            page.missing.append(f"{name}: {len(bad)} unreadable run files ({', '.join(bad[:5])}"
                                f"{', ...' if len(bad) > 5 else ''})")

    head = ["# Beyond the paper", "",
            "Issue 6: the reactive FDDR baseline the paper promises, periodic self-diagnosis, a "
            "better predictor, and scaling, side by side with the paper's PFDDR. Every option is "
            "selectable (`--detector`, `--diagnostics`); the paper's defaults are unchanged.", "",
            "Regenerate (each campaign resumes from what is stored):", "", "```",
            f"{page.cmd(DETECTORS_CMD)}   # items 1-3: {len(det_runs)} runs stored",
            f"{page.cmd(SCALING_CMD)}     # item 4: {len(sc_runs)} runs stored",
            f"{page.cmd(RTF_CMD)}   # item 4: real-time factor",
            f"{page.cmd(PAGE_CMD)}   # this page", "```", "",
            "Statistics: a ± b is mean ± sd over seeds (a single run: its value); per-subsystem "
            "figures are averaged within a run first; shares are pooled over every detection; "
            "dc at detection leaves out false alarms (true dc < 0.05), which are counted apart."]
    head += ["", "## Headline", ""]
    head += [f"- {h}" for h in page.headline] or ["- _No results yet._"]
    head += ["", "## Missing", ""]
    head += [f"- {m}" for m in page.missing] or ["- Nothing: every part has its runs."]
    return "\n".join(head + page.lines) + "\n", page.missing


def write(results: str | Path, out: str | Path) -> list[str]:
    text, missing = build(results, out)
    atomic_write_bytes(out, text.encode())
    return missing


def main(results: str, out: str) -> int:
    missing = write(results, out)
    print(f"wrote {out}" + (f" ({len(missing)} parts missing, listed in the page)"
                            if missing else ""), file=sys.stderr)
    return 0
