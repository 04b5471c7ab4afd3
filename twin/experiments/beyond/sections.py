"""The beyond-the-paper page's sections: items 1-3 (detectors) and item 4 (scaling, real-time
factor), written into a ``Page`` from the stored runs, with their headline lines and what is
missing."""

from __future__ import annotations

import math

from twin.experiments.beyond.markdown import (
    DETECTORS_CMD,
    RTF_CMD,
    SCALING_CMD,
    Page,
    arm_rows,
    fmt,
    md_table,
    pct,
)
from twin.experiments.beyond.plots import fig_compare, fig_excavation, fig_rtf, fig_scaling
from twin.experiments.beyond.read import read_rtf
from twin.experiments.beyond.stats import (
    ARM_ORDER,
    CONTROL,
    LATE_DC,
    MEDIAN,
    MEDIAN_DIAG,
    METRIC_GETTERS,
    REACTIVE,
    TARGET_BLOCKS_X,
    TARGET_DC,
    TARGET_EXCAVATION_SHARE,
    TARGET_POWER_X,
    TREND,
    TREND_DIAG,
    by_arm,
    cfg,
    false_alarms,
    label,
    mean_sd,
    rtf_modes,
    run_mean_dc,
    scaling_variant,
    share_below,
    targets,
    values,
)


def _note_absent_detectors(page: Page, combined: dict, ideal: dict) -> None:
    """Name, in ``page.missing``, each arm with no runs in a scenario and how to make them."""
    absent = []
    for a in ARM_ORDER:
        scens = [s for s, got in (("combined", combined), ("ideal", ideal)) if a not in got]
        if scens:
            absent.append(f"{label(a)} ({', '.join(scens)})")
    if absent:
        page.missing.append(
            f"detectors: no runs of {'; '.join(absent)} (`{page.cmd(DETECTORS_CMD)}`)"
        )


def _known(m: tuple[float, float] | None) -> tuple[float, float]:
    """A mean and sd that cannot be missing: of a metric every run has, over runs there are."""
    assert m is not None
    return m


def _item_reactive(page: Page, combined: dict, ideal: dict) -> None:
    """Item 1: the reactive FDDR baseline against the paper's PFDDR."""
    L = page.lines
    L += [
        "",
        "## 1. Reactive FDDR baseline against the paper's PFDDR",
        "",
        "Scenario `combined` (every subsystem of every robot degrading at its own rate); "
        "false alarms from the `ideal` runs of the same detector. Runs that differ only in "
        "the detector share their seeds (same degradation rates).",
    ]
    arms1 = [a for a in (CONTROL, MEDIAN, REACTIVE) if a in combined or a in ideal]
    if REACTIVE in combined and MEDIAN in combined:
        b = {
            a: _known(mean_sd(values(combined[a], METRIC_GETTERS["blocks"])))
            for a in (MEDIAN, REACTIVE)
        }
        p = {
            a: _known(mean_sd(values(combined[a], METRIC_GETTERS["power"])))
            for a in (MEDIAN, REACTIVE)
        }
        d = {a: sum(values(combined[a], METRIC_GETTERS["depleted"])) for a in (MEDIAN, REACTIVE)}
        page.headline.append(
            f"**Reactive vs PFDDR** (combined, {len(combined[REACTIVE])} / "
            f"{len(combined[MEDIAN])} runs): blocks {b[REACTIVE][0]:.1f} vs {b[MEDIAN][0]:.1f}, "
            f"power {p[REACTIVE][0]:.0f} % vs {p[MEDIAN][0]:.0f} %, robots depleted "
            f"{d[REACTIVE]:.0f} vs {d[MEDIAN]:.0f} (in total)."
        )
    if arms1:
        L += [""] + md_table(["", *(label(a) for a in arms1)], arm_rows(arms1, combined, ideal))
        page.figure(
            fig_compare(arms1, combined) if any(a in combined for a in arms1) else None,
            "reactive_vs_pfddr",
            "reactive vs PFDDR on combined",
        )
    else:
        L += ["", "_No runs of these detectors yet._"]


def _diagnosis_row(page: Page, a, pair: tuple, combined: dict, ideal: dict) -> list[str]:
    """Item 2's table row of one detector; a headline for the periodic one (against the
    same detector without diagnostics, ``pair[0]``)."""
    share, n = share_below(combined.get(a, []), "excavation")
    fa = false_alarms(ideal[a]) if a in ideal else None
    m = values(combined.get(a, []), lambda r: run_mean_dc(r, "excavation"))
    row = [
        label(a),
        str(len(combined.get(a, []))),
        str(n),
        fmt(m, 3),
        pct(share),
        "no data" if share is None else "met" if share >= TARGET_EXCAVATION_SHARE else "not met",
        "-" if fa is None else str(fa),
        "no data" if fa is None else "met" if fa == 0 else "not met",
    ]
    if a[2] == "periodic" and share is not None:
        off, n_off = share_below(combined.get(pair[0], []), "excavation")
        page.headline.append(
            f"**{label(a)}**: {share:.0%} of {n} excavation detections below dc_E "
            f"{LATE_DC} (target ≥ {TARGET_EXCAVATION_SHARE:.0%}: "
            f"{'met' if share >= TARGET_EXCAVATION_SHARE else 'not met'}; without "
            f"diagnostics {pct(off)} of {n_off}); false alarms in ideal runs: "
            f"{'-' if fa is None else fa} (target 0)."
        )
    return row


