"""The inspect panel: one robot close up, for each browser client.

A client opens it by clicking a robot in the scene or by choosing the robot in the "inspect
robot" dropdown under the robot table. It shows the robot's dc per subsystem, true (the world's)
beside the dc PFDDR's medians imply (:func:`dashboard.plots.believed_dc`), each detection
array's median against its threshold, battery and payload, its recent controller states and its
recent events; and, to a client with the operator controls, that robot's service and recall /
release buttons, which go through the operator panel's own actions
(:meth:`dashboard.operator.OperatorPanel.act_on_robot`: same commands, same authorisation).

Clicks and the dropdown only record the choice (viser's thread pool); the dashboard's update
thread draws every panel in :meth:`InspectPanel.update`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import viser

from dashboard.bus import Snapshot
from dashboard.event_log import event_log, robot_choice
from dashboard.operator import OperatorPanel, PanelState, set_value
from dashboard.plots import SUBSYSTEM_DC, believed_dc
from twin.protocol import params as P
from twin.protocol.wire import AgentState

NONE = "none"
ORDER = 2.5  # after the robot table (dashboard.app's "Robots" folder is 2)
STATES_KEPT = 8
EVENTS_SHOWN = 8
REDRAW_EVERY_S = 0.5  # as the robot table: a markdown table is re-rendered from scratch
HINT = "click a robot in the scene, or choose it above"


# --- content (pure: snapshot in, rows and markdown out) -----------------------------------------


@dataclass(frozen=True)
class DcRow:
    """One subsystem's dc: the world's (motor: the worse wheel) and what PFDDR infers (None
    while the robot has no agent state or runs without PFDDR)."""

    subsystem: str
    true: float
    believed: float | None
    flagged: bool


def _truth(snap: Snapshot, robot: int) -> dict:
    if snap.world is None:
        return {}
    rows = (r for r in snap.world.robots if isinstance(r, dict) and r.get("id") == robot)
    return next(rows, {})


def _dc(truth: dict) -> dict:
    dc = truth.get("dc")
    return dc if isinstance(dc, dict) else {}


def dc_rows(snap: Snapshot, robot: int, threshold_dc: float) -> list[DcRow]:
    """``robot``'s dc per subsystem, true and as PFDDR infers it."""
    dc, agent = _dc(_truth(snap, robot)), snap.agents.get(robot)
    rows = []
    for s, keys in SUBSYSTEM_DC.items():
        true = max(float(dc.get(k, 0.0)) for k in keys)
        believed = believed_dc(agent, s, threshold_dc) if agent and agent.pfddr else None
        rows.append(DcRow(s, true, believed, agent is not None and s in agent.flags))
    return rows


def array_rows(agent: AgentState | None) -> list[tuple[str, float | None, float, int]]:
    """Each detection array: (name, median or None while it is empty, threshold, states in
    it), in name order."""
    if agent is None or not agent.pfddr:
        return []
    return [(n, agent.medians.get(n), float(agent.thresholds[n]), int(agent.fill.get(n, 0)))
            for n in sorted(agent.thresholds)]  # fmt: skip


def _header(snap: Snapshot, robot: int) -> list[str]:
    w, a = _truth(snap, robot), snap.agents.get(robot)
    state = a.state if a is not None else "no agent state"
    if not w.get("alive", True):
        state = "**dead**"
    elif not w.get("responsive", True):
        state = f"**agent lost** (last: {state})"
    battery = float(w.get("battery", a.battery if a else 0.0))
    payload = float(w.get("payload", a.payload if a else 0.0))
    where = (f"hops {a.hops}" if a.localised else "**not localised**") if a else ""
    t = f"world time {snap.world.t:.1f} s" if snap.world is not None else ""
    line = " · ".join(x for x in (f"**R{robot}**", state, f"battery {battery:.0%}",
                                  f"payload {payload:.2f}", where, t) if x)  # fmt: skip
    notes = []
    if a is not None and a.flags:
        notes.append("flagged " + ", ".join(a.flags))
    if w.get("waiting_operator"):
        notes.append("waits for the operator")
    if w.get("maintenance"):
        notes.append("in maintenance: " + ", ".join(w["maintenance"]))
    if snap.run is not None and robot in snap.run.recalled:
        notes.append("recalled home")
    return [line] + ([" · ".join(notes)] if notes else [])


