"""The maintenance operator's controls, per browser client, behind a token off loopback.

viser has no login. On loopback every client gets the controls. When the dashboard listens
beyond loopback, a client gets them only after its operator enters the token, checked
server-side with ``hmac.compare_digest``; other clients can watch but not act.

The controls: run control (pause, resume, speed, reset with a seed, automatic maintenance),
a service button for each robot waiting in the zone and one for all of them, a recall button
per robot, and in demo mode a control that raises a robot's degradation. Every one of them only
queues a command for the bus's worker thread; the world validates it and its answer (refusals
with their reason) is shown to the operator who asked, as a notification and as text.
"""

from __future__ import annotations

import hmac
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import viser

from dashboard.bus import Bus
from twin.protocol.wire import DEGRADE_TARGETS, SPEED_RANGE, CommandReply

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
#: Where the per-client folders go among the dashboard's own (see ``dashboard.app``)
ORDER = 1.5


T = TypeVar("T")


def set_value(handle: viser.GuiInputHandle[T], value: T) -> None:
    """``handle.value = value``, viser's API; mypy reads that property as read-only (viser 1.1
    defines its setter apart from its getter), hence the one ignore, here."""
    handle.value = value  # type: ignore[misc]


def is_loopback(host: str) -> bool:
    """Whether a dashboard bound to ``host`` is reachable from this machine only."""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def token_ok(given: str, expected: str) -> bool:
    """Constant-time token check; an empty expected token never matches."""
    return bool(expected) and hmac.compare_digest(given.encode(), expected.encode())


@dataclass(frozen=True)
class PanelState:
    """What the operator controls show, from the bus (robots waiting, recalled, run mode)."""

    waiting: frozenset[int] = frozenset()
    recalled: frozenset[int] = frozenset()
    demo: bool = False
    auto: bool = False
    paused: bool = False
    flags: dict[int, tuple[str, ...]] = field(default_factory=dict)


class _ClientControls:
    """One client's controls (created when the client may act)."""

    def __init__(self, client: viser.ClientHandle, panel: OperatorPanel):
        self.client, self.panel = client, panel
        gui, n = client.gui, panel.n
        self.state = PanelState()
        with gui.add_folder("Operator actions", order=ORDER + 0.1):
            self.reply = gui.add_markdown("no command sent yet")
            self.service: dict[int, viser.GuiButtonHandle] = {}
            for r in range(1, n + 1):
                b = gui.add_button(f"Service robot {r}", visible=False, icon=viser.Icon.TOOL)
                b.on_click(self._on_service(r))
                self.service[r] = b
            self.all = gui.add_button("Service all waiting", visible=False, icon=viser.Icon.TOOLS)
            self.all.on_click(lambda e: self._act(e, self._service_all))
            self.auto = gui.add_checkbox("automatic maintenance", initial_value=False)
            self.auto.on_update(lambda e: self._act(e, self._auto))
            self.robot = gui.add_dropdown("robot", [str(r) for r in range(1, n + 1)])
            self.robot.on_update(lambda e: self._label_recall())
            self.recall = gui.add_button("Recall robot 1", icon=viser.Icon.HOME)
            self.recall.on_click(lambda e: self._act(e, self._recall))
            self.recalled_md = gui.add_markdown("")
            # demo mode only: raise the chosen robot's degradation to watch PFDDR react
            self.demo_sub = gui.add_dropdown(
                "subsystem", DEGRADE_TARGETS, initial_value="motor", visible=False
            )
            self.demo_dc = gui.add_number("dc +", 0.3, min=0.01, max=1.0, step=0.01, visible=False)
            self.demo = gui.add_button(
                "Raise dc (demo)", icon=viser.Icon.ALERT_TRIANGLE, visible=False
            )
            self.demo.on_click(lambda e: self._act(e, self._degrade))
        with gui.add_folder("Run controls", order=ORDER + 0.2):
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.pause.on_click(lambda e: self._act(e, self._send, "pause"))
            self.resume = gui.add_button("Resume", icon=viser.Icon.PLAYER_PLAY)
            self.resume.on_click(lambda e: self._act(e, self._send, "resume"))
            lo, hi = SPEED_RANGE
            # no min/max on the field: the browser would clamp 99 to 50 silently; the world
            # refuses a speed outside its range and says which range (shown as its answer)
            self.speed = gui.add_number(f"speed × ({lo:g}-{hi:g})", panel.speed, step=0.1)
            b = gui.add_button("Set speed", icon=viser.Icon.CLOCK)
            b.on_click(lambda e: self._act(e, self._set_speed))
            self.seed = gui.add_number("seed", panel.seed, min=0, step=1)
            b = gui.add_button("Reset run", icon=viser.Icon.REFRESH)
            b.on_click(lambda e: self._act(e, self._reset))

    # --- actions (viser's thread pool; they only queue commands) ------------------------------

    def _act(self, event: viser.GuiEvent, action, *args) -> None:
        # client_id is None when the server itself set a value (syncing the checkbox)
        if event.client_id is not None and self.panel.may_act(event.client_id):
            action(*args)

    def _on_service(self, robot: int) -> Callable[[viser.GuiEvent], None]:
        return lambda e: self._act(e, self._service, robot)

    def _send(self, action: str, **fields) -> None:
        self.panel.bus.request_control(action, self._answer, **fields)

    def _service(self, robot: int) -> None:
        self.panel.bus.request_maintain(robot, on_reply=self._answer)

    def _service_all(self) -> None:
        for r in sorted(self.state.waiting):
            self.panel.bus.request_maintain(r, on_reply=self._answer)

    def _recall(self) -> None:
        self._toggle_recall(int(self.robot.value))

    def _toggle_recall(self, robot: int) -> None:
        """Recall ``robot`` home, or release it when it is recalled already."""
        self._send("recall", robot=robot, on=robot not in self.state.recalled)

    def _label_recall(self) -> None:
        r = int(self.robot.value)
        label = f"Release robot {r}" if r in self.state.recalled else f"Recall robot {r}"
        if self.recall.label != label:
            self.recall.label = label

    def _auto(self) -> None:
        self._send("auto_maintenance", on=bool(self.auto.value))

    def _set_speed(self) -> None:
        self._send("speed", value=float(self.speed.value))

    def _reset(self) -> None:
        self._send("reset", seed=int(self.seed.value))

    def _degrade(self) -> None:
        self._send("degrade", robot=int(self.robot.value), subsystem=self.demo_sub.value,
                   value=float(self.demo_dc.value))  # fmt: skip

    def _answer(self, reply: CommandReply) -> None:
        """The world's answer, to this operator only (from the bus's worker)."""
        word = "done" if reply.ok else "refused"
        self.reply.content = f"last command **{word}**: {reply.reason}"
        self.client.add_notification(
            "done" if reply.ok else "refused",
            reply.reason,
            auto_close_seconds=4.0 if reply.ok else 8.0,
            color="green" if reply.ok else "red",
        )
        if not reply.ok:
            set_value(self.auto, self.state.auto)  # a refused toggle shows the world's mode again

    # --- state from the bus ---------------------------------------------------------------------

    def show(self, state: PanelState) -> None:
        old, self.state = self.state, state
        for r, b in self.service.items():
            if (r in state.waiting) != (r in old.waiting) or b.visible != (r in state.waiting):
                b.visible = r in state.waiting
                flags = state.flags.get(r, ())
                b.label = f"Service robot {r}" + (f" ({', '.join(flags)})" if flags else "")
        if self.all.visible != bool(state.waiting):
            self.all.visible = bool(state.waiting)
        self._label_recall()
        if state.recalled != old.recalled:
            held = ", ".join(str(r) for r in sorted(state.recalled))
            self.recalled_md.content = f"recalled home: {held}" if held else ""
        if state.auto != old.auto:
            set_value(self.auto, state.auto)
        if self.demo.visible != state.demo:
            for h in (self.demo_sub, self.demo_dc, self.demo):
                h.visible = state.demo