def _item_diagnosis(page: Page, combined: dict, ideal: dict) -> None:
    """Item 2: periodic self-diagnosis of the dig tool (excavation dc at detection)."""
    L = page.lines
    L += [
        "",
        "## 2. Periodic self-diagnosis of the dig tool",
        "",
        f"Target: ≥ {TARGET_EXCAVATION_SHARE:.0%} of excavation detections below dc_E "
        f"{LATE_DC} (combined runs), 0 false alarms in ideal runs.",
    ]
    pairs = [
        (a, b)
        for a, b in ((MEDIAN, MEDIAN_DIAG), (TREND, TREND_DIAG))
        if any(x in combined or x in ideal for x in (a, b))
    ]
    rows, arms2 = [], []
    for pair in pairs:
        for a in pair:
            arms2.append(a)
            rows.append(_diagnosis_row(page, a, pair, combined, ideal))
    if rows:
        L += [""] + md_table(
            [
                "detector",
                "runs",
                "excavation detections",
                "mean dc_E",
                f"share < {LATE_DC}",
                f"target ≥ {TARGET_EXCAVATION_SHARE:.0%}",
                "false alarms (ideal)",
                "target 0",
            ],
            rows,
        )
        page.figure(
            fig_excavation(arms2, combined),
            "excavation_dc",
            "excavation dc at detection, diagnostics off and periodic",
        )
    else:
        L += ["", "_No runs of these detectors yet._"]


def _item_targets(page: Page, combined: dict, ideal: dict, present: list, control: list) -> None:
    """Item 3: each detector against the targets."""
    L = page.lines
    L += [
        "",
        "## 3. Each detector against the targets",
        "",
        f"Targets on `combined`: 0 robots depleted, 0 false alarms in ideal runs, mean dc at "
        f"detection < {TARGET_DC} for every subsystem, swarm power ≤ {TARGET_POWER_X}× and "
        f"blocks ≥ {TARGET_BLOCKS_X:.0%} of the ideal control (scenario `ideal`, PFDDR off"
        + (f", {len(control)} runs" if control else ": **no runs**")
        + ").",
    ]
    detectors = [a for a in present if a[0]]
    if detectors:
        table = {a: targets(combined.get(a, []), ideal.get(a, []), control) for a in detectors}
        names = [t.name for t in table[detectors[0]]]
        rows = [
            [n] + [f"{table[a][i].value}: **{table[a][i].verdict}**" for a in detectors]
            for i, n in enumerate(names)
        ]
        rows.append(
            ["targets met"]
            + [f"{sum(t.met is True for t in table[a])} of {len(names)}" for a in detectors]
        )
        L += [""] + md_table(["target", *(label(a) for a in detectors)], rows)
        for a in detectors:
            miss = [t.name for t in table[a] if t.met is not True]
            page.headline.append(
                f"**{label(a)}**: {sum(t.met is True for t in table[a])} of {len(names)} "
                "targets met" + (f"; not met or no data: {'; '.join(miss)}." if miss else ".")
            )
    else:
        L += ["", "_No detector runs yet._"]


def section_detectors(page: Page, runs: list[dict]) -> None:
    combined, ideal = by_arm(runs, "combined"), by_arm(runs, "ideal")
    L = page.lines
    present = list(dict.fromkeys([*combined, *ideal]))
    _note_absent_detectors(page, combined, ideal)
    control = ideal.get(CONTROL, [])
    _item_reactive(page, combined, ideal)
    _item_diagnosis(page, combined, ideal)
    _item_targets(page, combined, ideal, present, control)

    if present:
        L += ["", "### Every configuration of the campaign", ""]
        L += md_table(["", *(label(a) for a in present)], arm_rows(present, combined, ideal))
    others = sorted({cfg(r, "scenario", "?") for r in runs} - {"combined", "ideal"})
    if others:
        L += ["", f"(Runs of other scenarios in the store, not used here: {', '.join(others)}.)"]


def _scaling_headline(page: Page, groups: dict[tuple[str, int, bool], list[dict]]) -> None:
    """The headline at the largest swarm run, and the swarm sizes of the campaign not run yet."""
    big = max(n for _, n, _ in groups)
    parts = []
    for v, n, pf in sorted(groups):
        if n == big:
            rs = groups[v, n, pf]
            b = mean_sd(values(rs, METRIC_GETTERS["blocks"]))
            parts.append(
                f"PFDDR {'on' if pf else 'off'}{f' ({v})' if v else ''}: "
                + (f"{b[0]:.1f} blocks" if b else "-")
                + ", "
                f"{sum(values(rs, METRIC_GETTERS['depleted'])):.0f} depleted in "
                f"{len(rs)} runs"
            )
    page.headline.append(f"**Scaling** at {big} robots: " + "; ".join(parts) + ".")
    have = {(n, pf) for _, n, pf in groups}
    absent = [
        f"{want} robots PFDDR {'on' if pf else 'off'}"
        for want in (5, 10, 20, 50)
        for pf in (False, True)
        if (want, pf) not in have
    ]
    if absent:
        page.missing.append(f"scaling: no runs of {', '.join(absent)} (`{page.cmd(SCALING_CMD)}`)")


