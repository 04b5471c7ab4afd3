"""The layout's text (issue 17): the robot table's cells wrap in a narrow panel, its short headers
have a key, and the charts share one legend with an entry per robot. How the page lays them out
at 1280 × 800 is tests/system/test_browser_layout.py's."""

from __future__ import annotations

import re

from dashboard.bus import Snapshot
from dashboard.layout import DC_SEP, ROBOT_KEY
from dashboard.panels import robot_table
from dashboard.plots import chart_legend_html, robot_colours
from dashboard.scene import STATE_COLOURS
from twin.protocol.wire import AgentState, WorldState

LONGEST_STATE = max(len(s) for s in STATE_COLOURS)


def _worst_case_snapshot() -> Snapshot:
    """A robot with every flag raised, waiting for the operator, PFDDR on: the widest row."""
    agent = AgentState(tick=0, t=0.0, robot=1, state="wait_operator", x=0.0, y=0.0,
                       heading_rad=0.0, localised=True, hops=12, battery=1.0, payload=0.25,
                       flags=["sensor", "motor", "excavation"], pfddr=True,
                       medians={"sensor": 1.0, "motor_fl": 5.0, "excavation": 9.0},
                       thresholds={"sensor": 0.0, "motor_fl": 4.0, "excavation": 8.0},
                       fill={})  # fmt: skip
    dc = {"sensor": 1.0, "motor_left": 0.35, "motor_right": 0.5, "excavation": 0.25}
    row = {"id": 1, "alive": True, "responsive": True, "battery": 1.0, "dc": dc}
    world = WorldState(tick=0, t=0.0, robots=[row], soil_face_x=[], soil_face_mass=[], metrics={})
    return Snapshot(world=world, agents={1: agent}, run=None, events=[], replies={}, version=1)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_the_robot_tables_headers_are_short_and_the_key_names_each_abbreviation():
    header = _cells(robot_table(_worst_case_snapshot(), 1).splitlines()[0])
    assert header == ["R", "state", "batt", "load", "hops", "flags", "true dc", "PFDDR dc"]
    for short in ("batt:", "load:", "hops:", "dc:"):
        assert short in ROBOT_KEY


def test_no_cell_of_the_widest_row_is_longer_unbroken_than_a_state_name():
    """A narrow column wraps at a space or a ``<wbr>``: no run of text without one is longer
    than the longest controller state's name, so the table's narrowest is bounded."""
    row = robot_table(_worst_case_snapshot(), 1).splitlines()[2]
    cells = _cells(row)
    assert cells[1] == "wait_operator" and cells[5] == "sensor, motor, excavation"
    assert cells[6] == DC_SEP.join(("1.00", "0.50", "0.25")), cells[6]
    for cell in cells:
        runs = re.split(r"\s+|<wbr>", cell.replace("**", ""))
        assert max(len(r) for r in runs) <= LONGEST_STATE, (cell, runs)


def test_the_charts_share_one_legend_with_an_entry_per_robot():
    html = chart_legend_html(robot_colours(12))
    entries = re.findall(r'<span class="robot"[^>]*>.*?</svg>(R\d+)</span>', html)
    assert entries == [f"R{r}" for r in range(1, 13)]
    assert robot_colours(12)[10] == robot_colours(12)[0]  # (the palette cycles past ten)
    for line in ("true dc", "PFDDR", "threshold"):
        assert line in html