class OperatorPanel:
    """Per-client operator controls of one dashboard.

    Args:
        server: the viser server.
        n_robots: swarm size.
        bus: where the commands go (:meth:`Bus.request_maintain`, :meth:`Bus.request_control`).
        token: the operator token; required from each client when ``require_token``.
        require_token: whether clients must enter ``token`` before they may act.
        speed, seed: the run's, as the controls' initial values.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        n_robots: int,
        bus: Bus,
        *,
        token: str = "",
        require_token: bool = False,
        speed: float = 1.0,
        seed: int = 0,
    ):
        self.server = server
        self.n = n_robots
        self.bus = bus
        self.token = token
        self.require_token = require_token
        lo, hi = SPEED_RANGE
        self.speed, self.seed = min(hi, max(lo, speed)), seed
        self._lock = threading.Lock()
        self._controls: dict[int, _ClientControls] = {}
        self.logins: dict[int, tuple] = {}  # client id -> (token field, unlock button, note)
        self._state = PanelState()
        server.on_client_connect(self._on_connect)  # (also runs for clients already up)
        server.on_client_disconnect(self._on_disconnect)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        if not self.require_token:
            self._grant(client)
            return
        with client.gui.add_folder("Operator login", order=ORDER) as folder:
            field_ = client.gui.add_text("operator token", initial_value="")
            button = client.gui.add_button("Unlock operator controls", icon=viser.Icon.LOCK)
            note = client.gui.add_markdown("viewers can watch; operators enter the token")
        with self._lock:
            self.logins[client.client_id] = (field_, button, note)

        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            if token_ok(field_.value, self.token):
                note.content = "operator controls unlocked"
                set_value(field_, "")
                self._grant(client)
                folder.visible = False  # (kept, not removed: the test reads its note)
            else:
                note.content = "**wrong token**"

    def _grant(self, client: viser.ClientHandle) -> None:
        with self._lock:
            if client.client_id in self._controls:
                return
        controls = _ClientControls(client, self)
        with self._lock:
            self._controls[client.client_id] = controls
            controls.show(self._state)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._controls.pop(client.client_id, None)
            self.logins.pop(client.client_id, None)

    def may_act(self, client_id: int) -> bool:
        """Whether client ``client_id`` has the operator controls."""
        with self._lock:
            return client_id in self._controls

    def act_on_robot(self, event: viser.GuiEvent, action: str, robot: int) -> None:
        """One robot's action, ``"service"`` or ``"recall"`` (release when recalled), for the
        client behind ``event`` (the inspect panel's buttons): what that client's own buttons
        do, its answer shown there too; nothing for a client without the operator controls."""
        with self._lock:
            controls = self._controls.get(event.client_id) if event.client_id is not None else None
        if controls is None:
            return
        do = {"service": controls._service, "recall": controls._toggle_recall}[action]
        controls._act(event, do, robot)

    def show(self, state: PanelState) -> None:
        """Bring every granted client's controls up to ``state`` (only what changed is sent)."""
        with self._lock:
            self._state = state
            for controls in self._controls.values():
                controls.show(state)