def _dc_table(snap: Snapshot, robot: int, threshold_dc: float) -> list[str]:
    lines = ["| subsystem | true dc | PFDDR dc | flagged |", "|---|---|---|---|"]
    for row in dc_rows(snap, robot, threshold_dc):
        believed = "off" if row.believed is None else f"{row.believed:.2f}"
        lines.append(f"| {row.subsystem} | {row.true:.2f} | {believed} | "
                     f"{'⚑' if row.flagged else '–'} |")  # fmt: skip
    dc = _dc(_truth(snap, robot))
    lines.append("")
    lines.append(
        f"motor wheels (true): left {float(dc.get('motor_left', 0.0)):.2f} · right "
        f"{float(dc.get('motor_right', 0.0)):.2f} · thresholds at dc {threshold_dc:g}"
    )
    return lines


def _array_table(agent: AgentState | None) -> list[str]:
    rows = array_rows(agent)
    if not rows:
        return ["PFDDR off" if agent is not None else "no detection arrays yet"]
    lines = ["| detection array | median | threshold | states |", "|---|---|---|---|"]
    for name, med, thr, fill in rows:
        text = "–" if med is None else f"{med:.3g}"
        if med is not None and med > thr:
            text = f"**{text}**"  # over the threshold
        lines.append(f"| {name} | {text} | {thr:.3g} | {fill}/{P.ARRAY_LENGTH} |")
    return lines


def inspect_text(
    snap: Snapshot,
    robot: int,
    threshold_dc: float = 0.15,
    states: Sequence[tuple[float, str]] = (),
    events_shown: int = EVENTS_SHOWN,
) -> str:
    """The inspect panel of ``robot`` as markdown; ``states``: its recent controller states,
    newest first (:meth:`StateHistory.recent`)."""
    if snap.world is None and robot not in snap.agents:
        return f"no state of R{robot} yet"
    parts = ["\n\n".join(_header(snap, robot))]
    parts.append("\n".join(_dc_table(snap, robot, threshold_dc)))
    parts.append("\n".join(_array_table(snap.agents.get(robot))))
    recent = " ← ".join(f"{s} ({t:.0f} s)" for t, s in states) or "–"
    parts.append(f"**recent states** (newest first): {recent}")
    events = event_log(snap.events, events_shown, robot=robot)
    parts.append(f"**recent events**\n\n{events}")
    return "\n\n".join(parts)


class StateHistory:
    """Each robot's recent controller states (the changes, with the agent's time), from the
    agent states the dashboard sees; a run started again (its time going back) starts afresh."""

    def __init__(self, keep: int = STATES_KEPT):
        self.keep = keep
        self._states: dict[int, deque[tuple[float, str]]] = {}

    def record(self, agents: dict[int, AgentState]) -> None:
        for r, a in agents.items():
            q = self._states.setdefault(r, deque(maxlen=self.keep))
            if q and a.t < q[-1][0]:
                q.clear()
            if not q or q[-1][1] != a.state:
                q.append((a.t, a.state))

    def recent(self, robot: int) -> list[tuple[float, str]]:
        """``robot``'s recent states, newest first: (time it began, state)."""
        return list(reversed(self._states.get(robot, ())))


# --- the panel (viser) --------------------------------------------------------------------------


