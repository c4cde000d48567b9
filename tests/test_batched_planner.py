"""``plan_many`` against ``DWAPlanner.plan`` row by row, on hand-built batches that take every
branch: rows at their goal (no planning), moving goals, open lines of sight, walls that
block them (the stacked cost-to-go map), rings of points (boxed in), and rows the turn-out
recovery takes over. Fast on purpose: the mutation run's selection for the module.
"""

from __future__ import annotations

import numpy as np
import pytest

from fa_marl.config import default_person, default_robot
from fa_marl.envs import batched_planner
from fa_marl.envs.batched_planner import lidar_point_batch, plan_many
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.lidar import Lidar, lidar_points, ray_angles
from fa_marl.envs.planner import DWAPlanner

ANGLES = ray_angles(64, 2 * np.pi)
RANGE = 8.0


def scan(circles, boxes=None) -> np.ndarray:
    """The lidar ranges (64,) from the origin facing +x among the given obstacles."""
    boxes = np.zeros((0, 5)) if boxes is None else boxes
    return Lidar(ANGLES, RANGE, np.asarray(circles, float).reshape(-1, 3), boxes).scan(
        np.zeros((1, 3))
    )[0]


def rows(limits):
    """(goal, ranges, velocity, goal velocity) per row; what each row exercises."""
    wall = np.array([[1.0, 0.0, 0.8, 3.0, 0.0]])  # a box whose face is 0.6 m ahead, 3 m wide
    close = np.array([[0.8, 0.0, 0.8, 4.0, 0.0]])  # a face 0.4 m ahead
    nothing = np.full(64, RANGE)
    return [
        ((3.0, 0.0), nothing, (0.0, 0.0), (0.0, 0.0)),  # open, static
        ((0.05, 0.0), nothing, (0.3, 0.0), (0.0, 0.0)),  # at the goal: stop
        ((0.05, 0.0), nothing, (0.3, 0.0), (0.2, 0.0)),  # close, but the goal moves on
        ((2.0, 1.5), scan([]), (0.4, 0.3), (0.3, -0.1)),  # moving goal
        ((4.0, 0.2), scan([], wall), (0.2, 0.0), (0.0, 0.0)),  # blocked
        ((3.0, -2.0), scan([], wall), (0.0, 0.5), (0.0, 0.0)),  # blocked, aside
        ((3.0, 0.0), scan([], close), (limits.max_speed, 0.0), (0.0, 0.0)),  # boxed in
        ((-2.0, 0.5), scan([[1.0, 1.0, 0.3], [1.5, -0.5, 0.4]]), (0.1, -0.2), (0.0, 0.0)),
    ]


def single_commands(planner, batch):
    out = []
    for goal, ranges, velocity, goal_velocity in batch:
        obstacles = lidar_points(ranges, ANGLES, RANGE, planner.reach)
        moving = None if not np.any(goal_velocity) else np.asarray(goal_velocity, float)
        out.append(planner.plan(np.asarray(goal, float), obstacles, velocity, moving))
    return np.array(out)


def batched_commands(planner, batch):
    goals, ranges, velocity, goal_velocity = (np.array(part, float) for part in zip(*batch))
    points, real = lidar_point_batch(ranges, ANGLES, RANGE, planner.reach)
    return plan_many(planner, goals, points, real, velocity, goal_velocity)


