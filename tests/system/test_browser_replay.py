"""A recording in the dashboard, in a real browser (issue 17, item 7): `swarm-twin replay FILE
--dashboard` serves the page with a timeline; a click on the slider's track seeks the replay
there (the replay's status and the page's world time both say so), the button plays and
pauses it, the dropdown sets its speed. Screenshot: ``docs/dashboard-replay.png`` with
``SWARM_TWIN_SCREENSHOTS=docs``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest
import zenoh

from tests.system import test_browser as tb
from twin.protocol import wire
from twin.protocol.transport import free_port, free_tcp_endpoint, zenoh_config

pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(600),
    pytest.mark.xdist_group("replay-browser"),
]

from playwright.sync_api import Page, expect  # noqa: E402  (after test_browser's skip)

browser, shots = tb.browser, tb.shots
ROBOTS, DURATION = 3, 30.0


@pytest.fixture(scope="module")
def replaying(tmp_path_factory):
    """A recorded run replayed, paused, with its dashboard: (url, status client, duration)."""
    d = tmp_path_factory.mktemp("replay")
    run_id = f"replay{os.getpid()}"
    mcap = d / "run.mcap"
    cli = [sys.executable, "-m", "twin.launch"]
    r = subprocess.run(
        [*cli, "run", "--in-process", "--robots", str(ROBOTS), "--duration", str(DURATION),
         "--seed", "4", "--scenario", "ideal", "--run-id", run_id, "--record", str(mcap),
         "--out", str(d / "run.json"), "-q"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    endpoint, port = free_tcp_endpoint(), free_port()
    proc = subprocess.Popen(
        [*cli, "replay", str(mcap), "--dashboard", "--paused", "--port", str(port),
         "-l", endpoint, "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    client = Status(endpoint, wire.Keys(run_id))
    try:
        seen = [proc.stdout.readline() for _ in range(1)]
        while not seen[-1].startswith("dashboard: ") and seen[-1] and len(seen) < 50:
            seen.append(proc.stdout.readline())  # (viser's banner first)
        assert seen[-1].startswith("dashboard: "), "".join(seen)
        yield f"http://127.0.0.1:{port}", client
    finally:
        client.close()
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Status:
    """The replay's status and the world's time, as a client of the replay's router sees them."""

    def __init__(self, endpoint: str, keys: wire.Keys):
        self.session = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        self.keys = keys
        self.world_t = -1.0
        self.sub = self.session.declare_subscriber(keys.world_state, self._on_world)

    def _on_world(self, sample) -> None:
        self.world_t = wire.decode(wire.WorldState, sample.payload.to_bytes()).t

    def now(self) -> wire.ReplayStatus:
        cmd = wire.ReplayCommand(action="status").to_msgpack()
        for reply in self.session.get(self.keys.replay_cmd, payload=cmd, timeout=10.0):
            if reply.ok is not None:
                return wire.decode(wire.ReplayStatus, reply.ok.payload.to_bytes())
        raise AssertionError("the replay did not answer")

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def _page_t(page: Page) -> float:
    """The world time the page's Run panel shows."""
    text = page.get_by_text(re.compile(r"^t = [\d.]+ s")).first.inner_text()
    return float(re.match(r"t = ([\d.]+) s", text).group(1))


def _wait(predicate, why: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, why
        time.sleep(0.1)


def test_the_timeline_seeks_plays_and_pauses_a_recording(replaying, browser, shots):
    url, status = replaying
    page = tb._open(browser, url)
    folder = page.get_by_text("Replay timeline")
    expect(folder).to_be_visible()
    line = page.get_by_text(re.compile(r"^replay · "))
    expect(line).to_contain_text("paused")
    duration = status.now().duration_s
    assert duration == pytest.approx(DURATION, abs=0.2)

    # a click 40 % along the slider's track (the 18 s after it outlast the play below): the
    # replay goes there, and the page shows the world of that instant
    track = page.locator(".mantine-Slider-track").first
    box = track.bounding_box()
    page.mouse.click(box["x"] + 0.4 * box["width"], box["y"] + box["height"] / 2)
    _wait(lambda: status.now().seeks == 1, "the click did not seek")
    at = status.now()
    assert at.paused and at.position_s == pytest.approx(0.4 * duration, abs=0.05 * duration)
    _wait(lambda: abs(_page_t(page) - at.position_s) < 0.5, "the page is not at the instant")
    expect(line).to_contain_text(f"{at.position_s:.1f} / {duration:.1f} s")
    slider = page.get_by_role("slider")
    assert float(slider.get_attribute("aria-valuenow")) == pytest.approx(at.position_s, abs=0.1)

    # play: the world time runs on from there, on the page too; pause: it stands
    page.get_by_role("button", name="Play replay").click()
    _wait(lambda: not status.now().paused, "Play did not play")
    _wait(lambda: _page_t(page) > at.position_s + 1.0, "the page's time did not run on")
    page.get_by_role("button", name="Pause replay").click()
    _wait(lambda: status.now().paused, "Pause did not pause")
    expect(line).to_contain_text("paused")

    # a click near the start: back there
    box = track.bounding_box()
    page.mouse.click(box["x"] + 0.1 * box["width"], box["y"] + box["height"] / 2)
    _wait(lambda: status.now().seeks == 2, "the second click did not seek")
    back = status.now()
    assert back.position_s == pytest.approx(0.1 * duration, abs=0.05 * duration)
    _wait(lambda: abs(_page_t(page) - back.position_s) < 0.5, "the page did not go back")

    # the speed: 5 times the recorded pace
    tb._choose(page, "replay speed", "5")
    _wait(lambda: status.now().speed == 5.0, "the speed was not set")
    tb._screenshot(page, shots / "dashboard-replay.png")
