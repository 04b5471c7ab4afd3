"""The zone's route planner (robot_agent.zone_route) on a large swarm's site: its grid asks
only the obstacles within reach of a cell, and must answer as the check over all of them."""

from __future__ import annotations

import numpy as np

from robot_agent import zone_route as Z
from twin.protocol import site


def _free(lay, x, y, obstacles) -> bool:
    """Clear of the walls and of every obstacle, each looked at: what the grid must answer."""
    if not Z._walls_free(lay, x, y):
        return False
    return all((x - ox) ** 2 + (y - oy) ** 2 >= clear * clear for ox, oy, clear in obstacles)


def test_the_grid_answers_every_cell_as_the_check_over_every_obstacle():
    lay = site.layout(50, 1.6, 15.0)
    rng = np.random.default_rng(3)
    slots = [lay.home_slot(j) for j in range(1, 51)]
    bodies = [
        (float(x), float(y), Z.BODY_CLEAR_M)
        for x, y in zip(
            rng.uniform(lay.zone_x_min, 3.0, 30),
            rng.uniform(-lay.zone_half_width, lay.zone_half_width, 30),
            strict=True,
        )
    ]
    obstacles = bodies + [(x, y, Z.PARKED_CLEAR_M) for x, y in slots]
    grid = Z.Grid(lay, obstacles)
    blocked = 0
    for i in range(grid.nx):
        for j in range(0, grid.ny, 3):
            x, y = grid.centre(i, j)
            free = _free(lay, x, y, obstacles)
            assert grid.is_free((i, j)) == free, (i, j)
            # and off the grid's centres, where the route's shortcuts look
            assert grid.point_free(x + 0.013, y - 0.007) == _free(
                lay, x + 0.013, y - 0.007, obstacles
            ), (i, j)
            blocked += not free and Z._walls_free(lay, x, y)
    assert blocked > 1000  # the obstacles were in the way of many cells, not none


def test_a_grid_without_obstacles_is_free_but_at_the_walls():
    lay = site.layout(5)
    grid = Z.Grid(lay, [])
    assert grid.is_free(grid.cell((-0.4, 0.0)))
    assert not grid.is_free(grid.cell((lay.zone_x_min, 0.0)))


def _region(grid: Z.Grid, start) -> set:
    """The start's whole 4-connected region of free cells (the search without its early end)."""
    seen = set(grid.starts(start))
    todo = list(seen)
    while todo:
        i, j = todo.pop()
        for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if n not in seen and 0 <= n[0] < grid.nx and 0 <= n[1] < grid.ny and grid.is_free(n):
                seen.add(n)
                todo.append(n)
    return seen


def test_reaches_says_what_the_whole_region_says_whether_it_stops_early_or_not():
    lay = site.layout(20, 1.6, 15.0)
    rng = np.random.default_rng(5)
    # a wall of bodies across the zone at x = -0.3 cuts its back off from the mouth
    bodies = [(-0.3, float(y), Z.BODY_CLEAR_M) for y in np.arange(-4.2, 4.3, 0.15)]
    grid, reference = Z.Grid(lay, bodies), Z.Grid(lay, bodies)
    seen = {True: 0, False: 0}
    for _ in range(60):
        start = (float(rng.uniform(lay.zone_x_min, 2.5)), float(rng.uniform(-0.7, 0.7)))
        goal = (float(rng.uniform(lay.zone_x_min, 2.5)), float(rng.uniform(-0.7, 0.7)))
        answer = grid.reaches(start, goal)
        assert answer == (reference.cell(goal) in _region(reference, start)), (start, goal)
        seen[answer] += 1
    assert seen[True] and seen[False]  # both answers were asked for