class _ClientInspect:
    """One client's panel: the dropdown, the text, the robot's operator buttons."""

    def __init__(self, client: viser.ClientHandle, n: int):
        gui = client.gui
        self.client_id = client.client_id
        self.selected: int | None = None
        self.dirty = False
        self.text = ""
        with gui.add_folder("Inspect robot", order=ORDER):
            options = (NONE, *(f"R{r}" for r in range(1, n + 1)))
            self.choose = gui.add_dropdown("inspect robot", options, initial_value=NONE)
            self.body = gui.add_markdown(HINT)
            self.service = gui.add_button("Service R1", visible=False, icon=viser.Icon.TOOL)
            self.recall = gui.add_button("Recall R1", visible=False, icon=viser.Icon.HOME)

    def show(self, robot: int | None, text: str, state: PanelState, may_act: bool) -> None:
        option = NONE if robot is None else f"R{robot}"
        if self.choose.value != option:
            set_value(self.choose, option)
        text = HINT if robot is None else text
        if text != self.text:
            self.body.content = self.text = text
        serve = may_act and robot is not None and robot in state.waiting
        recall = may_act and robot is not None
        if serve and robot is not None:
            flags = ", ".join(state.flags.get(robot, ()))
            _set(self.service, "label", f"Service R{robot}" + (f" ({flags})" if flags else ""))
        if recall and robot is not None:
            held = robot in state.recalled
            _set(self.recall, "label", f"{'Release' if held else 'Recall'} R{robot}")
        _set(self.service, "visible", serve)
        _set(self.recall, "visible", recall)


def _set(handle: viser.GuiButtonHandle, name: str, value: object) -> None:
    if getattr(handle, name) != value:  # (only what changed goes to the browser)
        setattr(handle, name, value)


class InspectPanel:
    """Every client's inspect panel of one dashboard.

    Args:
        server: the viser server.
        n_robots: swarm size.
        operator: the operator panel, whose per-robot actions the buttons run.
        threshold_dc: the dc at which PFDDR's thresholds are set.
        on_select: called (from viser's thread pool) when a client chooses a robot, so that the
            next update draws it even if nothing new came from the bus.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        n_robots: int,
        operator: OperatorPanel,
        *,
        threshold_dc: float = 0.15,
        on_select: Callable[[], None] | None = None,
    ):
        self.n = n_robots
        self.operator = operator
        self.threshold_dc = threshold_dc
        self.history = StateHistory()
        self._on_select = on_select
        self._lock = threading.Lock()
        self._clients: dict[int, _ClientInspect] = {}
        self._drawn_at = 0.0
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        panel = _ClientInspect(client, self.n)
        panel.choose.on_update(
            lambda _: self.select(client.client_id, robot_choice(panel.choose.value))
        )
        panel.service.on_click(lambda e: self._act(e, "service"))
        panel.recall.on_click(lambda e: self._act(e, "recall"))
        with self._lock:
            self._clients[client.client_id] = panel

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._clients.pop(client.client_id, None)

    def selected(self, client_id: int) -> int | None:
        """The robot client ``client_id`` inspects (None: none)."""
        with self._lock:
            panel = self._clients.get(client_id)
            return panel.selected if panel is not None else None

    def select(self, client_id: int, robot: int | None) -> None:
        """Client ``client_id`` inspects ``robot`` (None: nothing); drawn by the next update."""
        if robot is not None and not 1 <= robot <= self.n:
            return
        with self._lock:
            panel = self._clients.get(client_id)
            if panel is None or panel.selected == robot:
                return
            panel.selected, panel.dirty = robot, True
        if self._on_select is not None:
            self._on_select()

    def on_scene_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the robots' batched mesh: its instance is the robot's index."""
        if event.instance_index is not None:
            self.select(event.client_id, event.instance_index + 1)

    def _act(self, event: viser.GuiEvent, action: str) -> None:
        robot = self.selected(event.client_id) if event.client_id is not None else None
        if robot is not None:
            self.operator.act_on_robot(event, action, robot)

    def update(self, snap: Snapshot, state: PanelState) -> None:
        """Record the robots' states; redraw each client's panel (every ``REDRAW_EVERY_S``, or
        at once for a client that chose another robot). From the update thread only."""
        self.history.record(snap.agents)
        now = time.monotonic()
        due = now - self._drawn_at >= REDRAW_EVERY_S
        with self._lock:
            todo = [(p, p.selected) for p in self._clients.values() if due or p.dirty]
            for p, _ in todo:
                p.dirty = False
        if due:
            self._drawn_at = now
        texts: dict[int, str] = {}
        for panel, robot in todo:
            if robot is not None and robot not in texts:
                texts[robot] = inspect_text(snap, robot, self.threshold_dc,
                                            self.history.recent(robot))  # fmt: skip
            text = texts.get(robot, "") if robot is not None else ""
            panel.show(robot, text, state, self.operator.may_act(panel.client_id))
