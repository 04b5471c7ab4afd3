"""The event log panel (issue 17): filters by robot, kind and text; liveliness flaps folded."""

from __future__ import annotations

from dashboard.bus import EVENT_LOG_LEN
from dashboard.event_log import event_log, kind_choice, robot_choice, robot_options
from twin.protocol.wire import Event


def _ev(t: float, kind: str, robot: int = 0, detail: str = "") -> Event:
    return Event(tick=int(100 * t), t=t, kind=kind, robot=robot, detail=detail)


EVENTS = [
    _ev(1.0, "run_started", 0, "combined seed 0"),
    _ev(5.0, "fault_raised", 2, "motor"),
    *[
        _ev(6.0 + k, "agent_lost" if k % 2 == 0 else "agent_rejoined", 3, "liveliness")
        for k in range(62)
    ],  # 31 flaps, the 62 lines
    _ev(80.0, "block_excavated", 1, "row 0"),
    _ev(90.0, "fault_raised", 1, "excavation"),
]


def test_flaps_fold_into_one_line_and_the_faults_stay_in_view():
    lines = event_log(EVENTS, 15).splitlines()
    assert len(lines) == 5  # 2 faults, a block, 1 folded flap line, the start
    flap = [ln for ln in lines if "R3" in ln]
    assert len(flap) == 1 and "×31" in flap[0] and "agent_rejoined" in flap[0]
    assert sum("fault_raised" in ln for ln in lines) == 2
    assert lines[0].startswith("- `   90.0` R1 **fault_raised**")  # newest first


def test_filters_by_robot_kind_and_text():
    mine = event_log(EVENTS, 15, robot=1).splitlines()
    assert len(mine) == 2 and all("` R1 **" in ln for ln in mine)
    faults = event_log(EVENTS, 15, kind="fault_raised").splitlines()
    assert len(faults) == 2 and all("fault_raised" in ln for ln in faults)
    assert (
        "motor" in event_log(EVENTS, 15, text="MOTOR")
        and len(event_log(EVENTS, 15, text="motor").splitlines()) == 1
    )
    assert event_log(EVENTS, 15, robot=4) == "no events yet"


def test_the_dropdowns_name_what_they_filter_and_the_store_keeps_500():
    assert robot_options(3) == ("all", "R1", "R2", "R3")
    assert robot_choice("R3") == 3 and robot_choice("all") is None
    assert kind_choice("all") is None and kind_choice("agent_lost") == "agent_lost"
    assert EVENT_LOG_LEN >= 500
