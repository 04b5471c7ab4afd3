"""The scene's labels and links (issue 17, item 3): no label hides another, the beacon's or a
robot; a broken comm-chain link is drawn dashed."""

from __future__ import annotations

import random

import numpy as np
import pytest

from dashboard.chain import DASHES, LINK_BROKEN, LINK_OK, dashed
from dashboard.labels import LABEL_HEIGHT_M, _body, label_size, overlaps, place_labels
from twin.protocol import params as P
from twin.protocol.site import layout

BEACON = (-0.1, -0.08 - LABEL_HEIGHT_M, 0.1, -0.08)


def _clear(xy, texts, fixed=(BEACON,)) -> list:
    boxes = place_labels(xy, texts, fixed)
    assert overlaps([*fixed, *boxes]) == [], "two labels overlap"
    for i, box in enumerate(boxes):
        for j, (x, y) in enumerate(xy):
            assert not overlaps([box, _body(x, y)]), f"label {i + 1} covers robot {j + 1}"
    return boxes


@pytest.mark.parametrize("robots", [5, 10, 20])
def test_at_the_start_every_robot_in_its_slot_has_a_label_in_the_clear(robots):
    lay = layout(robots)
    xy = [lay.home_slot(r) for r in range(1, robots + 1)]
    _clear(xy, [f"R{r}" for r in range(1, robots + 1)])


def test_long_labels_of_waiting_flagged_robots_in_the_zone_stay_apart():
    lay = layout(5)
    xy = [lay.home_slot(r) for r in range(1, 6)]
    texts = [f"R{r} ⚑ motor,sensor (waiting)" if r % 2 else f"R{r}" for r in range(1, 6)]
    _clear(xy, texts)


def test_robots_in_a_line_in_the_corridor_and_at_the_face():
    """Robots nose to tail in a lane, half a body apart, and two side by side at the face."""
    xy = [(0.5 + 0.3 * k, 0.2) for k in range(4)] + [(2.0, -0.2), (2.0, 0.2)]
    _clear(xy, [f"R{r} ⚑ motor" for r in range(1, 7)])


def test_a_robot_alone_has_its_label_just_above_it_and_the_same_scene_the_same_labels():
    (box,) = place_labels([(3.0, 0.0)], ["R1"])
    w, h = label_size("R1")
    assert box == pytest.approx(
        (3.0 - w / 2, P.ROBOT_RADIUS + 0.02, 3.0 + w / 2, 0.0 + P.ROBOT_RADIUS + 0.02 + h)
    )
    rng = random.Random(3)
    xy = [(rng.uniform(0, 2), rng.uniform(-0.4, 0.4)) for _ in range(8)]
    texts = [f"R{r}" for r in range(1, 9)]
    assert place_labels(xy, texts) == place_labels(xy, texts)


def test_packed_tighter_than_their_labels_they_still_get_the_least_overlap():
    xy = [(0.0, 0.0)] * 4  # (no place is free: each still gets one, and the call ends)
    assert len(place_labels(xy, ["R1", "R2", "R3", "R4"])) == 4


def test_a_broken_link_is_dashed_and_a_good_one_solid():
    pts = np.zeros((2, 2, 3), dtype=np.float32)
    pts[:, 1, 0] = 1.4  # both links 1.4 m along x
    cols = np.array([[LINK_OK, LINK_OK], [LINK_BROKEN, LINK_BROKEN]], dtype=np.uint8)
    out, colours = dashed(pts, cols)
    assert out.shape == (2 * DASHES, 2, 3) and colours.shape == (2 * DASHES, 2, 3)
    length = np.linalg.norm(out[:, 1] - out[:, 0], axis=1)
    good, broken = length[:DASHES], length[DASHES:]
    assert good.sum() == pytest.approx(1.4) and np.all(good > 0)  # solid: end to end
    assert np.count_nonzero(broken) == (DASHES + 1) // 2  # dashes, with gaps between
    assert broken.sum() == pytest.approx(1.4 * ((DASHES + 1) // 2) / DASHES)
    assert np.all(colours[DASHES:] == np.asarray(LINK_BROKEN, dtype=np.uint8))
