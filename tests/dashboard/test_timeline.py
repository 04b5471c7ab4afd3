"""A replay's timeline in the dashboard (issue 17, item 7): where it shows the replay to be,
and a person's slider, play button and speed reaching a real replay over a real session; a
live world shows none; a viewer off loopback cannot steer it."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import pytest
import zenoh

from dashboard.app import DashboardApp
from dashboard.timeline import position_s, timeline_text
from tests.dashboard.test_dashboard import FakeBrowser
from tests.dashboard.test_dashboard import _wait as _wait_s
from tests.helpers import replay_status
from twin.launch.recording import Recording
from twin.launch.replay import Replay
from twin.protocol.config import RunConfig
from twin.protocol.transport import free_port, in_memory_config
from twin.world.node import WorldNode

# an old recording (2 robots, 0.23 s of the recorder's clock): small, and a real file
RECORDING = Path(__file__).parents[1] / "twin" / "launch" / "data" / "msgpack-recording.mcap"


def _wait(predicate, timeout_s: float = 30.0) -> bool:
    """(bounded waits: a loaded machine gets 30 s, a passing run waits for nothing)"""
    return _wait_s(predicate, timeout_s)


def test_the_position_runs_on_at_the_replays_speed_only_while_it_plays():
    assert position_s(replay_status(), 1.5) == pytest.approx(13.0)
    assert position_s(replay_status(), 100.0) == 60.0  # (never past the end)
    for stands in (dict(paused=True), dict(done=True), dict(speed=0.0)):
        assert position_s(replay_status(**stands), 1.5) == 10.0
    assert timeline_text(replay_status(), 0.5) == "**replay** · 11.0 / 60.0 s · playing at 2×"
    assert timeline_text(replay_status(paused=True), 0.5).endswith("· paused")
    assert timeline_text(replay_status(done=True), 0.5).endswith("· at the end")
    assert timeline_text(replay_status(speed=0.0), 0.5).endswith("playing at max speed")


def test_a_live_world_has_no_timeline(run_id):
    session = zenoh.open(in_memory_config())
    world = WorldNode(
        session, RunConfig(robots=1, clock="realtime", run_id=run_id), agent_wait_s=0.5
    )
    thread = threading.Thread(target=world.run, daemon=True)
    thread.start()
    app = DashboardApp(session, run_id, port=free_port())
    try:
        assert _wait(lambda: app.timeline is not None and app.bus.store.snapshot().world)
        time.sleep(1.5)  # (a replay says where it is once a second)
        assert app.timeline is not None and not app.timeline.folder.visible
    finally:
        world.stop()
        thread.join(timeout=5.0)
        app.stop()
        world.close()
        session.close()


def test_the_slider_play_and_speed_steer_the_replay_but_not_for_a_viewer():
    session = zenoh.open(in_memory_config())
    recording = Recording(RECORDING)
    replay = Replay(session, recording, paused=True, speed=1.0)
    thread = threading.Thread(target=lambda: replay.run(linger_s=math.inf), daemon=True)
    thread.start()
    app = DashboardApp(session, recording.run, port=free_port(), require_token=True, token="k")
    browser = None
    try:
        assert _wait(lambda: app.timeline is not None and app.timeline.folder.visible)
        timeline = app.timeline
        assert timeline.slider.max == pytest.approx(recording.duration_s)
        assert timeline.play.label == "Play replay"  # (paused)
        browser = FakeBrowser(app.server.get_port())
        assert _wait(lambda: len(app.operator.logins) == 1)
        ((client_id, (field, button, _note)),) = app.operator.logins.items()
        # a viewer: its moves change nothing
        browser.set(timeline.slider, value=0.1)
        browser.set(timeline.play, value=True)
        time.sleep(1.0)
        assert replay.seeks == 0 and replay.status().paused and timeline.seeks_sent == 0
        # the operator
        browser.set(field, value="k")
        time.sleep(0.2)
        browser.set(button, value=True)
        assert _wait(lambda: app.operator.may_act(client_id))
        browser.set(timeline.slider, value=0.1)
        assert _wait(lambda: replay.seeks == 1), "the slider did not seek"
        assert replay.status().position_s == pytest.approx(0.1)
        assert replay.status().paused  # (a seek keeps it paused)
        browser.set(timeline.speed, value="5")
        assert _wait(lambda: replay.status().speed == 5.0)
        browser.set(timeline.play, value=True)
        assert _wait(lambda: not replay.status().paused)
        assert _wait(lambda: replay.status().done)
        assert _wait(
            lambda: timeline.play.label == "Play replay" and "at the end" in timeline._shown
        )
        # several moves in a row: one seek in flight at a time, and the last one wins
        replay.pause()
        for v in (0.05, 0.1, 0.15, 0.2):
            browser.set(timeline.slider, value=v)
        # (on a busy machine the last move may still be on its way when the first seeks are
        # done: wait for the replay to settle where the last move put it, or time out)
        assert _wait(
            lambda: (
                not timeline._in_flight
                and not timeline._pending
                and replay.status().position_s == pytest.approx(0.2)
            )
        ), f"the last move did not win: at {replay.status().position_s} s"
        assert 2 <= replay.seeks <= 5 and timeline.seeks_sent == replay.seeks
    finally:
        if browser is not None:
            browser.close()
        app.stop()
        replay.stop()
        thread.join(timeout=10.0)
        recording.close()
        session.close()
