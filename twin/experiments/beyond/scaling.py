"""The beyond-the-paper page's item 4: swarm size (``campaigns/scaling.toml``) with issue 15's
targets judged on the stored runs, and the real-time factor against swarm size
(``bench.scaling``)."""

from __future__ import annotations

import math

from twin.experiments.beyond.markdown import RTF_CMD, SCALING_CMD, Page, fmt, md_table
from twin.experiments.beyond.plots import fig_rtf, fig_scaling
from twin.experiments.beyond.read import read_rtf
from twin.experiments.beyond.stats import (
    METRIC_GETTERS,
    Target,
    cfg,
    mean_sd,
    rtf_modes,
    scaling_variant,
    values,
)

SIZES = (5, 10, 20, 50)  # the study's swarm sizes
MIN_SEEDS = 3
#: issue 15: mean ideal blocks at N robots over those at 5 (3600 s)
IDEAL_GAIN = {10: 1.8, 20: 3.0, 50: 5.0}

Group = tuple[str, int, bool]  # (scenario, robots, pfddr)
#: the study's arms (campaigns/scaling.toml): the ideal control, combined without and with PFDDR
ARMS = {"ideal": ("ideal", False), "combined PFDDR off": ("combined", False),
        "combined PFDDR on": ("combined", True)}  # fmt: skip


def scaling_groups(runs: list[dict]) -> dict[Group, list[dict]]:
    out: dict[Group, list[dict]] = {}
    for r in runs:
        key = (str(cfg(r, "scenario", "?")), int(cfg(r, "robots", 0)), bool(cfg(r, "pfddr", True)))
        out.setdefault(key, []).append(r)
    return out


def _mean(rs: list[dict], metric: str) -> float | None:
    m = mean_sd(values(rs, METRIC_GETTERS[metric]))
    return None if m is None else m[0]


def _ideal(groups: dict[Group, list[dict]], n: int) -> list[dict]:
    return [r for (s, k, _), rs in groups.items() if s == "ideal" and k == n for r in rs]


def _gain_targets(groups: dict[Group, list[dict]]) -> list[Target]:
    out = []
    base = _mean(_ideal(groups, 5), "blocks")
    for n, gain in IDEAL_GAIN.items():
        name = f"ideal blocks at {n} robots ≥ {gain:g}× those at 5"
        top = _mean(_ideal(groups, n), "blocks")
        if base is None or top is None or base <= 0:
            out.append(Target(name, f"no ideal runs at {5 if base is None else n}", None))
        else:
            value = f"{top / base:.2f}× ({top:.1f} against {base:.1f})"
            out.append(Target(name, value, top / base >= gain))
    return out


def _combined_targets(groups: dict[Group, list[dict]]) -> list[Target]:
    dep, more, fail_dep, fail_more, absent = [], [], False, False, []
    for n in SIZES:
        on, off = groups.get(("combined", n, True), []), groups.get(("combined", n, False), [])
        if not on:
            absent.append(str(n))
            continue
        d = sum(values(on, METRIC_GETTERS["depleted"]))
        dep.append(f"{n}: {d:.0f}")
        fail_dep |= d > 0
        b_on, b_off = _mean(on, "blocks"), _mean(off, "blocks")
        if b_on is not None and b_off is not None:
            more.append(f"{n}: {b_on:.1f} / {b_off:.1f}")
            fail_more |= b_on < b_off
    gap = f"; no runs at {', '.join(absent)}" if absent else ""

    def verdict(failed: bool) -> bool | None:
        return False if failed else (None if absent else True)

    return [
        Target("combined with PFDDR: 0 robots depleted at every size",
               ", ".join(dep) + gap or "no runs", verdict(fail_dep)),
        Target("combined: blocks with PFDDR ≥ without at every size (on / off)",
               ", ".join(more) + gap or "no runs", verdict(fail_more)),
    ]  # fmt: skip