def _scaling_table(page: Page, runs: list[dict]) -> None:
    """Item 4's table, figure and headline of metrics against swarm size (``runs`` not empty)."""
    L = page.lines
    durations = sorted({float(cfg(r, "duration", 0)) for r in runs})
    widths = sorted({float(cfg(r, "tunnel_width_m", 0)) for r in runs})
    scen = sorted({str(cfg(r, "scenario", "?")) for r in runs})
    L += [
        f"Scenario {', '.join(f'`{s}`' for s in scen)}, "
        f"{' / '.join(f'{d:g}' for d in durations)} s simulated, corridor "
        f"{' / '.join(f'{w:g}' for w in widths)} m; mean ± sd over seeds.",
        "",
    ]
    variant = scaling_variant(runs)
    groups: dict[tuple[str, int, bool], list[dict]] = {}
    for r in runs:
        groups.setdefault(
            (variant(r), int(cfg(r, "robots", 0)), bool(cfg(r, "pfddr", True))), []
        ).append(r)
    several = len({v for v, _, _ in groups}) > 1
    rows = []
    for (v, n, pf), rs in sorted(groups.items()):
        rows.append(
            [v] * several
            + [
                str(n),
                "on" if pf else "off",
                str(len(rs)),
                fmt(values(rs, METRIC_GETTERS["blocks"])),
                fmt(values(rs, METRIC_GETTERS["depleted"]), 2),
                fmt(values(rs, METRIC_GETTERS["chain_breaks"])),
                fmt(values(rs, METRIC_GETTERS["localisation_losses"])),
                fmt(values(rs, METRIC_GETTERS["power"]), 0),
            ]
        )
    L += md_table(
        ["variant"] * several
        + [
            "robots",
            "PFDDR",
            "runs",
            "blocks",
            "robots depleted",
            "comm-chain breaks",
            "localisation losses",
            "power %",
        ],
        rows,
    )
    page.figure(fig_scaling(runs), "scaling", "scaling: metrics against swarm size")
    _scaling_headline(page, groups)


def _rtf_table(page: Page) -> None:
    """The real-time factor against swarm size, from ``rtf.json`` of ``bench.scaling``."""
    L = page.lines
    rtf_json, rtf_png = page.results / "rtf.json", page.results / "rtf.png"
    doc = read_rtf(rtf_json) if rtf_json.is_file() else None
    if doc is None:
        why = "unreadable" if rtf_json.is_file() else "absent"
        L += [f"_`{rtf_json.as_posix()}` is {why}._"]
        page.missing.append(
            f"real-time factor: `{rtf_json.as_posix()}` {why} (`{page.cmd(RTF_CMD)}`)"
        )
    else:
        rows, host = doc
        modes, ns = rtf_modes(rows), sorted({r["robots"] for r in rows})
        by = {(r["robots"], r["mode"]): r for r in rows}

        def cell(n: int, m: str) -> str:
            r = by.get((n, m))
            if r is None or math.isnan(r["rtf"]):
                return "-"
            tag = {True: " (keeps up)", False: " (slow)"}.get(r["keeps_up"], "")
            return f"{r['rtf']:.2f}{tag}"

        L += [
            "Simulated seconds per wall-clock second (> 1: faster than real time), "
            "`bench.scaling`" + (f" on {host}" if host else "") + ". `direct`: one thread, no "
            "transport (what campaigns run); `lockstep`: agent processes over zenoh; "
            "`realtime`: paced to the wall clock at the speed asked (keeps up: reached 95% "
            "of it).",
            "",
        ]
        L += md_table(["robots", *modes], [[str(n)] + [cell(n, m) for m in modes] for n in ns])
        if rtf_png.is_file():
            L += ["", f"![real-time factor against swarm size]({page.link(rtf_png)})"]
        else:
            page.figure(fig_rtf(rows), "rtf", "real-time factor against swarm size")
        page.headline.append(
            "**Real-time factor** at {} robots: {}.".format(
                ns[-1], ", ".join(f"{m} {cell(ns[-1], m)}" for m in modes if cell(ns[-1], m) != "-")
            )
        )


def section_scaling(page: Page, runs: list[dict]) -> None:
    L = page.lines
    L += ["", "## 4. Scaling: swarm size", ""]
    if not runs:
        L += ["_No scaling runs yet._"]
        page.missing.append(f"scaling: no runs (`{page.cmd(SCALING_CMD)}`)")
    else:
        _scaling_table(page, runs)

    L += ["", "### Real-time factor against swarm size", ""]
    _rtf_table(page)
