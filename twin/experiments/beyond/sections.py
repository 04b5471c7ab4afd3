"""The beyond-the-paper page's sections on detectors (items 1-3), written into a ``Page`` from the
stored runs, with their headline lines and what is missing (item 4, scaling:
:mod:`twin.experiments.beyond.scaling`)."""

from __future__ import annotations

from twin.experiments.beyond.markdown import (
    DETECTORS_CMD,
    Page,
    arm_rows,
    fmt,
    md_table,
    pct,
)
from twin.experiments.beyond.plots import fig_compare, fig_excavation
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
    run_mean_dc,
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
