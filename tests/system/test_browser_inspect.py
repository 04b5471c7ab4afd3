"""The inspect panel in a real browser (issue 17): a click on a robot in the 3-D scene opens its
panel, whose dc values are the world's on the bus; the dropdown under the robot table opens
another; a viewer sees the panel but not the operator's buttons, which the operator's page has.

The same `swarm-twin up` as tests/system/test_browser.py (its ``Twin``, one per module), paused
from the bus so that the robots stand still where the test clicks: the camera looks straight
down on the site (``dashboard.scene``), so a robot's pixel follows from its position. Screenshot:
``docs/dashboard-inspect.png`` with ``SWARM_TWIN_SCREENSHOTS=docs``.
"""

from __future__ import annotations

import math
import re
import threading
import time

import pytest

from tests.system import test_browser as tb
from twin.protocol.config import RunConfig
from twin.protocol.site import layout
from twin.protocol.transport import encoding
from twin.protocol.wire import AgentState, CommandReply, ControlCommand, Keys, decode

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600), pytest.mark.xdist_group("browser")]

from playwright.sync_api import Page, expect  # noqa: E402  (after test_browser's skip)

# the module fixtures of test_browser.py, one twin and one browser for this module
twin, browser, shots = tb.twin, tb.browser, tb.shots
FOV_RAD = math.radians(75.0)  # viser's initial camera
SUBSYSTEMS = ("sensor", "motor", "excavation")


def _control(twin: tb.Twin, action: str, **fields) -> CommandReply:
    """Send a ``ControlCommand`` from the test's own session, as any operator tool would."""
    cmd = ControlCommand(action=action, token=tb.TOKEN, **fields)
    for reply in twin.session.get(Keys("default").cmd_control, payload=cmd.to_msgpack(),
                                  encoding=encoding(ControlCommand), timeout=10.0):  # fmt: skip
        if reply.ok is not None:
            return decode(CommandReply, reply.ok.payload.to_bytes())
    raise AssertionError(f"no answer to {action}")


class Agents:
    """Every agent's latest AgentState, from the bus."""

    def __init__(self, twin: tb.Twin):
        self.lock = threading.Lock()
        self.latest: dict[int, AgentState] = {}
        self.keys = Keys("default")
        self.sub = twin.session.declare_subscriber(self.keys.all_robots("state"), self._on)

    def _on(self, sample) -> None:
        robot = self.keys.robot_id(str(sample.key_expr))
        if robot is not None:
            with self.lock:
                self.latest[robot] = decode(AgentState, sample.payload.to_bytes(), robot=robot)

    def get(self, robot: int) -> AgentState | None:
        with self.lock:
            return self.latest.get(robot)


@pytest.fixture(scope="module")
def paused(twin):
    """The twin paused 40 s in (the robots spread out, their arrays filling), standing still."""
    agents = Agents(twin)
    try:
        assert twin.wait(lambda: (s := twin.latest()) is not None and s.t > 40.0, 120.0)
        assert _control(twin, "pause").ok
        assert twin.wait(lambda: _stands_still(twin), 10.0), "the world did not pause"
        yield agents
    finally:
        agents.sub.undeclare()


def _stands_still(twin: tb.Twin) -> bool:
    t = twin.latest().t
    time.sleep(0.5)  # (the world publishes at 10 Hz, paused or not)
    return twin.latest().t == t


def _shown_t(header) -> float:
    return float(re.search(r"world time (\d+\.\d) s", header.inner_text()).group(1))


def _screen(page: Page, x: float, y: float) -> tuple[float, float]:
    """Where the point (x, y) of the floor is on the page, from the dashboard's initial camera:
    above the site's middle at 0.9 of its length, looking straight down, +y up the screen."""
    lay = layout(5)
    cx, height = 0.5 * (lay.zone_x_min + lay.x_end), 0.9 * (lay.x_end - lay.zone_x_min)
    box = page.locator("canvas").first.bounding_box()
    px_per_m = box["height"] / 2 / (height * math.tan(FOV_RAD / 2))
    mid_x, mid_y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    return mid_x + (x - cx) * px_per_m, mid_y - y * px_per_m


def _clickable_robot(twin: tb.Twin, page: Page) -> int:
    """The robot furthest from the others (and their labels) on the canvas left of the control
    panel."""
    robots = twin.latest().robots

    def room(r: dict) -> float:
        return min(math.hypot(r["x"] - o["x"], r["y"] - o["y"]) for o in robots if o is not r)

    shown = [r for r in robots if 100 < _screen(page, r["x"], r["y"])[0] < 1000]
    best = max(shown, key=room, default=None)
    assert best is not None and room(best) > 0.25, f"no robot to click: {robots}"
    return int(best["id"])


def _dc_on_page(page: Page) -> dict[str, tuple[str, str]]:
    """The inspect panel's dc table: subsystem -> (true, PFDDR) as the page shows them."""
    table = page.get_by_role("table").filter(has_text="true dc")
    out = {}
    for s in SUBSYSTEMS:
        cells = table.get_by_role("row", name=re.compile(rf"^{s} ")).get_by_role("cell")
        texts = cells.all_inner_texts()
        out[s] = (texts[1].strip(), texts[2].strip())
    return out


