"""The campaign figures: axes a reader can trust."""

from __future__ import annotations

from twin.experiments.figures import _vs_faulty


def _row(faulty: int, pfddr: bool, blocks: float) -> dict:
    return {
        "status": "ok",
        "scenario": "motor",
        "faulty": faulty,
        "pfddr": pfddr,
        "blocks_excavated": blocks,
    }


def test_one_count_of_faulty_robots_gets_a_whole_robot_axis():
    fig = _vs_faulty([_row(5, True, 1.0), _row(5, False, 1.0)], "blocks_excavated", "blocks", "t")
    lo, hi = fig.axes[0].get_xlim()
    assert (lo, hi) == (4.5, 5.5)  # not 4.92-5.08, the two markers' offsets
    ticks = [t for t in fig.axes[0].get_xticks() if lo <= t <= hi]
    assert ticks and all(t == int(t) for t in ticks)


def test_the_axis_spans_every_count_run():
    rows = [_row(k, pf, float(k)) for k in (1, 3, 5) for pf in (True, False)]
    assert _vs_faulty(rows, "blocks_excavated", "blocks", "t").axes[0].get_xlim() == (0.5, 5.5)
