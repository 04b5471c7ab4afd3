"""Live uPlot charts of the run: blocks excavated, swarm power, battery, and dc per robot and
subsystem, true (the world's) against what PFDDR believes (the agent's).

History is sampled once per simulated second from ``WorldState`` (ground truth) and each
``AgentState`` into fixed-size buffers, and the charts are rewritten at most once per wall-clock
second, so neither the memory nor the browser's work grows with the run's length.

What PFDDR believes, on the dc scale: a power array's median is a draw, ``p(dc)`` times the
nominal one (``twin.protocol.equations.power_multiplier``), and its threshold is the draw at
``threshold_dc``; so ``dc_at_power_multiplier(median / threshold * p(threshold_dc))`` is the dc
the median implies (motor: the worst of its four arrays). The sensing-handshake array records
0/1 failures against a threshold of 0: it has no dc to read, so its curve sits at
``threshold_dc`` while its median says fault and at 0 otherwise. Either curve crossing the
threshold line is PFDDR raising the flag.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import viser
from viser import uplot

from twin.protocol import equations
from twin.protocol.wire import AgentState, WorldState

HISTORY = 900  # samples kept (one per simulated second: the paper's 15-minute run)
SAMPLE_EVERY_S = 1.0  # simulated seconds between samples
REDRAW_EVERY_S = 1.0  # wall-clock seconds between chart rewrites
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")  # fmt: skip
DC_KEYS = ("sensor", "motor_left", "motor_right", "excavation")
THRESHOLD_COLOUR = "#999999"
ASPECT = 2.0  # a chart's width / height
NO_LEGEND: uplot.Legend = {"show": False}  # (the charts' shared legend says which line is whose)
#: chart subsystem -> the true dc coefficients it shows (motor: the worse wheel)
SUBSYSTEM_DC = {"sensor": ("sensor",), "motor": ("motor_left", "motor_right"),
                "excavation": ("excavation",)}  # fmt: skip


def _series(
    label: str, colour: str, *, width: float = 2, dash: tuple[float, ...] = (), scale: str = ""
) -> uplot.Series:
    series: uplot.Series = {"label": label, "stroke": colour, "width": width}
    if dash:
        series["dash"] = dash
    if scale:
        series["scale"] = scale
    return series


def _scales(**scales: uplot.Scale) -> dict[str, uplot.Scale]:
    return dict(scales)


def robot_colours(n: int) -> list[str]:
    """Robot r's line colour is the ``r - 1``-th (the palette cycles past ten robots)."""
    return [PALETTE[i % len(PALETTE)] for i in range(n)]


def _line(colour: str, dash: str = "", width: float = 2) -> str:
    dashes = f' stroke-dasharray="{dash}"' if dash else ""
    return (
        '<svg width="22" height="8" style="vertical-align:middle;margin-right:4px">'
        f'<line x1="0" y1="4" x2="22" y2="4" stroke="{colour}" stroke-width="{width}"{dashes}/>'
        "</svg>"
    )


def chart_legend_html(colours: list[str]) -> str:
    """The legend the charts share: one entry per robot (its colour), then what the dc charts'
    line styles mean."""
    span = '<span style="display:inline-block;margin:0 10px 2px 0">'
    robot = '<span class="robot" style="display:inline-block;margin:0 10px 2px 0">'
    robots = "".join(f"{robot}{_line(c)}R{i + 1}</span>" for i, c in enumerate(colours))
    styles = (
        f"{span}{_line('#555')}true dc (the world's)</span>"
        f"{span}{_line('#555', '5 4', 1.5)}dc PFDDR infers</span>"
        f"{span}{_line(THRESHOLD_COLOUR, '2 3', 1)}threshold</span>"
    )
    return (
        '<div class="chart-legend" style="font-size:0.8em;line-height:1.5;padding:0 8px">'
        f"<div>{robots}</div><div>{styles}</div></div>"
    )


def believed_dc(agent: AgentState | None, subsystem: str, threshold_dc: float) -> float:
    """The dc PFDDR's medians imply for ``subsystem`` (see the module's docstring); 0 while the
    agent reports no median for it (uPlot's scales do not survive NaN)."""
    if agent is None or not agent.pfddr:
        return 0.0
    names = [k for k in agent.thresholds if k == subsystem or k.startswith(subsystem + "_")]
    if subsystem == "sensor":
        med = agent.medians.get("sensor")
        if med is None:
            return 0.0
        return threshold_dc if med > agent.thresholds.get("sensor", 0.0) else 0.0
    p_thr = equations.power_multiplier(threshold_dc)
    best = 0.0
    for k in names:
        med, thr = agent.medians.get(k), agent.thresholds.get(k, 0.0)
        if med is None or thr <= 0.0:
            continue
        p = min(1.999, max(1.0, med / thr * p_thr))
        dc = equations.dc_at_power_multiplier(p)
        best = max(best, dc)
    return best


