"""The live twin in the browser: a viser app that reads only the bus.

What it shows:
- the scene (:mod:`dashboard.scene`): site, soil, robots, sensing ranges, comm chain, beliefs;
- a run panel (status, simulated time, blocks excavated, swarm power);
- a per-robot table: controller state, battery, payload, localised, flags, and each PFDDR
  detection array's median against its threshold, next to the true dc from the world;
- an inspect panel per client (:mod:`dashboard.inspect`): click a robot in the scene, or
  choose it under the table, to see its dc (true and as PFDDR infers it), detection arrays,
  battery, payload, recent states and events, and its own service / recall buttons;
- the Scene folder (:mod:`dashboard.legend`): the state colours' legend, sensing ranges (off);
- the maintenance-operator panel (:mod:`dashboard.operator`): the queue of robots waiting in
  the zone with what they flagged, service / service-all / recall buttons, automatic
  maintenance, run control (pause, resume, speed, reset with a seed), the demo-mode degradation
  control, and the world's answers to the operator's commands;
- live charts (:mod:`dashboard.plots`) and the event log;
- on a replay, its timeline (:mod:`dashboard.timeline`): seek, play, pause, speed.

One update thread at 12 Hz reads the latest store and only sets positions, colours, visibility
and text. Button callbacks (viser's thread pool) only queue commands for the bus's worker.
"""

from __future__ import annotations

import logging
import secrets
import threading
import time

import viser
import zenoh

from dashboard.bus import Bus, Snapshot
from dashboard.event_log import (
    ALL,
    KIND_OPTIONS,
    event_log,
    kind_choice,
    robot_choice,
    robot_options,
)
from dashboard.inspect import InspectPanel
from dashboard.layout import ROBOT_KEY, place_panel
from dashboard.legend import add_scene_folder
from dashboard.operator import OperatorPanel, is_loopback
from dashboard.panels import (
    panel_state,
    pfddr_table,
    queue_text,
    replies_text,
    robot_table,
    run_text,
    waiting_robots,
)
from dashboard.plots import RunPlots
from dashboard.scene import SwarmScene
from dashboard.timeline import Timeline
from twin.protocol.config import ConfigError, RunConfig
from twin.protocol.site import layout

log = logging.getLogger("dashboard")

UPDATE_HZ = 12.0  # the most refreshes per second (the world publishes at 10 Hz: one for each)
IDLE_POLL_S = 0.25  # with no world state coming, the refresh polls for other news this often
EVENTS_SHOWN = 25
#: The robot and PFDDR tables change on every refresh and a browser re-renders a markdown
#: table from scratch: at 2 Hz they read as well and cost a slow client a fraction.
TABLES_EVERY_S = 0.5