def scaling_targets(runs: list[dict]) -> list[Target]:
    """Issue 15's "How we will know" on the stored runs; a target whose runs are absent is not
    decided (``met`` None), never met."""
    groups = scaling_groups(runs)
    out = _gain_targets(groups) + _combined_targets(groups)
    measured = [r for r in runs if r.get("deadlocks") is not None]
    dl = sum(values(measured, METRIC_GETTERS["deadlocks"]))
    unmeasured = len(runs) - len(measured)
    out.append(
        Target(
            "0 deadlocks in every scaling run",
            f"{dl:.0f} in {len(measured)} runs"
            + (f" ({unmeasured} without the field)" * bool(unmeasured)),
            False if dl > 0 else (None if unmeasured or not measured else True),
        )
    )
    short = [
        f"{n} {name}: {len(groups.get((s, n, pf), []))}"
        for n in SIZES
        for name, (s, pf) in ARMS.items()
        if len(groups.get((s, n, pf), [])) < MIN_SEEDS
    ]
    out.append(
        Target(f"≥ {MIN_SEEDS} seeds per size and arm", "; ".join(short) or "all", not short)
    )
    return out


def _scaling_table(page: Page, runs: list[dict]) -> None:
    """Item 4's table, targets, figure and headline (``runs`` not empty)."""
    L = page.lines
    durations = sorted({float(cfg(r, "duration", 0)) for r in runs})
    widths = sorted({float(cfg(r, "tunnel_width_m", 0)) for r in runs})
    scen = sorted({str(cfg(r, "scenario", "?")) for r in runs})
    L += [
        f"Scenario {', '.join(f'`{s}`' for s in scen)}, "
        f"{' / '.join(f'{d:g}' for d in durations)} s simulated, corridor "
        f"{' / '.join(f'{w:g}' for w in widths)} m; mean ± sd over seeds. Energy per block: the "
        "swarm's power consumed (% of one battery) over the blocks it dug.",
        "",
    ]
    variant = scaling_variant(runs)
    groups: dict[tuple[str, int, bool], list[dict]] = {}
    for r in runs:
        key = (variant(r), int(cfg(r, "robots", 0)), bool(cfg(r, "pfddr", True)))
        groups.setdefault(key, []).append(r)
    several = len({v for v, _, _ in groups}) > 1
    metrics = [("blocks", 1), ("blocks_per_robot", 2), ("energy_per_block", 1), ("depleted", 2),
               ("chain_breaks", 1), ("localisation_losses", 1), ("power", 0)]  # fmt: skip
    rows = [
        [v] * several
        + [str(n), "on" if pf else "off", str(len(rs))]
        + [fmt(values(rs, METRIC_GETTERS[m]), d) for m, d in metrics]
        + [f"{sum(values(rs, METRIC_GETTERS['deadlocks'])):.0f}"]
        for (v, n, pf), rs in sorted(groups.items())
    ]
    head = ["robots", "PFDDR", "runs", "blocks", "blocks per robot", "energy per block %",
            "robots depleted", "comm-chain breaks", "localisation losses", "power %",
            "deadlocks"]  # fmt: skip
    L += md_table(["variant"] * several + head, rows)
    page.figure(fig_scaling(runs), "scaling", "scaling: metrics against swarm size")
    L += ["", "### Issue 15's targets on these runs", ""]
    found = scaling_targets(runs)
    L += md_table(["target", "measured", "verdict"], [[t.name, t.value, t.verdict] for t in found])
    met = sum(t.met is True for t in found)
    page.headline.append(f"**Scaling targets** (issue 15): {met} of {len(found)} met.")
    _scaling_headline(page, groups, scaling_groups(runs))


def _scaling_headline(
    page: Page, groups: dict[tuple[str, int, bool], list[dict]], stored: dict[Group, list[dict]]
) -> None:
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
    absent = [
        f"{want} robots {name}"
        for want in SIZES
        for name, (s, pf) in ARMS.items()
        if not stored.get((s, want, pf))
    ]
    if absent:
        page.missing.append(f"scaling: no runs of {', '.join(absent)} (`{page.cmd(SCALING_CMD)}`)")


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