def _world_dc(twin: tb.Twin, robot: int) -> dict[str, str]:
    dc = twin.latest().robots[robot - 1]["dc"]
    true = {"sensor": dc["sensor"], "motor": max(dc["motor_left"], dc["motor_right"]),
            "excavation": dc["excavation"]}  # fmt: skip
    return {s: f"{v:.2f}" for s, v in true.items()}


def _pfddr_dc(agents: Agents, robot: int) -> dict[str, str]:
    from dashboard.plots import believed_dc

    a, thr = agents.get(robot), RunConfig().threshold_dc
    return {s: f"{believed_dc(a, s, thr):.2f}" for s in SUBSYSTEMS}


def _shows_the_bus(page: Page, twin: tb.Twin, agents: Agents, robot: int) -> bool:
    shown = _dc_on_page(page)
    world, pfddr = _world_dc(twin, robot), _pfddr_dc(agents, robot)
    return all(shown[s] == (world[s], pfddr[s]) for s in SUBSYSTEMS)


def test_a_click_on_a_robot_in_the_scene_opens_its_panel_with_the_worlds_dc(
    twin, browser, paused, shots
):
    agents = paused
    page = tb._open(browser, twin.url)
    tb._field(page, "operator token").fill(tb.TOKEN)
    page.get_by_role("button", name="Unlock operator controls").click(no_wait_after=True)
    expect(page.get_by_role("button", name="Pause")).to_be_visible(timeout=15_000)
    robot = _clickable_robot(twin, page)
    # something to see: raise two of its dc (demo mode; the scenario is ideal, so no other wear)
    assert _control(twin, "degrade", robot=robot, subsystem="motor_right", value=0.3).ok
    assert _control(twin, "degrade", robot=robot, subsystem="excavation", value=0.2).ok
    assert twin.wait(lambda: _world_dc(twin, robot)["motor"] == "0.30", 10.0)
    assert twin.wait(lambda: _world_dc(twin, robot)["excavation"] == "0.20", 10.0)

    r = twin.latest().robots[robot - 1]
    px, py = _screen(page, r["x"], r["y"])
    header = page.get_by_text(f"R{robot} · ", exact=False).first
    opened_at = time.monotonic()
    for dy in (3, 0, 6):  # (a little below the middle: the robot's label sits above it)
        page.mouse.click(px, py + dy)
        try:
            expect(tb._field(page, "inspect robot")).to_have_value(f"R{robot}", timeout=5_000)
            break
        except AssertionError:
            continue
    expect(tb._field(page, "inspect robot")).to_have_value(f"R{robot}", timeout=1)
    expect(header).to_be_visible(timeout=10_000)
    print(f"\nrobot {robot}'s panel {time.monotonic() - opened_at:.1f} s after the click")
    assert twin.wait(lambda: _shows_the_bus(page, twin, agents, robot), 10.0), (
        f"page {_dc_on_page(page)}, world {_world_dc(twin, robot)}, "
        f"PFDDR {_pfddr_dc(agents, robot)}"
    )
    assert _dc_on_page(page)["motor"][0] == "0.30"
    expect(page.get_by_role("table").filter(has_text="detection array")).to_be_visible()

    # the operator's button for that robot, through the operator panel's recall
    page.get_by_role("button", name=f"Recall R{robot}", exact=True).click(no_wait_after=True)
    expect(page.get_by_text(f"robot {robot} recalled").first).to_be_visible(timeout=15_000)
    expect(page.get_by_role("button", name=f"Release R{robot}", exact=True)).to_be_visible()
    tb._screenshot(page, shots / "dashboard-inspect.png")
    page.get_by_role("button", name=f"Release R{robot}", exact=True).click(no_wait_after=True)
    expect(page.get_by_text(f"robot {robot} released").first).to_be_visible(timeout=15_000)

    # live: resumed, the panel's clock moves with the world's
    before = _shown_t(header)
    assert _control(twin, "resume").ok
    assert twin.wait(lambda: _shown_t(header) > before + 1.0, 30.0), "the panel stood still"
    assert _control(twin, "pause").ok
    assert twin.wait(lambda: _stands_still(twin), 10.0)
    page.context.close()


def test_a_viewer_opens_a_panel_from_the_table_without_the_operators_buttons(twin, browser, paused):
    agents = paused
    page = tb._open(browser, twin.url)
    expect(page.get_by_text("Unlock operator controls")).to_be_visible(timeout=30_000)
    tb._choose(page, "inspect robot", "R2")
    expect(page.get_by_text("R2 · ", exact=False).first).to_be_visible(timeout=10_000)
    assert twin.wait(lambda: _shows_the_bus(page, twin, agents, 2), 10.0), (
        f"page {_dc_on_page(page)}, world {_world_dc(twin, 2)}, PFDDR {_pfddr_dc(agents, 2)}"
    )
    actions = page.get_by_role("button", name=re.compile(r"^(Recall|Release|Service) R\d"))
    assert actions.count() == 0, "a viewer has the operator's buttons"
    page.context.close()