class DashboardApp:
    """A viser dashboard of one run, on an open zenoh session.

    Args:
        session: an open zenoh session (the world's own in ``swarm-twin up``).
        run_id: the run to show.
        prefix: key-expression prefix (default ``swarm/@v1``).
        host: address the web server binds (default loopback only).
        port: web server port (viser moves to the next free one if taken).
        token: operator token: sent with maintenance commands, and asked of each client
            before it gets the operator controls when ``require_token``.
        require_token: gate the operator controls behind ``token`` (default: when ``host`` is
            not loopback); a token is generated if none is given (see :attr:`token`).
    """

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str = "default",
        *,
        prefix: str | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        token: str = "",
        require_token: bool | None = None,
    ):
        self.require_token = not is_loopback(host) if require_token is None else require_token
        if self.require_token and not token:
            token = secrets.token_urlsafe(12)
        self.token = token
        self.operator: OperatorPanel | None = None
        self.inspect: InspectPanel | None = None
        self.timeline: Timeline | None = None
        self.bus = Bus(session, run_id, prefix=prefix, token=token)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.host = host
        self.config: RunConfig | None = None
        self.scene: SwarmScene | None = None
        self.plots: RunPlots | None = None
        self._stop = threading.Event()
        self._seen = -1
        self._tables_at = 0.0
        self._texts: dict[str, str] = {}
        self._build_gui()
        self._thread = threading.Thread(target=self._loop, name="dashboard", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """Where to point the browser."""
        return f"http://{self.host}:{self.server.get_port()}"

    # --- GUI ---------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        place_panel(gui)
        # orders: the operator's own folders (dashboard.operator.ORDER) go after the queue
        with gui.add_folder("Run", order=0):
            self._run_md = gui.add_markdown("waiting for the world…")
        with gui.add_folder("Maintenance operator", order=1) as self._maint_folder:
            self._queue_md = gui.add_markdown("no robot waiting")
            self._reply_md = gui.add_markdown("")
        with gui.add_folder("Robots", order=2):
            self._robots_md = gui.add_markdown("")
            gui.add_markdown(ROBOT_KEY)
        with gui.add_folder("PFDDR: median / threshold", expand_by_default=False, order=3):
            self._pfddr_md = gui.add_markdown("")
        with gui.add_folder("Event log", order=4):
            # (labels apart from the operator's "robot" field: one name, one control)
            self._log_robot = gui.add_dropdown("events of", robot_options(0), initial_value=ALL)
            self._log_kind = gui.add_dropdown("event kind", KIND_OPTIONS, initial_value=ALL)
            self._log_text = gui.add_text("search events", initial_value="")
            for handle in (self._log_robot, self._log_kind, self._log_text):
                handle.on_update(lambda _: self._refresh())
            self._events_md = gui.add_markdown("")

    def _set_text(self, handle, name: str, text: str) -> None:
        if self._texts.get(name) != text:
            handle.content = text
            self._texts[name] = text

    # --- the update loop -----------------------------------------------------------------------

    def _setup(self, snap: Snapshot) -> bool:
        """Build the scene once the run's configuration is known."""
        info = snap.run
        if info is None:
            info = self.bus.fetch_run_info(timeout_s=0.5)
        if info is None:
            return False
        try:
            config = RunConfig.from_dict(info.config)
        except (ConfigError, TypeError, ValueError) as e:
            log.warning("invalid run config from the world: %s", e)
            return False
        self.config = config
        self._log_robot.options = robot_options(config.robots)
        lay = layout(config.robots, config.tunnel_width_m, config.soil_length_m)
        self.scene = SwarmScene(self.server, lay, config.robots)
        add_scene_folder(self.server, self.scene, order=0.5)
        self.operator = OperatorPanel(
            self.server,
            config.robots,
            self.bus,
            token=self.token,
            require_token=self.require_token,
            speed=config.speed,
            seed=config.seed,
        )
        self.inspect = InspectPanel(
            self.server,
            config.robots,
            self.operator,
            threshold_dc=config.threshold_dc,
            on_select=self._refresh,
        )
        self.scene.robots.on_click(self.inspect.on_scene_click)
        self.timeline = Timeline(self.server, self.bus, self.operator.may_act)
        with self.server.gui.add_folder("Charts", order=3.5):  # (open: before the event log)
            self.plots = RunPlots(self.server, config.robots, config.threshold_dc)
        return True

    def _loop(self) -> None:
        # A world state wakes the refresh, which then keeps the world's even 10 Hz: a fixed-rate
        # poll beats against it, landing two refreshes within one frame of a slow browser
        # (which shows only the second). Other news alone is shown within IDLE_POLL_S.
        gap = 1.0 / UPDATE_HZ
        news = self.bus.store.world_news
        last = -gap
        while not self._stop.is_set():
            news.wait(IDLE_POLL_S)
            news.clear()
            if self._stop.wait(max(0.0, last + gap - time.monotonic())):  # at most UPDATE_HZ
                break
            last = time.monotonic()
            try:
                self.update()
            except Exception:  # keep the dashboard alive; show the bug in the log
                log.exception("dashboard update failed")

    def update(self) -> None:
        """One refresh from the latest store (the update thread calls it on each world state)."""
        snap = self.bus.store.snapshot()
        if self.scene is None and not self._setup(snap):
            return
        scene, plots = self.scene, self.plots
        if scene is None or plots is None or snap.version == self._seen:
            return
        self._seen = snap.version
        with self.server.atomic():
            scene.update(snap.world, snap.agents)
            plots.update(snap.world, snap.agents)
            self._update_panels(snap)
            if self.timeline is not None:
                self.timeline.update(snap)

    def _update_panels(self, snap: Snapshot) -> None:
        config, operator, inspect = self.config, self.operator, self.inspect
        if config is None or operator is None or inspect is None:
            return  # (all built by _setup, before the first update comes here)
        n = config.robots
        self._set_text(self._run_md, "run", run_text(snap, config, self.scene))
        now = time.monotonic()
        if now - self._tables_at >= TABLES_EVERY_S:
            self._tables_at = now
            thr = config.threshold_dc
            self._set_text(self._robots_md, "robots", robot_table(snap, n, thr))
            self._set_text(self._pfddr_md, "pfddr", pfddr_table(snap, n))
        self._set_text(
            self._events_md,
            "events",
            event_log(
                snap.events,
                EVENTS_SHOWN,
                robot_choice(self._log_robot.value),
                kind_choice(self._log_kind.value),
                self._log_text.value,
            ),
        )
        waiting = waiting_robots(snap)
        self._set_text(self._queue_md, "queue", queue_text(snap, waiting))
        state = panel_state(snap, waiting)
        operator.show(state)
        inspect.update(snap, state)
        self._set_text(self._reply_md, "reply", replies_text(snap))

    def _refresh(self) -> None:
        self._seen = -1  # a filter changed: the next update redraws, news or not

    def stop(self) -> None:
        """Stop the update thread, the bus (before its session closes) and the web server."""
        self._stop.set()
        self.bus.store.world_news.set()  # (wake the update thread)
        self._thread.join(timeout=5.0)
        self.bus.close()
        self.server.stop()
