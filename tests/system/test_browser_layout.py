"""The dashboard at a laptop's 1280 × 800 (issue 17): nothing clipped, the charts open.

Measured in the page's DOM, at one page load: no element of the control panel reaches past the
panel's scroll area (or makes it scroll sideways), every table fits its box, the robot table
shows every column header, the 3-D scene is not under the panel, and the charts folder is open
with compact legends (the charts share one, an entry per robot; only the swarm chart keeps its own
two labels). The same `swarm-twin up` as tests/system/test_browser.py (its ``Twin``, one per
module). Screenshot: ``docs/dashboard-1280x800.png`` with ``SWARM_TWIN_SCREENSHOTS=docs``.
"""

from __future__ import annotations

import re
import time

import pytest

from tests.system import test_browser as tb

pytestmark = [pytest.mark.browser, pytest.mark.timeout(900), pytest.mark.xdist_group("browser")]

from playwright.sync_api import expect  # noqa: E402  (after test_browser's skip)

# the module fixtures of test_browser.py, one twin and one browser for this module
twin, browser, shots = tb.twin, tb.browser, tb.shots
VIEWPORT = {"width": 1280, "height": 800}
HEADERS = ["R", "state", "batt", "load", "hops", "flags", "true dc", "PFDDR dc"]
CHARTS = 5  # blocks and power, battery, and the three subsystems' dc

#: the page's layout, measured: the panel, its scroll area, what sticks out of it, the tables
MEASURE = """() => {
  const box = (e) => {
    const r = e.getBoundingClientRect();
    return {left: r.left, right: r.right, top: r.top, bottom: r.bottom, width: r.width};
  };
  const panel = document.querySelector('[data-testid="floating-panel"]');
  const area = panel.querySelector('.mantine-ScrollArea-viewport');
  const a = box(area);
  const shown = (sel) => [...area.querySelectorAll(sel)].filter((e) => box(e).width > 0);
  const outside = shown('*').filter((e) => box(e).left < a.left - 1 || box(e).right > a.right + 1)
    .map((e) => `${e.tagName}.${e.className} ${box(e).left}-${box(e).right}`);
  const tables = shown('table');
  const robots = tables.find((t) => t.querySelector('th')?.innerText.trim() === 'R');
  const headers = robots ? [...robots.querySelectorAll('th')] : [];
  return {
    window: window.innerWidth, panel: box(panel), area: a, outside: outside,
    canvas: box(document.querySelector('canvas')), scroll: [area.scrollWidth, area.clientWidth],
    tables: tables.map((t) => [t.innerText.slice(0, 9), box(t).width, t.parentElement.clientWidth]),
    headers: headers.map((th) => [th.innerText.trim(), box(th)]),
    charts: shown('.uplot').length,
    chart_legend: shown('.chart-legend .robot').map((e) => e.innerText.trim()),
    legend_entries: shown('.u-legend .u-series').length,
  };
}"""


def test_at_1280_by_800_nothing_is_clipped_and_the_charts_are_open(twin, browser, shots):
    started = time.monotonic()
    page = browser.new_context(viewport=VIEWPORT).new_page()
    page.set_default_timeout(60_000)  # a loaded 2-core CI machine renders slowly
    page.goto(tb.page_url(twin.url))
    expect(page.get_by_text(re.compile(r"remaining \d+ of \d+"))).to_be_visible(timeout=60_000)
    loaded = time.monotonic() - started
    for r in range(1, 6):
        expect(page.get_by_role("cell", name=str(r), exact=True).first).to_be_visible()
    expect(page.get_by_text("battery per robot")).to_be_visible()  # the charts folder: open
    # something drawn in the charts for the picture (the twin runs at 4x: seconds)
    assert twin.wait(lambda: (s := twin.latest()) is not None and s.t > 30.0, 60.0)
    page.wait_for_timeout(1_500)  # (the charts redraw once a second)
    # the robot table at the panel's top, the charts below it: the picture, and every header
    # measured where it is in view
    page.get_by_text("Robots", exact=True).evaluate("e => e.scrollIntoView({block: 'start'})")
    page.wait_for_timeout(300)
    m = page.evaluate(MEASURE)
    area, panel = m["area"], m["panel"]

    assert 0 <= panel["left"] and panel["right"] <= m["window"], f"panel off the window: {m}"
    assert m["canvas"]["right"] <= panel["left"] + 1, f"the scene is under the panel: {m}"
    assert m["scroll"][0] <= m["scroll"][1], f"the panel scrolls sideways: {m['scroll']}"
    assert not m["outside"], f"cut off at the panel's edges: {m['outside'][:10]}"
    for text, width, room in m["tables"]:
        assert width <= room + 1, f"table {text!r} is {width:.0f} px wide in {room} px"
    assert [h for h, _ in m["headers"]] == HEADERS, m["headers"]
    for name, b in m["headers"]:
        inside = area["left"] <= b["left"] and b["right"] <= area["right"]
        assert inside and area["top"] <= b["top"] and b["bottom"] <= area["bottom"], (name, b, area)
    assert m["charts"] == CHARTS, f"{m['charts']} charts drawn: the charts folder is not open"
    assert m["legend_entries"] <= 2, f"{m['legend_entries']} legend entries: not compact"
    assert m["chart_legend"] == [f"R{r}" for r in range(1, 6)], m["chart_legend"]
    tb._screenshot(page, shots / "dashboard-1280x800.png")
    print(f"\n1280 × 800: panel {panel['width']:.0f} px, {len(m['tables'])} tables fit; page "
          f"loaded in {loaded:.1f} s, {time.monotonic() - started:.1f} s in all")  # fmt: skip
    page.context.close()
