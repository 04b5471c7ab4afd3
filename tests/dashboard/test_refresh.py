"""The dashboard refreshes on each world state, not on a clock of its own.

A fixed-rate poll beats against the world's 10 Hz and sometimes lands two refreshes within one
frame of a slow browser, which then shows only the second (issue 17: 9.6-9.7 page updates a
second at 20 robots). Here the idle poll is made a minute long: only a world state can wake
the refresh, and stopping must not wait for the poll either.
"""

from __future__ import annotations

import time

import zenoh

import dashboard.app as app_module
from dashboard.app import DashboardApp
from twin.protocol.transport import free_port, in_memory_config
from twin.protocol.wire import Keys, WorldState


def _world(tick: int) -> WorldState:
    return WorldState(tick=tick, t=tick / 10.0, robots=[], soil_face_x=[], soil_face_mass=[],
                      metrics={})  # fmt: skip


def test_each_world_state_wakes_a_refresh_and_stop_does_not_wait_for_the_poll(run_id, monkeypatch):
    monkeypatch.setattr(app_module, "IDLE_POLL_S", 60.0)
    session = zenoh.open(in_memory_config())
    app = DashboardApp(session, run_id, port=free_port())
    seen: list[int] = []
    app.update = lambda: seen.append(app.bus.store.snapshot().world.tick)  # type: ignore[method-assign,union-attr]
    pub = session.declare_publisher(Keys(run_id).world_state)
    try:
        for tick in range(1, 6):
            pub.put(_world(tick).to_msgpack())
            deadline = time.monotonic() + 10.0  # (a loaded machine may be slow to wake it)
            while tick not in seen and time.monotonic() < deadline:
                time.sleep(0.01)
            assert tick in seen, f"world state {tick} woke no refresh (refreshes: {seen})"
            time.sleep(0.15)  # more than the refreshes' least gap: none is held back
        assert seen == [1, 2, 3, 4, 5]  # one refresh each, none without news
    finally:
        t0 = time.monotonic()
        app.stop()
        stopped_in = time.monotonic() - t0
        pub.undeclare()
        session.close()
    assert stopped_in < 10.0  # the stop wakes the update thread (the idle poll is 60 s)
