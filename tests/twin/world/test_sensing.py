"""Ray casting and range-and-bearing, against hand-computed cases and the generic reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.protocol import params as P
from twin.world.sensing import (
    FAR_BOX,
    N_RAYS,
    Sensors,
    ray_boxes,
    ray_circles,
    segments_to_boxes,
    tool_contact,
)

R = P.ROBOT_RADIUS


def one(f, origin, direction, *args):
    (ox, oy), (ux, uy) = origin, direction
    n = math.hypot(ux, uy)
    return float(f([ox], [oy], [ux / n], [uy / n], *args)[0])


def angle_diff(a, b):
    return (a - b + math.pi) % (2 * math.pi) - math.pi


# --- reference ray functions -------------------------------------------------------------------


def test_ray_box_straight_ahead_and_behind():
    box = [[2.0, -1.0, 3.0, 1.0]]
    assert one(ray_boxes, (0, 0), (1, 0), box) == pytest.approx(2.0)
    assert one(ray_boxes, (0, 0), (-1, 0), box) == math.inf
    assert one(ray_boxes, (0, 5), (1, 0), box) == math.inf  # passes above it


def test_ray_box_oblique_and_inside():
    box = [[2.0, -1.0, 3.0, 1.0]]
    # 45 degrees up from (0, -1.5): meets the bottom face y=-1 at x=0.5? no: x=0.5 < 2, so it
    # enters through the left face x=2 at y=0.5, after 2*sqrt(2).
    assert one(ray_boxes, (0, -1.5), (1, 1), box) == pytest.approx(2 * math.sqrt(2))
    assert one(ray_boxes, (2.5, 0), (1, 0), box) == 0.0  # origin inside


def test_ray_wall_segments_as_zero_thickness_boxes():
    walls = segments_to_boxes([((1.5, -1.0), (1.5, 1.0)), ((-5.0, 1.0), (5.0, 1.0))])
    assert one(ray_boxes, (0, 0), (1, 0), walls) == pytest.approx(1.5)
    assert one(ray_boxes, (0, 0), (0, 1), walls) == pytest.approx(1.0)
    assert one(ray_boxes, (0, 0), (1, 1), walls) == pytest.approx(math.sqrt(2))
    assert one(ray_boxes, (0, 0), (-1, 0), walls) == math.inf
    assert one(ray_boxes, (0, 0.5), (-1, 0), walls) == math.inf  # parallel to the top wall


def test_segments_to_boxes_rejects_diagonal_walls():
    with pytest.raises(ValueError, match="not axis-aligned"):
        segments_to_boxes([((0, 0), (1, 1))])


def test_ray_circles_cases():
    assert one(ray_circles, (0, 0), (1, 0), [3.0], [0.0], 1.0) == pytest.approx(2.0)
    assert one(ray_circles, (0, 0), (1, 0), [3.0], [0.5], 1.0) == pytest.approx(3 - math.sqrt(0.75))
    assert one(ray_circles, (0, 0), (1, 0), [-3.0], [0.0], 1.0) == math.inf  # behind
    assert one(ray_circles, (0, 0), (1, 0), [3.0], [2.0], 1.0) == math.inf  # passes by
    assert one(ray_circles, (0, 0), (1, 0), [0.5], [0.0], 1.0) == 0.0  # origin inside
    # nearest of two
    assert one(ray_circles, (0, 0), (0, 1), [0.0, 0.0], [5.0, 2.0], [1.0, 0.5]) == pytest.approx(
        1.5
    )


# --- the fast sensor model ----------------------------------------------------------------------


def reference_proximity(xs, ys, th, boxes):
    out = []
    for i in range(len(xs)):
        row = []
        for a in P.PROXIMITY_ANGLES:
            ux, uy = math.cos(th[i] + a), math.sin(th[i] + a)
            ox, oy = xs[i] + R * ux, ys[i] + R * uy
            others = [j for j in range(len(xs)) if j != i]
            d = min(
                one(ray_boxes, (ox, oy), (ux, uy), boxes),
                one(
                    ray_circles,
                    (ox, oy),
                    (ux, uy),
                    [xs[j] for j in others],
                    [ys[j] for j in others],
                    R,
                )
                if others
                else math.inf,
            )
            row.append(min(d, P.PROXIMITY_RANGE))
        out.append(row)
    return out


def test_proximity_reads_a_wall_ahead_and_beside():
    walls = segments_to_boxes([((1.0, -5.0), (1.0, 5.0)), ((-5.0, 0.4), (5.0, 0.4))])
    s = Sensors(1, walls)
    prox = s.proximity([0.0], [0.0], np.array([0.0]))
    assert len(prox) == 1 and len(prox[0]) == N_RAYS
    ahead = P.PROXIMITY_ANGLES.index(0.0)
    assert prox[0][ahead] == pytest.approx(1.0 - R)
    assert prox[0][-1] == pytest.approx(0.4 - R)  # +90 deg: the wall at y = 0.4
    assert prox[0][0] == P.PROXIMITY_RANGE  # -90 deg: nothing within range
    # +30 deg: the y = 0.4 wall is met at (0.4 / tan 30, 0.4), before the x = 1 wall
    assert prox[0][ahead + 1] == pytest.approx(0.4 / math.sin(math.radians(30)) - R)


def test_proximity_sees_other_robots_not_itself():
    s = Sensors(2, np.array([FAR_BOX]))
    prox = s.proximity([0.0, 0.6], [0.0, 0.0], np.array([0.0, math.pi]))
    ahead = P.PROXIMITY_ANGLES.index(0.0)
    assert prox[0][ahead] == pytest.approx(0.6 - 2 * R)
    assert prox[1][ahead] == pytest.approx(0.6 - 2 * R)
    assert prox[0][0] == P.PROXIMITY_RANGE and prox[0][-1] == P.PROXIMITY_RANGE


def test_proximity_matches_reference_on_random_scenes():
    rng = np.random.default_rng(7)
    boxes = np.array(
        [
            *segments_to_boxes([((0, -0.4), (6, -0.4)), ((0, 0.4), (6, 0.4)), ((0, -1), (0, 1))]),
            [1.5, -0.4, 6.0, -0.2],
            [1.9, -0.2, 6.0, 0.0],
            [1.7, 0.0, 6.0, 0.2],
            FAR_BOX,
        ]
    )
    s = Sensors(5, boxes)
    for _ in range(50):
        xs, ys = [], []
        while len(xs) < 5:  # non-overlapping robots in free space
            x, y = rng.uniform(0.2, 1.6), rng.uniform(-0.28, 0.28)
            if all(math.hypot(x - a, y - b) > 2 * R for a, b in zip(xs, ys, strict=True)):
                xs.append(x)
                ys.append(y)
        th = rng.uniform(-math.pi, math.pi, 5)
        got = s.proximity(xs, ys, th)
        want = reference_proximity(xs, ys, th, boxes)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_proximity_matches_reference_when_robots_are_far_apart():
    # no two bodies within a ray's reach: the fast path skips the circles entirely
    rng = np.random.default_rng(8)
    walls = segments_to_boxes([((0, -0.4), (20, -0.4)), ((0, 0.4), (20, 0.4))])
    s = Sensors(4, walls)
    for _ in range(20):
        xs = [1.0 + 1.5 * k + rng.uniform(0, 0.2) for k in range(4)]
        ys = rng.uniform(-0.28, 0.28, 4).tolist()
        th = rng.uniform(-math.pi, math.pi, 4)
        got = s.proximity(xs, ys, th)
        np.testing.assert_allclose(got, reference_proximity(xs, ys, th, walls), atol=1e-9)


def test_tool_contact_picks_the_nearest_face_block_ahead():
    # rows of 0.2 m: row 0 y in [-0.2, 0], face at x = 1.5; row 1 y in [0, 0.2], face at 1.7
    faces = [(0, 0, 1.5, -0.2, 0.0), (1, 1, 1.7, 0.0, 0.2)]
    front = 1.5 - 0.01  # the front point 1 cm short of row 0's face
    assert tool_contact(front - R, -0.1, 1.0, 0.0, faces) == (0, 0)
    assert tool_contact(front - R, -0.1, -1.0, 0.0, faces) == (-1, -1)  # facing away
    assert tool_contact(1.0, -0.1, 1.0, 0.0, faces) == (-1, -1)  # out of reach
    # on row 1's centre line, level with row 0's face: row 0's corner is 0.1 m off, row 1's face
    # 0.2 - R - 0.01 ahead: the nearer one wins
    assert tool_contact(1.5 + 0.06 - R, 0.1, 1.0, 0.0, faces) == (0, 0)
    assert tool_contact(1.7 - 0.01 - R, 0.1, 1.0, 0.0, faces) == (1, 1)


def test_set_box_moves_a_soil_face():
    s = Sensors(1, np.array([[0.7, -1.0, 2.0, 1.0]]))
    ahead = P.PROXIMITY_ANGLES.index(0.0)
    assert s.proximity([0.0], [0.0], np.array([0.0]))[0][ahead] == pytest.approx(0.7 - R)
    s.set_box(0, (0.9, -1.0, 2.0, 1.0))
    assert s.proximity([0.0], [0.0], np.array([0.0]))[0][ahead] == pytest.approx(0.9 - R)
    s.set_box(0, FAR_BOX)
    assert s.proximity([0.0], [0.0], np.array([0.0]))[0][ahead] == P.PROXIMITY_RANGE


def test_range_and_bearing_respects_emitter_range_and_beacon():
    s = Sensors(3, np.array([FAR_BOX]))
    xs, ys, th = [1.0, 2.0, 4.0], [0.0, 0.0, 0.0], np.array([0.0, math.pi / 2, 0.0])
    z = np.zeros((2, 3, 4))
    # beacon 2.5 m; robot 1 emits 0.5 m, robot 2 emits 2.5 m, robot 3 is silent
    rb = s.range_and_bearing(xs, ys, th, [P.D_MAX, 0.5, 2.5, -1.0], z, [True, True, True])
    assert [e[0] for e in rb[0]] == [0, 2]
    assert [e[1] for e in rb[0]] == pytest.approx([1.0, 1.0])
    assert angle_diff(rb[0][0][2], math.pi) == pytest.approx(0.0)  # the beacon is behind
    assert rb[0][1][2] == pytest.approx(0.0)
    # robot 2 (heading +90 deg) hears the beacon at 2 m behind-left, not robot 1 (0.5 m range)
    assert [e[0] for e in rb[1]] == [0]
    assert rb[1][0][1] == pytest.approx(2.0)
    assert rb[1][0][2] == pytest.approx(math.pi / 2)
    # robot 3 is 4 m from the beacon and 2 m from robot 2: hears robot 2 only
    assert [e[0] for e in rb[2]] == [2]
    # a receiver that is not receiving (dead) hears nothing
    rb = s.range_and_bearing(xs, ys, th, [P.D_MAX, 2.5, 2.5, 2.5], z, [False, True, True])
    assert rb[0] == []
    assert [e[0] for e in rb[1]] == [0, 1, 3]  # sorted by emitter id, never itself


def test_range_and_bearing_noise_scales_range_and_shifts_bearing():
    s = Sensors(1, np.array([FAR_BOX]))
    z = np.zeros((2, 1, 2))
    z[0, 0, 0], z[1, 0, 0] = 1.0, -2.0
    rb = s.range_and_bearing([1.0], [0.0], np.array([0.0]), [P.D_MAX, 2.5], z, [True])
    ((emitter, rng_m, bearing),) = rb[0]
    assert emitter == 0
    assert rng_m == pytest.approx(1.0 * (1 + P.RB_RANGE_ERROR))
    assert angle_diff(bearing, math.pi - 2 * P.RB_BEARING_ERROR_RAD) == pytest.approx(0.0)
    assert -math.pi <= bearing <= math.pi


def test_range_and_bearing_orders_of_arithmetic_agree():
    """The squared-distance order (up to RB_SQUARED_MAX robots) and the other one differ in the
    last bit at most (tests/twin/world/test_kernels.py checks each bit for bit)."""
    from twin.world import kernels

    rng = np.random.default_rng(3)
    for n in (1, 3, 6, 9, 12):
        s = Sensors(n, np.array([FAR_BOX]))
        t = Sensors(n, np.array([FAR_BOX]))
        t._squared = not s._squared
        assert s._squared == (n <= kernels.RB_SQUARED_MAX)
        for _ in range(30):
            xs, ys = rng.uniform(-2, 2, n).tolist(), rng.uniform(-2, 2, n).tolist()
            th = rng.uniform(-math.pi, math.pi, n)
            emit = [P.D_MAX, *rng.uniform(-1.0, 2.5, n).tolist()]
            z = rng.standard_normal((2, n, n + 1))
            recv = (rng.random(n) < 0.8).tolist()
            a = s.range_and_bearing(xs, ys, th, emit, z, recv)
            b = t.range_and_bearing(xs, ys, th, emit, z, recv)
            assert [[e[0] for e in r] for r in a] == [[e[0] for e in r] for r in b]
            for ra, rb in zip(a, b, strict=True):
                for ea, eb in zip(ra, rb, strict=True):
                    assert ea[1] == pytest.approx(eb[1], abs=1e-12)
                    assert angle_diff(ea[2], eb[2]) == pytest.approx(0.0, abs=1e-12)
