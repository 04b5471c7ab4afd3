"""The dashboard in a real browser: Playwright drives Debian's chromium against `swarm-twin up`.

One twin for the whole module (it takes a while to start on a loaded machine), listening on a
loopback zenoh endpoint that the test also joins as a client, so that what the browser's
operator does is checked on the bus, where the world publishes its ground truth. The dashboard
binds 0.0.0.0 with an operator token, which is what turns the token gate on; the browser still
connects over loopback. Screenshots go to ``tmp_path``, or into ``docs/`` when
``SWARM_TWIN_SCREENSHOTS=docs`` (how the README's pictures are made).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from twin.protocol.transport import free_port, free_tcp_endpoint, zenoh_config
from twin.protocol.wire import AgentState, Keys, WorldState, decode

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
TOKEN = "browser-test-token"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
    # viser draws with WebGL: without a GPU, chromium's software rasteriser has to be allowed
    "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
]  # fmt: skip
VIEWPORT = {"width": 1600, "height": 1000}
COEFFS_OF = {"sensor": ("sensor",), "motor": ("motor_left", "motor_right"),
             "excavation": ("excavation",)}  # fmt: skip

# one worker runs the whole module: its tests share one twin and one browser (module fixtures)
pytestmark = [pytest.mark.browser, pytest.mark.timeout(900), pytest.mark.xdist_group("browser")]

if not os.path.exists(CHROMIUM):
    if os.environ.get("SWARM_TWIN_REQUIRE_BROWSER") == "1":
        raise RuntimeError(f"{CHROMIUM} is missing but SWARM_TWIN_REQUIRE_BROWSER=1")
    pytest.skip(f"{CHROMIUM} is not installed", allow_module_level=True)

from playwright.sync_api import Page, expect, sync_playwright  # noqa: E402

expect.set_options(timeout=30_000)  # a loaded 2-core CI machine renders slowly


def _agent_pids(parent: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid,ppid,pgid,args"], capture_output=True, text=True)
    pids = []
    for line in out.stdout.splitlines()[1:]:
        pid, ppid, pgid, args = line.split(None, 3)
        if "robot_agent" in args and (int(ppid) == parent or int(pgid) == parent):
            pids.append(int(pid))
    return pids


class Twin:
    """A real `swarm-twin up` subprocess and a zenoh client on its router."""

    def __init__(self):
        self.port = free_port()
        self.endpoint = free_tcp_endpoint()
        # ideal: no wear of its own, so the one fault is the one the operator injects
        cmd = [sys.executable, "-m", "twin.launch", "up", "--robots", "5", "--speed", "4",
               "--scenario", "ideal", "--demo", "--maintenance", "operator",
               "--host", "0.0.0.0", "--token", TOKEN,
               "--port", str(self.port), "--listen", self.endpoint]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            start_new_session=True,
        )
        self.lines: list[str] = []
        deadline = time.monotonic() + 90.0
        url = None
        while url is None and time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            m = re.search(r"dashboard: http://[^:]+:(\d+)", line)
            url = m and m.group(1)
        assert url == str(self.port), f"no dashboard URL printed: {self.lines}"
        self.url = f"http://127.0.0.1:{self.port}"
        threading.Thread(target=self._drain, daemon=True).start()
        self.session = zenoh.open(zenoh_config(mode="client", connect=[self.endpoint]))
        self.lock = threading.Lock()
        self.states: list[WorldState] = []
        self.agent1: AgentState | None = None  # robot 1's own view, for failure messages
        self.subs = [
            self.session.declare_subscriber(Keys("default").world_state, self._on_state),
            self.session.declare_subscriber(Keys("default").state(1), self._on_agent),
        ]

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    def _on_state(self, sample: zenoh.Sample) -> None:
        msg = decode(WorldState, sample.payload.to_bytes())
        with self.lock:
            self.states.append(msg)
            del self.states[:-2000]  # keep the newest: ~100 s at 2x

    def _on_agent(self, sample: zenoh.Sample) -> None:
        self.agent1 = decode(AgentState, sample.payload.to_bytes())

    def latest(self) -> WorldState | None:
        with self.lock:
            return self.states[-1] if self.states else None

    def since(self, tick: int) -> list[WorldState]:
        with self.lock:
            return [s for s in self.states if s.tick > tick]

    def wait(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.1)
        return False

    def stop(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)  # what Ctrl-C does
            try:
                self.proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture(scope="module")
def twin():
    t = Twin()
    try:
        yield t
    finally:
        t.stop()
        deadline = time.monotonic() + 10.0
        while _agent_pids(t.proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _agent_pids(t.proc.pid)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert not left, f"agent processes left behind: {left}"


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    if os.environ.get("SWARM_TWIN_SCREENSHOTS") == "docs":
        return ROOT / "docs"
    return tmp_path_factory.mktemp("screenshots")


def page_url(url: str) -> str:
    """The dashboard at a quarter of the pixels (viser's ``?fixedDpr=0.5``): a software-rendered
    scene costs the machine a core at full size, and the tests read the page, not its pixels.
    The README's pictures (``SWARM_TWIN_SCREENSHOTS=docs``) are drawn at full size."""
    return url if os.environ.get("SWARM_TWIN_SCREENSHOTS") == "docs" else f"{url}/?fixedDpr=0.5"


def _open(browser, url: str) -> Page:
    page = browser.new_context(viewport=VIEWPORT).new_page()
    page.set_default_timeout(60_000)  # a loaded 2-core CI machine renders slowly
    page.goto(page_url(url))
    expect(page.get_by_text("Connected")).to_be_visible(timeout=60_000)
    return page


def _screenshot(page: Page, path: Path) -> None:
    """A screenshot without viser's toasts (e.g. 'software WebGL rendering', which only a
    machine without a GPU shows)."""
    style = page.add_style_tag(content=".mantine-Notifications-root { display: none; }")
    page.wait_for_timeout(300)
    page.screenshot(path=str(path))
    style.evaluate("e => e.remove()")


def _field(page: Page, label: str):
    """The input of a viser GUI field by its label (viser's <label for> misses the input's id)."""
    row = page.locator(".mantine-Flex-root").filter(has=page.get_by_text(label, exact=True))
    return row.locator("input").first


def _remaining(page: Page) -> int:
    text = page.get_by_text(re.compile(r"remaining \d+ of \d+")).first.inner_text()
    return int(re.search(r"remaining (\d+) of", text).group(1))


def test_viewer_without_the_token_watches_but_cannot_act(twin, browser, shots):
    page = _open(browser, twin.url)
    expect(page.get_by_text("Unlock operator controls")).to_be_visible(timeout=30_000)
    # the robot table fills with one row per robot
    for r in range(1, 6):
        expect(page.get_by_role("cell", name=str(r), exact=True).first).to_be_visible(
            timeout=60_000
        )
    expect(page.get_by_text(re.compile(r"t = \d+\.\d s"))).to_be_visible()
    for name in ("Pause", "Resume", "Reset run", "Set speed", "Service all waiting"):
        assert page.get_by_role("button", name=name).count() == 0, f"a viewer sees {name!r}"
    assert page.get_by_role("button", name=re.compile(r"^(Recall|Service) robot")).count() == 0
    _field(page, "operator token").fill("not-the-token")
    page.get_by_role("button", name="Unlock operator controls").click(no_wait_after=True)
    expect(page.get_by_text("wrong token")).to_be_visible(timeout=10_000)
    assert page.get_by_role("button", name="Pause").count() == 0
    _screenshot(page, shots / "dashboard-viewer.png")
    page.context.close()


def test_overview_with_the_charts(twin, browser, shots):
    """A viewer's page, tall enough for the table and the live charts (the README's picture);
    before the operator test, which ends in a reset."""
    page = browser.new_context(viewport={"width": 1700, "height": 1500}).new_page()
    page.set_default_timeout(60_000)
    page.goto(page_url(twin.url))
    expect(page.get_by_text(re.compile(r"remaining \d+ of \d+"))).to_be_visible(timeout=60_000)
    expect(page.get_by_text("battery per robot")).to_be_visible()  # (the charts open by default)
    assert twin.wait(lambda: _remaining(page) < 99, 420.0), "no blocks dug for the picture"
    page.wait_for_timeout(3_000)  # (charts redraw once a second)
    _screenshot(page, shots / "dashboard.png")
    page.context.close()


def _status(page: Page) -> tuple[int, int, int]:
    """The status line's ``blocks B · remaining R of M``: (B, R, M)."""
    text = page.get_by_text(re.compile(r"blocks \d+ · remaining \d+ of \d+")).first.inner_text()
    m = re.search(r"blocks (\d+) · remaining (\d+) of (\d+)", text)
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


def _choose(page: Page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    _field(page, label).click(no_wait_after=True)
    page.get_by_role("option", name=option, exact=True).click(no_wait_after=True)
    expect(_field(page, label)).to_have_value(option)


def _recall(page: Page, robot: int) -> None:
    """Recall ``robot`` home with the operator panel's recall button."""
    _choose(page, "robot", str(robot))
    page.get_by_role("button", name=f"Recall robot {robot}", exact=True).click(no_wait_after=True)
    expect(page.get_by_text(f"robot {robot} recalled").first).to_be_visible(timeout=15_000)
    expect(page.get_by_role("button", name=f"Release robot {robot}")).to_be_visible(timeout=15_000)


def test_operator_services_a_degraded_robot_and_the_world_resets_its_dc(twin, browser, shots):
    """Robot 1 is put in the operator's queue on purpose, not by waiting for it to reach the
    soil face through the swarm's traffic: the operator recalls robots 5 and 1 to their slots
    (1.6 m apart, within PFDDR's 2 m handshake distance) and raises robot 1's sensor dc to 1,
    which shrinks its range to 0.77 m. Robot 5 no longer hears robot 1, so once both are
    parked robot 1's handshake fails at every peer tick, it flags its sensor and waits in the
    zone for the operator, however busy the rest of the swarm is."""
    page = _open(browser, twin.url)
    _field(page, "operator token").fill(TOKEN)
    page.get_by_role("button", name="Unlock operator controls").click(no_wait_after=True)
    expect(page.get_by_role("button", name="Pause")).to_be_visible(timeout=15_000)
    expect(page.get_by_role("button", name="Recall robot 1")).to_be_visible()

    # the page's totals are the world's ground truth, however many blocks are dug so far
    def page_shows_the_truth() -> bool:
        s, (blocks, left, total) = twin.latest(), _status(page)
        return s is not None and blocks == s.metrics["blocks_excavated"] and left + blocks == total

    assert twin.wait(page_shows_the_truth, 60.0), (
        f"page {_status(page)}, world {twin.latest() and twin.latest().metrics}"
    )

    # the recall buttons order robots 5 and 1 home; their labels then offer to release them
    _recall(page, 5)
    _recall(page, 1)

    # demo mode: raise robot 1's sensor dc through the page, to 1 (the most the control allows)
    raise_dc = page.get_by_role("button", name="Raise dc (demo)")
    expect(raise_dc).to_be_visible(timeout=10_000)
    _choose(page, "subsystem", "sensor")
    _field(page, "dc +").fill("1")
    expect(_field(page, "dc +")).to_have_value("1")
    raise_dc.click(no_wait_after=True)
    expect(page.get_by_text("robot 1 sensor dc now 1.00").first).to_be_visible(timeout=15_000)
    assert twin.wait(
        lambda: (s := twin.latest()) is not None and s.robots[0]["dc"]["sensor"] == 1.0, 10.0
    ), "the world did not raise robot 1's sensor dc to 1"
    raised_t, raised_wall = twin.latest().t, time.monotonic()

    # PFDDR flags it, and the robot waits at its slot in the operator's queue. The world counts a
    # flagged robot standing anywhere in the zone as waiting (twin.world.world), as it is for a
    # moment when it stops in the aisle on its way to its slot (on a slow machine for long
    # enough that the page shows it); the robot's own state says it has parked to wait.
    def parked_waiting() -> bool:
        s, a = twin.latest(), twin.agent1
        return (
            s is not None
            and s.robots[0]["waiting_operator"]
            and a is not None
            and a.state == "wait_operator"
        )

    waits = twin.wait(parked_waiting, 300.0)
    s = twin.latest()
    assert waits, f"robot 1 never waited: {s.robots[0]}, robot 5 {s.robots[4]}, agent {twin.agent1}"
    assert s.robots[0]["in_zone"]
    print(
        f"robot 1 waits for the operator {s.t - raised_t:.1f} s (simulated) after the dc "
        f"raise, {time.monotonic() - raised_wall:.1f} s of wall clock"
    )
    expect(page.get_by_text("robot 1 waits: flagged sensor")).to_be_visible()
    service = page.get_by_role("button", name=re.compile(r"^Service robot 1 \(sensor\)"))
    expect(service).to_be_visible(timeout=10_000)
    _screenshot(page, shots / "dashboard-operator.png")
    before = twin.latest().tick
    service.click(no_wait_after=True)

    # on the bus: the world services what robot 1 flagged (5 s each), then that dc is 0
    serviced: set[str] = set()

    def dc_back_to_zero() -> bool:
        states = twin.since(before)
        busy = [i for i, s in enumerate(states) if s.robots[0]["maintenance"]]
        if not busy:
            return False
        serviced.update(x for i in busy for x in states[i].robots[0]["maintenance"])
        coeffs = [c for x in serviced for c in COEFFS_OF[x]]
        after = [s for s in states[busy[-1] + 1 :] if not s.robots[0]["maintenance"]]
        return any(all(s.robots[0]["dc"][c] == 0.0 for c in coeffs) for s in after)

    assert twin.wait(dc_back_to_zero, 90.0), f"robot 1's dc not reset: {twin.latest().robots[0]}"
    assert "sensor" in serviced, serviced
    done = page.get_by_role("listitem").filter(has_text=re.compile(r"R1 maintenance_done"))
    expect(done.first).to_be_visible()  # the event log

    # the release button lets robot 1 go; its label then offers to recall it again
    page.get_by_role("button", name="Release robot 1").click(no_wait_after=True)
    expect(page.get_by_text("robot 1 released").first).to_be_visible(timeout=15_000)
    expect(page.get_by_role("button", name="Recall robot 1", exact=True)).to_be_visible()

    # reset with a seed: the world starts again at t = 0 (on the bus) with that seed (on the page)
    assert twin.wait(lambda: twin.latest() is not None and twin.latest().t > 5.0, 60.0)
    t_before = twin.latest().t
    _field(page, "seed").fill("3")
    page.get_by_role("button", name="Reset run").click(no_wait_after=True)
    assert twin.wait(lambda: twin.latest().t < t_before, 30.0), "the world did not reset"
    expect(page.get_by_text(re.compile(r"ideal · seed 3 ·"))).to_be_visible()
    _choose(page, "robot", "5")
    expect(page.get_by_role("button", name="Recall robot 5", exact=True)).to_be_visible()  # cleared
    # and the new world's swarm digs again (it once froze at the zone's mouth after a reset)
    assert twin.wait(lambda: twin.latest().metrics["blocks_excavated"] >= 1, 420.0), (
        f"no digging after the reset: {twin.latest().metrics}"
    )
    page.context.close()


def test_a_frozen_agent_shows_as_lost_and_comes_back(twin, browser):
    """Issue 17: SIGSTOP one agent: its row says it is lost (the issue asks within 3 s; the
    time measured is printed, the assertion allows a loaded machine 15 s); SIGCONT: it returns."""
    page = _open(browser, twin.url)
    expect(page.get_by_role("cell", name="2", exact=True).first).to_be_visible(timeout=60_000)
    pid = next(
        p
        for p in _agent_pids(twin.proc.pid)
        if "\x00--id\x002\x00" in Path(f"/proc/{p}/cmdline").read_text()
    )
    lost = page.get_by_role("cell", name=re.compile(r"^\*?\*?agent lost|^agent lost"))
    os.kill(pid, signal.SIGSTOP)
    frozen = time.monotonic()
    try:
        expect(lost.first).to_be_visible(timeout=15_000)
        shown = time.monotonic() - frozen
    finally:
        os.kill(pid, signal.SIGCONT)
    expect(lost).to_have_count(0, timeout=30_000)  # back: its row shows its state again
    print(f"\nfrozen agent shown lost {shown:.1f} s after SIGSTOP (lease 1 s); back after SIGCONT")
    page.context.close()
