"""The beyond-the-paper page's section on the paper's conjecture (issue 15, item 4): sensor
faults "were the swarm to be distributed over a larger physical area". The same swarm on a short
tunnel and on a long one found dug (``tunnel_dug_m``), against the number of sensor-faulty
robots, PFDDR off and on (``campaigns/sensor_area.toml``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from twin.experiments.beyond.markdown import Page, fmt, md_table
from twin.experiments.beyond.plots import label_panel
from twin.experiments.beyond.stats import METRIC_GETTERS, cfg, mean_sd, values

if TYPE_CHECKING:
    from matplotlib.figure import Figure

AREA_CMD = "swarm-twin campaign campaigns/sensor_area.toml --out {results}/sensor_area"


def robots_unlocalised(run: dict) -> int:
    """Robots that were without a fix at some time of the run."""
    return sum(1 for r in run.get("robots", []) if r.get("time_unlocalised_s", 0.0) > 0.0)


def unlocalised_s(run: dict) -> float:
    """Robot-seconds without a fix, summed over the swarm."""
    return float(sum(r.get("time_unlocalised_s", 0.0) for r in run.get("robots", [])))


GETTERS = {
    "robots_unlocalised": robots_unlocalised,
    "unlocalised_s": unlocalised_s,
    "losses": METRIC_GETTERS["localisation_losses"],
    "chain_breaks": METRIC_GETTERS["chain_breaks"],
    "blocks": METRIC_GETTERS["blocks"],
    "depleted": METRIC_GETTERS["depleted"],
}
PANELS = (
    ("robots_unlocalised", "robots that lost their fix"),
    ("unlocalised_s", "robot-seconds without a fix"),
    ("chain_breaks", "comm-chain breaks"),
    ("blocks", "blocks"),
)

#: (the tunnel: metres found dug and the chain rule's links; sensor-faulty robots; PFDDR)
Key = tuple[tuple[float, str], int, bool]


def _groups(runs: list[dict]) -> dict[Key, list[dict]]:
    out: dict[Key, list[dict]] = {}
    for r in runs:
        key = (
            (float(cfg(r, "tunnel_dug_m", 0.0)), str(cfg(r, "chain_links", "any"))),
            int(cfg(r, "faulty", 0)),
            bool(cfg(r, "pfddr", True)),
        )
        out.setdefault(key, []).append(r)
    return out


def _tunnel(site: tuple[float, str], noun: str = "") -> str:
    """``short`` or ``long (found dug 8 m)`` (with ``noun`` after it), and the chain rule's
    links when they are not the paper's."""
    dug, links = site
    name = (f"long (found dug {dug:g} m)" if dug > 0.0 else "short") + noun
    return name if links == "any" else f"{name}, {links} links"


def _mean(rs: list[dict], key: str) -> float | None:
    m = mean_sd(values(rs, GETTERS[key]))
    return None if m is None else m[0]


def fig_conjecture(groups: dict[Key, list[dict]]) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    lines = sorted({(site, pf) for site, _, pf in groups})
    colours = ("tab:blue", "tab:cyan", "tab:red", "tab:orange")
    for ax, (key, ylabel) in zip(axes, PANELS, strict=True):
        for k, (site, pf) in enumerate(lines):
            pts = []
            for faulty in sorted({f for d, f, p in groups if (d, p) == (site, pf)}):
                m = mean_sd(values(groups[site, faulty, pf], GETTERS[key]))
                if m is not None:
                    pts.append((faulty, m))
            if not pts:
                continue
            ax.errorbar(
                [f + 0.08 * (k - 1.5) for f, _ in pts],
                [m[0] for _, m in pts],
                yerr=[m[1] for _, m in pts],
                marker="s" if pf else "o",
                linestyle="-" if pf else "--",
                color=colours[k % len(colours)],
                capsize=3,
                label=f"{_tunnel(site, ' tunnel')}, PFDDR {'on' if pf else 'off'}",
            )
        label_panel(ax, "sensor-faulty robots", ylabel)
    fig.suptitle("sensor faults on a short and a long tunnel: mean ± sd over seeds")
    return fig


def _headline(page: Page, groups: dict[Key, list[dict]]) -> None:
    """The conjecture answered from the figures, PFDDR off: how many robots lose their fix with
    no fault, and the fewest faulty robots with which more of them do, on each tunnel."""
    parts = []
    for site in sorted({d for d, _, _ in groups}):
        counts = sorted(f for d, f, p in groups if d == site and not p)
        base = _mean(groups[site, 0, False], "robots_unlocalised") if 0 in counts else None
        if base is None:
            continue
        worse = [
            f
            for f in counts
            if f > 0 and (_mean(groups[site, f, False], "robots_unlocalised") or 0.0) >= base + 1.0
        ]
        parts.append(
            f"{_tunnel(site, ' tunnel')}: {base:.1f} robots lose their fix with no fault, "
            + (
                f"at least one more from {worse[0]} sensor-faulty on"
                if worse
                else "no more with any"
            )
        )
    if parts:
        page.headline.append(
            "**The conjecture** (sensor faults on a larger area, PFDDR off): "
            + "; ".join(parts)
            + "."
        )


def section_conjecture(page: Page, runs: list[dict]) -> None:
    L = page.lines
    L += ["", "## 5. The conjecture: sensor faults on a larger area", ""]
    if not runs:
        L += ["_No runs yet._"]
        page.missing.append(f"the conjecture: no runs (`{page.cmd(AREA_CMD)}`)")
        return
    groups = _groups(runs)
    sizes = sorted({int(cfg(r, "robots", 0)) for r in runs})
    durations = sorted({float(cfg(r, "duration", 0)) for r in runs})
    L += [
        'The paper: sensor degradation would hurt far more "were the swarm to be distributed '
        'over a larger physical area". The same swarm '
        f"({' / '.join(map(str, sizes))} robots, {' / '.join(f'{d:g}' for d in durations)} s) on "
        "a short tunnel and going on with a long one, its face far beyond the beacon's reach "
        "(a robot there localises only through a chain of robots). A robot *lost its fix* when "
        "it was unlocalised at some time of the run; mean ± sd over seeds. Where the long "
        "tunnel loses fixes with no fault at all, the chain rule as the paper states it is why: "
        "it counts robots about to head home as links (`docs/model.md`, section 7).",
        "",
    ]
    rows = [
        [
            _tunnel(site),
            str(faulty),
            "on" if pf else "off",
            str(len(rs)),
            fmt(values(rs, GETTERS["robots_unlocalised"])),
            fmt(values(rs, GETTERS["unlocalised_s"]), 0),
            fmt(values(rs, GETTERS["losses"])),
            fmt(values(rs, GETTERS["chain_breaks"])),
            fmt(values(rs, GETTERS["blocks"])),
            fmt(values(rs, GETTERS["depleted"])),
        ]
        for (site, faulty, pf), rs in sorted(groups.items())
    ]
    L += md_table(
        [
            "tunnel",
            "sensor-faulty",
            "PFDDR",
            "runs",
            "robots that lost their fix",
            "robot-s without a fix",
            "localisation losses",
            "comm-chain breaks",
            "blocks",
            "robots depleted",
        ],
        rows,
    )
    page.figure(fig_conjecture(groups), "conjecture", "sensor faults on a short and a long tunnel")
    _headline(page, groups)
