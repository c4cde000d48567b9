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
from fa_marl.envs import planner as single_planner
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
        # walled in by a closed ring of returns 1 m away: blocked, but the map finds no way
        # out, so the straight-line costs stay (while the walled rows above use the map)
        ((3.0, 0.0), np.full(64, 1.0), (0.0, 0.0), (0.0, 0.0)),
        ((0.1, 0.0), nothing, (0.2, 0.0), (0.0, 0.0)),  # exactly one tolerance away: plans
        ((0.05, 0.0), nothing, (0.2, 0.0), (0.05, 0.0)),  # the goal at exactly 0.05 m/s: plans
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

    single_maps = {"count": 0}
    single_original = single_planner.CostToGo

    def counting_single(*args, **kwargs):
        single_maps["count"] += 1
        return single_original(*args, **kwargs)

    monkeypatch.setattr(batched_planner, "CostToGoBatch", counting)
    monkeypatch.setattr(single_planner, "CostToGo", counting_single)
    batch = rows(limits)
    got = batched_commands(planner, batch)
    np.testing.assert_array_equal(got, single_commands(planner, batch))
    assert got.shape == (len(batch), 2)
    # the same rows take the fallback map: blocked, not boxed in (the boxed-in row is not)
    assert seen["cost_to_go_rows"] == single_maps["count"]
    np.testing.assert_array_equal(got[1], [0.0, 0.0])  # at its goal
    assert np.any(got[2] != 0.0)  # a moving goal is followed even when close
    assert np.any(got[9] != 0.0) and np.any(got[10] != 0.0)  # the stop's strict bounds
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
    seen = []
    turn_out = planner._turn_out

    def recording(goal, obstacles, here, turning):
        seen.append((goal.copy(), obstacles, here, turning))
        return turn_out(goal, obstacles, here, turning)

    monkeypatch.setattr(planner, "_turn_out", recording)
    point = [[0.4, 0.0, 0.01]]
    three = 3 * planner.config.goal_tolerance
    open_ahead = np.full(64, RANGE)
    batch = [
        ((3.0, 0.0), scan(point), (0.0, 1.0), (0.0, 0.0)),  # turns out to the left
        ((3.0, 0.0), scan(point), (0.0, -1.0), (0.0, 0.0)),  # and to the right
        ((3.0, 0.0), open_ahead, (0.0, 0.0), (0.0, 0.0)),  # open ahead: creeps
        ((1.2 * three, 0.0), open_ahead, (0.0, 0.0), (0.0, 0.0)),  # past 3 tolerances: creeps
        ((three, 0.0), open_ahead, (0.0, 0.0), (0.0, 0.0)),  # exactly 3 tolerances: stays
        ((0.3, 0.0), open_ahead, (0.0, 0.0), (0.0, 0.0)),  # 3 tolerances: stays
        ((3.0, 0.0), open_ahead, (0.05, 0.0), (0.0, 0.0)),  # moving: stays
    ]
    got = batched_commands(planner, batch)
    batched_calls, seen[:] = list(seen), []
    np.testing.assert_array_equal(got, single_commands(planner, batch))
    limit = planner.limits.max_turn_rate
    np.testing.assert_allclose(got[:4], [[0.0, limit], [0.0, -limit], [0.1, 0.0], [0.1, 0.0]])
    np.testing.assert_allclose(got[4:], 0.0, atol=1e-12)
    # the recovery of each row sees what the single planner's sees: the same lidar points
    assert len(batched_calls) == len(seen) == 4
    for (goal, geometry, here, turning), (goal_1, geometry_1, here_1, turning_1) in zip(
        batched_calls, seen
    ):
        np.testing.assert_array_equal(goal, goal_1)
        assert geometry.circles.shape == geometry_1.circles.shape
        assert geometry.segments.shape == geometry_1.segments.shape == (0, 4)
        np.testing.assert_allclose(geometry.circles, geometry_1.circles, rtol=1e-15, atol=0)
        assert (here, turning) == (here_1, turning_1)


@pytest.mark.parametrize("half_gap", [0.24, 0.25, 0.26, 0.28, 0.3, 0.35])
def test_the_fallback_map_inflates_the_points_as_the_single_planner_does(half_gap):
    """A wall of points 1 m ahead with a gap, the goal behind it: whether the map lets the
    body through the gap depends on the inflation (radius + 2 cm), so each gap width gives
    the single planner's command only if both inflate alike."""
    planner = DWAPlanner(default_robot(), 0.1)
    ys = np.arange(-1.5, 1.5001, 0.05)
    ys = ys[np.abs(ys - 0.6) >= half_gap]
    cloud = np.stack((np.full(len(ys), 1.0), ys, np.zeros(len(ys))), axis=1)
    goal, velocity = np.array([3.0, 0.6]), (0.3, 0.0)
    single = planner.plan(goal, ObstacleGeometry(cloud, np.zeros((0, 4))), velocity, None)
    got = plan_many(
        planner,
        goal[None],
        cloud[None, :, :2],
        np.ones((1, len(ys)), bool),
        np.array([velocity]),
        np.zeros((1, 2)),
    )
    np.testing.assert_array_equal(got[0], single)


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


@pytest.mark.parametrize("reach", [2.4, 9.0], ids=["within-range", "past-range"])
def test_lidar_point_batch_keeps_the_returns_lidar_points_keeps(reach):
    """Rows of 360 rays against ``lidar_points`` row by row: a random row (many kept rays,
    so an unstable sort would reorder them) and the bounds: exactly the range, 1 nm short
    of it and the float below, exactly the reach and the float below it."""
    angles = ray_angles(360, 2 * np.pi)
    rng = np.random.default_rng(5)
    ranges = np.full((3, 360), RANGE)
    ranges[0] = np.where(rng.random(360) < 0.4, rng.uniform(0.1, RANGE, 360), RANGE)
    edges = [RANGE - 1e-9, np.nextafter(RANGE - 1e-9, 0.0), 7.5, reach, np.nextafter(reach, 0.0)]
    ranges[1, [10, 20, 30, 40, 50]] = edges
    ranges[2, 100] = 0.0
    points, real = lidar_point_batch(ranges, angles, RANGE, reach)
    counts = []
    for row in range(3):
        single = lidar_points(ranges[row], angles, RANGE, reach).circles[:, :2]
        counts.append(len(single))
        np.testing.assert_allclose(points[row][real[row]], single, rtol=1e-15, atol=1e-15)
        assert np.isinf(points[row][~real[row]]).all()
    assert real.sum(1).tolist() == counts and points.shape == (3, max(counts), 2)
    # by hand: past the range, the float below the range's bound and 7.5 m count; within
    # it, only the float below the reach; the range itself and its bound never count
    expected = {2.4: 1, 9.0: 2}[reach]
    assert counts[1] == expected and counts[2] == 1


def test_lidar_point_batch_of_no_returns_and_of_no_rows():
    for n_rows in (2, 0):
        points, real = lidar_point_batch(np.full((n_rows, 64), RANGE), ANGLES, RANGE, 2.4)
        assert points.shape == (n_rows, 0, 2) and real.shape == (n_rows, 0)