class RunPlots:
    """The charts panel; call :meth:`update` with each new ``WorldState`` and agent states.

    Args:
        server: the viser server (charts go into the current GUI container).
        n_robots: swarm size.
        threshold_dc: the dc at which PFDDR's thresholds are set (drawn as a line).
    """

    def __init__(self, server: viser.ViserServer, n_robots: int, threshold_dc: float = 0.15):
        self.n = n_robots
        self.threshold_dc = threshold_dc
        self._t: deque = deque(maxlen=HISTORY)
        self._blocks: deque = deque(maxlen=HISTORY)
        self._power: deque = deque(maxlen=HISTORY)
        self._battery: list[deque[float]] = [deque(maxlen=HISTORY) for _ in range(n_robots)]
        self._dc: dict[str, list[deque[float]]] = {
            s: [deque(maxlen=HISTORY) for _ in range(n_robots)] for s in SUBSYSTEM_DC
        }
        self._belief: dict[str, list[deque[float]]] = {
            s: [deque(maxlen=HISTORY) for _ in range(n_robots)] for s in SUBSYSTEM_DC
        }
        self._last_t = -1e18
        self._last_draw = 0.0
        self._add_charts(server.gui)

    def _add_charts(self, gui: viser.GuiApi) -> None:
        """The legend the charts share, then the charts (their own legends off, but the swarm
        chart's two entries: eleven entries a chart took as much room as the chart)."""
        colours = robot_colours(self.n)
        gui.add_html(chart_legend_html(colours))
        robots = [_series(f"R{i + 1}", c) for i, c in enumerate(colours)]
        empty = (np.zeros(1), np.zeros(1))
        x: uplot.Series = {"label": "t (s)"}
        self.swarm = gui.add_uplot(
            empty + (np.zeros(1),),
            (x, _series("blocks", "#8c564b"), _series("power %", "#1f77b4", scale="pct")),
            title="blocks excavated, swarm power (% of one battery)",
            scales=_scales(x={"time": False}, y={"auto": True}, pct={"auto": True}),
            axes=({}, {"label": "blocks"}, {"side": 1, "scale": "pct", "label": "%"}),
            legend={"live": False},  # (its labels only: one short line)
            aspect=ASPECT,
        )
        self.battery = gui.add_uplot(
            (np.zeros(1),) + tuple(np.zeros(1) for _ in range(self.n)),
            (x, *robots),
            title="battery per robot",
            scales=_scales(x={"time": False}, y={"auto": False, "range": (0.0, 1.0)}),
            legend=NO_LEGEND,
            aspect=ASPECT,
        )
        dc_series = [x]
        for i, c in enumerate(colours):
            dc_series.append(_series(f"R{i + 1} true", c))
            dc_series.append(_series(f"R{i + 1} PFDDR", c, dash=(5, 4), width=1.5))
        dc_series.append(_series("threshold", THRESHOLD_COLOUR, dash=(2, 3), width=1))
        self.dc = {
            s: gui.add_uplot(
                tuple(np.zeros(1) for _ in range(len(dc_series))),
                tuple(dc_series),
                title=f"{s} dc: true (solid) vs PFDDR (dashed)",
                scales=_scales(x={"time": False}, y={"auto": True}),
                legend=NO_LEGEND,
                aspect=ASPECT,
            )
            for s in SUBSYSTEM_DC
        }

    def update(self, world: WorldState | None, agents: dict[int, AgentState] | None = None) -> None:
        """Sample ``world`` (once per simulated second) and redraw (once per wall second)."""
        if world is None:
            return
        if world.t < self._last_t:  # a reset, or a replay sought back: keep what came before
            self._truncate(world.t)
        if world.t - self._last_t >= SAMPLE_EVERY_S:
            self._sample(world, agents or {})
        now = time.monotonic()
        if now - self._last_draw >= REDRAW_EVERY_S and len(self._t) >= 2:
            self._last_draw = now
            self._draw()

    def _truncate(self, t: float) -> None:
        """Drop the samples at ``t`` and after (a reset world starts again from none)."""
        keep = sum(1 for x in self._t if x < t)
        for buf in (self._t, *self._buffers()):
            while len(buf) > keep:
                buf.pop()
        self._last_t = self._t[-1] if self._t else -1e18

    def _buffers(self):
        yield from (self._blocks, self._power, *self._battery)
        for s in SUBSYSTEM_DC:
            yield from self._dc[s]
            yield from self._belief[s]

    def _sample(self, world: WorldState, agents: dict[int, AgentState]) -> None:
        robots = {int(r.get("id", 0)): r for r in world.robots if isinstance(r, dict)}
        if len(self._t) == 0:
            for buf in self._buffers():
                buf.clear()
        self._last_t = world.t
        self._t.append(world.t)
        self._blocks.append(float(world.metrics.get("blocks_excavated", 0)))
        self._power.append(float(world.metrics.get("power_consumed_pct", 0.0)))
        for i in range(self.n):
            r = robots.get(i + 1, {})
            raw = r.get("dc")
            dc = raw if isinstance(raw, dict) else {}
            self._battery[i].append(float(r.get("battery", 0.0)))
            a = agents.get(i + 1)
            for s, keys in SUBSYSTEM_DC.items():
                self._dc[s][i].append(max(float(dc.get(k, 0.0)) for k in keys))
                self._belief[s][i].append(believed_dc(a, s, self.threshold_dc))

    def _draw(self) -> None:
        t = np.asarray(self._t, dtype=np.float64)
        self.swarm.data = (t, np.asarray(self._blocks), np.asarray(self._power))
        self.battery.data = (t, *(np.asarray(b) for b in self._battery))
        line = np.full(len(t), self.threshold_dc)
        for s, chart in self.dc.items():
            cols = []
            for i in range(self.n):
                cols.append(np.asarray(self._dc[s][i]))
                cols.append(np.asarray(self._belief[s][i]))
            chart.data = (t, *cols, line)
