"""The maintenance operator's controls, per browser client, behind a token off loopback.

viser has no login. On loopback every client gets the controls. When the dashboard listens
beyond loopback, a client gets them only after its operator enters the token, checked
server-side with ``hmac.compare_digest``; other clients can watch but not act. Button callbacks
run on viser's thread pool and only queue commands for the bus's worker thread.
"""

from __future__ import annotations

import hmac
import threading
from collections.abc import Callable

import viser

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


def is_loopback(host: str) -> bool:
    """Whether a dashboard bound to ``host`` is reachable from this machine only."""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def token_ok(given: str, expected: str) -> bool:
    """Constant-time token check; an empty expected token never matches."""
    return bool(expected) and hmac.compare_digest(given.encode(), expected.encode())


class _ClientControls:
    """One client's service buttons (created when the client may act)."""

    def __init__(self, gui, n: int, service: Callable, service_all: Callable):
        self.buttons: dict[int, viser.GuiButtonHandle] = {}
        with gui.add_folder("Operator actions"):
            for r in range(1, n + 1):
                b = gui.add_button(f"Service robot {r}", visible=False, icon=viser.Icon.TOOL)
                b.on_click(lambda e, r=r: service(e, r))
                self.buttons[r] = b
            self.all = gui.add_button("Service all waiting", visible=False, icon=viser.Icon.TOOLS)
            self.all.on_click(lambda e: service_all(e))

    def show(self, waiting: set[int]) -> None:
        for r, b in self.buttons.items():
            if b.visible != (r in waiting):
                b.visible = r in waiting
        if self.all.visible != (len(waiting) > 1):
            self.all.visible = len(waiting) > 1


class OperatorPanel:
    """Per-client operator controls of one dashboard.

    Args:
        server: the viser server.
        n_robots: swarm size (one service button each).
        service: called with a robot id to queue a ``MaintainCommand``.
        service_all: called to service every waiting robot.
        token: the operator token; required from each client when ``require_token``.
        require_token: whether clients must enter ``token`` before they may act.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        n_robots: int,
        service: Callable[[int], None],
        service_all: Callable[[], None],
        *,
        token: str = "",
        require_token: bool = False,
    ):
        self.server = server
        self.n = n_robots
        self._service, self._service_all = service, service_all
        self.token = token
        self.require_token = require_token
        self._lock = threading.Lock()
        self._controls: dict[int, _ClientControls] = {}
        self.logins: dict[int, tuple] = {}  # client id -> (token field, unlock button, note)
        self._waiting: set[int] = set()
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(
            self._on_disconnect
        )  # (connect also runs for clients already up)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        if not self.require_token:
            self._grant(client)
            return
        with client.gui.add_folder("Operator login"):
            field = client.gui.add_text("operator token", initial_value="")
            button = client.gui.add_button("Unlock operator controls", icon=viser.Icon.LOCK)
            note = client.gui.add_markdown("viewers can watch; operators enter the token")
        with self._lock:
            self.logins[client.client_id] = (field, button, note)

        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            if token_ok(field.value, self.token):
                note.content = "operator controls unlocked"
                field.value = ""
                self._grant(client)
            else:
                note.content = "**wrong token**"

    def _grant(self, client: viser.ClientHandle) -> None:
        with self._lock:
            if client.client_id in self._controls:
                return
        controls = _ClientControls(client.gui, self.n, self._on_service, self._on_service_all)
        with self._lock:
            self._controls[client.client_id] = controls
            controls.show(self._waiting)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._controls.pop(client.client_id, None)
            self.logins.pop(client.client_id, None)

    def _on_service(self, event: viser.GuiEvent, robot: int) -> None:
        if event.client_id is not None and self.may_act(event.client_id):
            self._service(robot)

    def _on_service_all(self, event: viser.GuiEvent) -> None:
        if event.client_id is not None and self.may_act(event.client_id):
            self._service_all()

    def may_act(self, client_id: int) -> bool:
        """Whether client ``client_id`` has the operator controls."""
        with self._lock:
            return client_id in self._controls

    def show(self, waiting: set[int]) -> None:
        """Show each granted client a button for each robot waiting for the operator."""
        with self._lock:
            self._waiting = set(waiting)
            for controls in self._controls.values():
                controls.show(self._waiting)
