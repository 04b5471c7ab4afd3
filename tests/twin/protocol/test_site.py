"""The site map (twin.protocol.site): every robot's home slot, asked once or every step."""

from __future__ import annotations

from twin.protocol import site


def test_home_slots_are_each_robots_own_and_asked_again_give_the_same():
    for n in (1, 5, 10, 50):
        lay = site.layout(n, 1.6, 15.0)
        slots = [lay.home_slot(j) for j in range(1, n + 1)]
        assert len(set(slots)) == n
        assert tuple(slots) == site._slots(n, n)
        assert slots == [lay.home_slot(j) for j in range(1, n + 1)]


def test_the_paper_sites_slots_and_a_sixth_robots_second_column():
    lay = site.layout(5)
    assert [lay.home_slot(j) for j in range(1, 6)] == [(-0.4, (k - 2) * 0.4) for k in range(5)]
    assert lay.home_slot(6) == (-0.8, -0.8)


def test_a_large_swarms_column_has_robot_1_nearest_the_mouth():
    lay = site.layout(50, 1.6, 15.0)
    ys = [lay.home_slot(j)[1] for j in range(1, 51)]
    assert abs(ys[0]) == min(abs(y) for y in ys)
    assert sorted(ys) == [(j - 24.5) * 0.4 for j in range(50)]
