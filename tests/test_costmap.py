"""The cost-to-go map's edges, on hand-built cases with exact binary coordinates: the line of
sight's strict clearance, the occupied test's strict inflation, points outside the window,
and the documented defaults.

(The maps themselves are checked against Dijkstra on the free cells in
``tests/test_navigation.py`` and against the numpy sweeps in ``tests/test_kernels.py``.)
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from fa_marl.envs.costmap import CostToGo, CostToGoBatch, line_of_sight, sight_line
from fa_marl.envs.geometry import ObstacleGeometry


def cloud(*points) -> ObstacleGeometry:
    circles = np.zeros((len(points), 3))
    circles[:, :2] = points
    return ObstacleGeometry(circles, np.zeros((0, 4)))


def test_the_line_of_sight_needs_strictly_more_than_the_inflation():
    """A point 0.25 m beside one of the line's samples: blocked at an inflation of 0.25 m
    (clearance equal, not greater), open at 0.2499."""
    goal = np.array([3.0, 0.0])
    sample = sight_line(goal, 5.0)[4]
    assert sample[1] == 0.0
    beside = cloud((sample[0], 0.25))
    assert not line_of_sight(goal, beside, 0.25, reach=5.0)
    assert line_of_sight(goal, beside, 0.2499, reach=5.0)


def test_a_cell_exactly_the_inflation_from_a_point_stays_free():
    """Cells 0.5 m wide, a point on a cell centre, inflation 0.5 m: the neighbouring
    centres, exactly 0.5 m away, are free (finite cost), in the single and batched maps."""
    point = np.array([0.25, 0.25])  # a centre of the grid [-2, 2]^2 at 0.5 m
    goal = np.array([1.75, 1.75])
    single = CostToGo(goal, cloud(point), 0.5, half_width=2.0, resolution=0.5)
    batch = CostToGoBatch(
        goal[None], point[None, None], np.ones((1, 1), bool), 0.5, half_width=2.0, resolution=0.5
    )
    neighbour = np.array([[0.75, 0.25], [0.25, 0.75], [-0.25, 0.25]])
    assert np.isinf(single(point[None]))[0] and np.isinf(batch(point[None, None]))[0, 0]
    assert np.isfinite(single(neighbour)).all()
    np.testing.assert_array_equal(batch(neighbour[None])[0], single(neighbour))


def test_a_point_outside_the_window_costs_inf_and_does_not_spoil_the_others():
    goal = np.array([1.0, 0.5])
    single = CostToGo(goal, cloud((5.0, 5.0)), 0.3, half_width=2.0, resolution=0.5)
    batch = CostToGoBatch(
        goal[None], np.array([[[5.0, 5.0]]]), np.ones((1, 1), bool), 0.3, 2.0, 0.5
    )
    points = np.array([[-3.0, 0.25], [0.25, 0.25], [0.25, 2.5]])
    for cost in (single(points), batch(points[None])[0]):
        assert np.isinf(cost[0]) and np.isinf(cost[2])
        assert cost[1] == pytest.approx(np.hypot(0.75, 0.25), abs=0.3)  # one cell's slack


def test_outside_the_window_the_way_down_is_the_nearest_border_cells():
    """Beyond a corner (below or above the grid's indices) a point takes the direction of
    the corner cell, in the single and batched maps."""
    goal = np.array([1.0, 1.5])
    wall = cloud(*[(0.0, y) for y in np.arange(-2.0, 1.01, 0.25)])
    single = CostToGo(goal, wall, 0.3, half_width=2.0, resolution=0.5)
    batch = CostToGoBatch(
        goal[None], wall.circles[None, :, :2], np.ones((1, len(wall.circles)), bool), 0.3, 2.0, 0.5
    )
    for outside, corner in (((-3.0, -3.0), (-1.75, -1.75)), ((3.0, 3.0), (1.75, 1.75))):
        query = np.array([outside, corner])
        heading = single.descent_heading(query)
        assert heading[0] == heading[1]
        np.testing.assert_array_equal(batch.descent_heading(query[None])[0], heading)
    low = single.descent_heading(np.array([[-1.75, -1.75], [-1.75, 1.75], [1.75, -1.75]]))
    assert len(set(low.tolist())) > 1  # the corners' directions differ: the test can tell


def test_the_documented_defaults():
    """A 10 m window (5 m each way) of 0.3 m cells, relaxed in at most 80 sweeps."""
    for cls in (CostToGo, CostToGoBatch):
        params = inspect.signature(cls).parameters
        assert params["half_width"].default == 5.0
        assert params["resolution"].default == 0.3
        assert params["max_sweeps"].default == 80
    single = CostToGo(np.array([2.0, 0.0]), cloud((9.0, 9.0)), 0.3)
    batch = CostToGoBatch(
        np.array([[2.0, 0.0]]), np.array([[[9.0, 9.0]]]), np.ones((1, 1), bool), 0.3
    )
    assert single.grid.shape == (33, 33) and batch.grid.shape == (1, 33, 33)
