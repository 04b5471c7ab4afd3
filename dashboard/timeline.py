"""A replay's timeline: seek, play and pause a recording from the dashboard.

Shown only when the bus carries a replay's ``ReplayStatus`` (``swarm-twin replay FILE
--dashboard``, or a dashboard attached to a replay); a live world has none. The slider is the
position in the recording (simulated seconds since its start); moving it sends a ``seek``, the
button toggles play and pause, the dropdown sets the speed (times the recorded pace). Between
the replay's statuses (1 Hz, and after each change) the position runs on at the replay's
speed, so the slider moves smoothly. Who may steer it is the operator panel's rule (every
client on loopback; beyond it, those who entered the token): a replay is shared by every
viewer of it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import viser

from dashboard.bus import Bus, Snapshot
from dashboard.operator import set_value
from twin.protocol.wire import CommandReply, ReplayStatus

#: Speeds offered, times the recorded pace ("max": as fast as the replay can send)
SPEEDS = ("0.25", "0.5", "1", "2", "5", "10", "50", "max")
#: After a person moves the slider, statuses do not move it back for this long: the replay's
#: answer to the seek (or to the latest of several) comes within it
HOLD_S = 1.5


def speed_label(speed: float) -> str:
    return "max" if speed == 0 else f"{speed:g}"


def position_s(status: ReplayStatus, age_s: float) -> float:
    """Where the replay is now: its status's position, run on at its speed while it plays."""
    if status.paused or status.done or status.speed == 0:
        return status.position_s
    return min(status.duration_s, status.position_s + age_s * status.speed)


def timeline_text(status: ReplayStatus, age_s: float) -> str:
    """One line: the position, the length, and what the replay is doing."""
    if status.done:
        doing = "at the end"
    elif status.paused:
        doing = "paused"
    else:
        doing = "playing at " + ("max speed" if status.speed == 0 else f"{status.speed:g}×")
    return f"**replay** · {position_s(status, age_s):.1f} / {status.duration_s:.1f} s · {doing}"


class Timeline:
    """The replay's folder: a line of status, the position slider, play/pause and speed.

    Args:
        server: the viser server.
        bus: the dashboard's bus (its worker sends the commands).
        may_act: whether a client (by id) may steer the replay.
        order: the folder's place among the dashboard's.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        bus: Bus,
        may_act: Callable[[int], bool],
        order: float = 0.25,
    ):
        self.bus = bus
        self.may_act = may_act
        gui = server.gui
        with gui.add_folder("Replay timeline", order=order, visible=False) as self.folder:
            self._text = gui.add_markdown("")
            self.slider = gui.add_slider(
                "position (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0
            )
            self.play = gui.add_button("Pause replay", icon=viser.Icon.PLAYER_PAUSE)
            self.speed = gui.add_dropdown("replay speed", SPEEDS, initial_value="1")
        self.slider.on_update(self._on_slider)
        self.play.on_click(self._on_play)
        self.speed.on_update(self._on_speed)
        self._held_until = 0.0
        self._pending: float | None = None  # a seek to send once the one in flight is answered
        self._in_flight = False
        self._shown = ""
        self.seeks_sent = 0
        self._slider_set = 0.0  # the slider's value as this side last wrote it
        self._speed_set = "1"  # the dropdown's, likewise
        self._speed_seen = 1.0  # the replay's speed when the dropdown last followed it

    # --- a person's input (viser's threads) ---------------------------------------------------

    def _allowed(self, event: viser.GuiEvent) -> bool:
        # client_id is None when the server itself set the value (update() following the replay)
        return event.client_id is not None and self.may_act(event.client_id)

    def _on_slider(self, event: viser.GuiEvent) -> None:
        value = float(self.slider.value)
        self._slider_set = value  # (taken: update() follows the replay again from here)
        if not self._allowed(event):
            return  # a viewer's move: the next update puts the slider back
        self._held_until = time.monotonic() + HOLD_S
        self._pending = value
        self._send_seek()

    def _send_seek(self) -> None:
        """One seek at a time: while one is in flight, only the latest position waits."""
        if self._in_flight or self._pending is None:
            return
        target, self._pending = self._pending, None
        self._in_flight = True
        self.seeks_sent += 1
        self.bus.request_replay("seek", on_reply=self._seek_done, position_s=target)

    def _seek_done(self, _reply: CommandReply) -> None:
        self._in_flight = False
        self._held_until = max(self._held_until, time.monotonic() + 0.3)
        self._send_seek()

    def _on_play(self, event: viser.GuiEvent) -> None:
        if self._allowed(event):
            self.bus.request_replay("toggle")

    def _on_speed(self, event: viser.GuiEvent) -> None:
        label = self._speed_set = self.speed.value
        if self._allowed(event):
            self.bus.request_replay("speed", speed=0.0 if label == "max" else float(label))
        else:
            self._speed_seen = -1.0  # a viewer's choice: the next update puts it back

    # --- following the replay (the dashboard's update thread) ---------------------------------

    def update(self, snap: Snapshot) -> None:
        status = snap.replay
        if status is None:
            return
        if not self.folder.visible:
            self.folder.visible = True
        text = timeline_text(status, snap.replay_age_s)
        if text != self._shown:
            self._text.content = self._shown = text
        if self.slider.max != status.duration_s and status.duration_s > 0:
            self.slider.max = status.duration_s
        # a value other than the one written here is a person's, its callback not run yet:
        # left alone (overwritten, the callback would read this thread's value, not theirs)
        mine = self.slider.value == self._slider_set
        if mine and time.monotonic() >= self._held_until and not self._in_flight:
            pos = round(position_s(status, snap.replay_age_s), 1)
            if abs(self.slider.value - pos) >= 0.05:
                set_value(self.slider, pos)
                self._slider_set = pos
        label, icon = (
            ("Play replay", viser.Icon.PLAYER_PLAY)
            if status.paused or status.done
            else ("Pause replay", viser.Icon.PLAYER_PAUSE)
        )
        if self.play.label != label:
            self.play.label, self.play.icon = label, icon
        # the dropdown follows the replay's speed when that changes (the operator panel's
        # speed control, another client), never a person's pick that is still on its way
        want = speed_label(status.speed)
        if status.speed != self._speed_seen and self.speed.value == self._speed_set:
            self._speed_seen = status.speed
            if want in SPEEDS and self.speed.value != want:
                set_value(self.speed, want)
                self._speed_set = want
