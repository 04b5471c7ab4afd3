"""Live uPlot charts of the run: blocks excavated, swarm power, battery and dc per robot.

History is sampled once per simulated second from ``WorldState`` (ground truth) into fixed-size
buffers, and the charts are rewritten at most once per wall-clock second, so neither the memory
nor the browser's work grows with the run's length.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import viser

from twin.wire import WorldState

HISTORY = 900  # samples kept (one per simulated second: the paper's 15-minute run)
SAMPLE_EVERY_S = 1.0  # simulated seconds between samples
REDRAW_EVERY_S = 1.0  # wall-clock seconds between chart rewrites
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")  # fmt: skip
DC_KEYS = ("sensor", "motor_left", "motor_right", "excavation")


def _series(label: str, colour: str) -> dict:
    return {"label": label, "stroke": colour, "width": 2}


class RunPlots:
    """The charts panel; call :meth:`update` with each new ``WorldState``.

    Args:
        server: the viser server (charts go into the current GUI container).
        n_robots: swarm size.
    """

    def __init__(self, server: viser.ViserServer, n_robots: int):
        self.n = n_robots
        self._t: deque = deque(maxlen=HISTORY)
        self._blocks: deque = deque(maxlen=HISTORY)
        self._power: deque = deque(maxlen=HISTORY)
        self._battery = [deque(maxlen=HISTORY) for _ in range(n_robots)]
        self._dc = [deque(maxlen=HISTORY) for _ in range(n_robots)]  # worst subsystem
        self._last_t = -1e18
        self._last_draw = 0.0
        robots = [_series(f"R{r}", PALETTE[(r - 1) % len(PALETTE)]) for r in range(1, n_robots + 1)]
        empty = (np.zeros(1), np.zeros(1))
        gui = server.gui
        x = {"label": "t (s)"}
        self.swarm = gui.add_uplot(
            empty + (np.zeros(1),),
            (x, _series("blocks", "#8c564b"), {**_series("power %", "#1f77b4"), "scale": "pct"}),
            title="blocks excavated, swarm power (% of one battery)",
            scales={"x": {"time": False}, "y": {"auto": True}, "pct": {"auto": True}},
            axes=({}, {"label": "blocks"}, {"side": 1, "scale": "pct", "label": "%"}),
            aspect=1.6,
        )
        self.battery = gui.add_uplot(
            (np.zeros(1),) + tuple(np.zeros(1) for _ in range(n_robots)),
            (x, *robots),
            title="battery per robot",
            scales={"x": {"time": False}, "y": {"auto": False, "range": (0.0, 1.0)}},
            aspect=1.6,
        )
        self.dc = gui.add_uplot(
            (np.zeros(1),) + tuple(np.zeros(1) for _ in range(n_robots)),
            (x, *robots),
            title="true dc per robot (worst subsystem)",
            scales={"x": {"time": False}, "y": {"auto": True}},
            aspect=1.6,
        )

    def update(self, world: WorldState | None) -> None:
        """Sample ``world`` (once per simulated second) and redraw (once per wall second)."""
        if world is None:
            return
        if world.t < self._last_t:  # a new run on the same keys: start the history again
            self._t.clear()
            self._last_t = -1e18
        if world.t - self._last_t >= SAMPLE_EVERY_S:
            self._sample(world)
        now = time.monotonic()
        if now - self._last_draw >= REDRAW_EVERY_S and len(self._t) >= 2:
            self._last_draw = now
            self._draw()

    def _sample(self, world: WorldState) -> None:
        robots = {int(r.get("id", 0)): r for r in world.robots if isinstance(r, dict)}
        if len(self._t) == 0:
            for buf in (self._blocks, self._power, *self._battery, *self._dc):
                buf.clear()
        self._last_t = world.t
        self._t.append(world.t)
        self._blocks.append(float(world.metrics.get("blocks_excavated", 0)))
        self._power.append(float(world.metrics.get("power_consumed_pct", 0.0)))
        for i in range(self.n):
            r = robots.get(i + 1, {})
            dc = r.get("dc") if isinstance(r.get("dc"), dict) else {}
            self._battery[i].append(float(r.get("battery", 0.0)))
            self._dc[i].append(max((float(dc.get(k, 0.0)) for k in DC_KEYS), default=0.0))

    def _draw(self) -> None:
        t = np.asarray(self._t, dtype=np.float64)
        self.swarm.data = (t, np.asarray(self._blocks), np.asarray(self._power))
        self.battery.data = (t, *(np.asarray(b) for b in self._battery))
        self.dc.data = (t, *(np.asarray(d) for d in self._dc))