@pytest.mark.parametrize("limits", [default_robot(), default_person()], ids=["robot", "person"])
def test_every_row_is_the_single_planners_command(limits, monkeypatch):
    planner = DWAPlanner(limits, 0.1)
    seen = {"cost_to_go_rows": 0}
    original = batched_planner.CostToGoBatch

    def counting(goals, *args, **kwargs):
        seen["cost_to_go_rows"] += len(goals)
        return original(goals, *args, **kwargs)

    monkeypatch.setattr(batched_planner, "CostToGoBatch", counting)
    batch = rows(limits)
    got = batched_commands(planner, batch)
    np.testing.assert_array_equal(got, single_commands(planner, batch))
    assert got.shape == (len(batch), 2)
    np.testing.assert_array_equal(got[1], [0.0, 0.0])  # at its goal
    assert np.any(got[2] != 0.0)  # a moving goal is followed even when close
    assert seen["cost_to_go_rows"] >= 2  # the walls blocked both blocked rows
    goal, ranges, velocity, _ = batch[6]
    cloud = lidar_points(ranges, ANGLES, RANGE, planner.reach).circles
    parts = planner._parts_on_points(np.array(goal), 3.0, np.zeros(2), cloud, velocity)
    assert not parts[2].any()  # too fast to stop short of the face: no admissible rollout
    # reordered rows give the same commands: nothing leaks from one row to another
    order = np.arange(len(batch))[::-1]
    np.testing.assert_array_equal(batched_commands(planner, [batch[i] for i in order]), got[order])


def test_a_batch_of_rows_at_their_goals_plans_nothing():
    planner = DWAPlanner(default_robot(), 0.1)
    at_goal = [((0.05, 0.0), np.full(64, RANGE), (0.2, 0.1), (0.0, 0.0))] * 3
    np.testing.assert_array_equal(batched_commands(planner, at_goal), np.zeros((3, 2)))


def test_rows_whose_best_is_to_stand_still_turn_out_as_the_single_planner_does(monkeypatch):
    """DWA's choice forced to standing still in both planners: the rows slow enough and
    farther than 3 goal tolerances take the recovery (each its own), the others keep it."""
    planner = DWAPlanner(default_robot(), 0.1)
    still = int(np.argmin(np.abs(planner._v) + np.abs(planner._w)))

    def stand_still(goal_cost, *args):
        n = len(goal_cost)
        return np.full(n, still), np.zeros(n, bool)

    monkeypatch.setattr(planner, "choose", stand_still)
    point = [[0.4, 0.0, 0.01]]
    batch = [
        ((3.0, 0.0), scan(point), (0.0, 1.0), (0.0, 0.0)),  # turns out to the left
        ((3.0, 0.0), scan(point), (0.0, -1.0), (0.0, 0.0)),  # and to the right
        ((3.0, 0.0), np.full(64, RANGE), (0.0, 0.0), (0.0, 0.0)),  # open ahead: creeps
        ((0.3, 0.0), np.full(64, RANGE), (0.0, 0.0), (0.0, 0.0)),  # 3 tolerances: stays
        ((3.0, 0.0), np.full(64, RANGE), (0.05, 0.0), (0.0, 0.0)),  # moving: stays
    ]
    got = batched_commands(planner, batch)
    np.testing.assert_array_equal(got, single_commands(planner, batch))
    limit = planner.limits.max_turn_rate
    np.testing.assert_allclose(got[:3], [[0.0, limit], [0.0, -limit], [0.1, 0.0]])
    np.testing.assert_allclose(got[3:], 0.0, atol=1e-12)


def test_lidar_point_batch_puts_each_rows_returns_first_in_ray_order():
    ranges = np.full((2, 64), RANGE)
    ranges[0, [3, 10]] = (1.0, 2.0)
    ranges[1, [5]] = 9.0  # beyond the range: no return
    ranges[1, [7]] = 2.5
    points, real = lidar_point_batch(ranges, ANGLES, RANGE, reach=2.4)
    assert points.shape == (2, 2, 2) and real.tolist() == [[True, True], [False, False]]
    for k, ray in enumerate((3, 10)):
        np.testing.assert_allclose(
            points[0, k], ranges[0, ray] * np.array([np.cos(ANGLES[ray]), np.sin(ANGLES[ray])])
        )
    assert np.isinf(points[1]).all()
    single = lidar_points(ranges[0], ANGLES, RANGE, 2.4)
    np.testing.assert_array_equal(points[0][real[0]], single.circles[:, :2])
    assert isinstance(single, ObstacleGeometry)
