"""The navigation stack drives to goals around obstacles; it is not a straight-line controller."""

import numpy as np
import pytest

from fa_marl.config import default_person, default_robot
from fa_marl.envs.costmap import CostToGo, line_of_sight
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.navigation_check import check_config, run_case
from fa_marl.envs.planner import DWAPlanner

NO_OBSTACLES = ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4)))


def _drive(planner, goal_world, obstacles_world, steps=150, dt=0.1):
    """A unicycle integrating the planner's commands (accel-limited like the world)."""
    pose = np.zeros(3)
    v = w = 0.0
    path = [pose.copy()]
    lim = planner.limits
    for _ in range(steps):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        goal = (goal_world - pose[:2]) @ rot
        circles = obstacles_world.copy()
        circles[:, :2] = (circles[:, :2] - pose[:2]) @ rot
        v_cmd, w_cmd = planner.plan(goal, ObstacleGeometry(circles, np.zeros((0, 4))), (v, w))
        v += np.clip(v_cmd - v, -lim.max_accel * dt, lim.max_accel * dt)
        w += np.clip(w_cmd - w, -lim.max_turn_accel * dt, lim.max_turn_accel * dt)
        pose = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), w])
        path.append(pose.copy())
    return np.array(path)


def test_free_space_goal_is_reached():
    planner = DWAPlanner(default_robot(), 0.1)
    path = _drive(planner, np.array([4.0, 2.0]), np.zeros((0, 3)))
    assert np.linalg.norm(path[-1, :2] - [4.0, 2.0]) < 0.2


def test_goes_around_an_obstacle_on_the_straight_line():
    planner = DWAPlanner(default_robot(), 0.1)
    obstacle = np.array([[2.5, 0.0, 0.5]])
    path = _drive(planner, np.array([5.0, 0.0]), obstacle, steps=200)
    assert np.linalg.norm(path[-1, :2] - [5.0, 0.0]) < 0.2
    clearance = np.hypot(path[:, 0] - 2.5, path[:, 1]) - 0.5 - planner.limits.radius
    assert clearance.min() > 0.0  # never touched it
    assert np.abs(path[:, 1]).max() > 0.5  # a straight-line controller would have hit it


def test_person_cruises_at_its_speed():
    planner = DWAPlanner(default_person(), 0.1, cruise_speed=0.5)
    path = _drive(planner, np.array([30.0, 0.0]), np.zeros((0, 3)), steps=100)
    speed = np.linalg.norm(np.diff(path[-20:, :2], axis=0), axis=1).mean() / 0.1
    assert speed == pytest.approx(0.5, abs=0.06)


def test_cost_to_go_routes_around_a_wall():
    wall = ObstacleGeometry(np.zeros((0, 3)), np.array([[1.0, -1.5, 1.0, 1.5]]))
    goal = np.array([2.5, 0.0])
    assert not line_of_sight(goal, wall, 0.3, reach=5.0)
    assert line_of_sight(np.array([0.0, 2.0]), wall, 0.3, reach=5.0)
    cost = CostToGo(goal, wall, inflation=0.3, half_width=4.0, resolution=0.1)
    # Straight-line distance from the origin is 2.5; around the wall's end it is longer.
    assert cost(np.zeros(2)) > 3.5
    assert cost(np.array([2.0, 0.0])) == pytest.approx(0.5, abs=0.15)


def test_cost_to_go_equals_dijkstra_on_the_free_cells():
    """The relaxation sweeps converge to the shortest 8-connected path lengths over the
    free cells, from seeds within 0.75 m of the goal at their straight distance: Dijkstra
    with a heap, written here from the definition; the descent heading of every reachable
    cell points at a neighbour through which that length is reached."""
    import heapq

    circles = np.array([[1.2, 0.3, 0.4], [-0.5, 1.5, 0.5], [0.4, -1.4, 0.3]])
    obstacles = ObstacleGeometry(circles, np.array([[1.5, -1.0, 0.6, 1.2]]))
    goal, half, res, inflation = np.array([2.4, 0.2]), 3.0, 0.3, 0.27
    cost = CostToGo(goal, obstacles, inflation, half_width=half, resolution=res)
    n = int(round(2 * half / res))
    centres = -half + res * (np.arange(n) + 0.5)
    xx, yy = np.meshgrid(centres, centres, indexing="ij")
    free = ~obstacles.occupied(np.stack((xx, yy), -1), inflation)
    distance = np.full((n, n), np.inf)
    heap = []
    for i, j in zip(*np.nonzero(free)):
        d = float(np.hypot(xx[i, j] - goal[0], yy[i, j] - goal[1]))  # the goal is inside
        if d < 0.75:
            distance[i, j] = d
            heap.append((d, int(i), int(j)))
    heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > distance[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if (di or dj) and 0 <= a < n and 0 <= b < n and free[a, b]:
                    step = d + res * float(np.hypot(di, dj))
                    if step < distance[a, b]:
                        distance[a, b] = step
                        heapq.heappush(heap, (step, a, b))
    reachable = np.isfinite(distance)
    assert reachable.sum() > 0.5 * free.sum()  # a real test: most free cells are reached
    np.testing.assert_array_equal(np.isfinite(cost.grid), reachable)
    np.testing.assert_allclose(cost.grid[reachable], distance[reachable], atol=1e-9)
    for i, j in zip(*np.nonzero(reachable & (distance > 0.75))):
        heading = cost._descent[i, j]
        a, b = i + int(round(np.cos(heading))), j + int(round(np.sin(heading)))
        through = distance[a, b] + res * float(np.hypot(a - i, b - j))
        assert through == pytest.approx(distance[i, j], abs=1e-9)


def test_moving_goal_is_kept_up_with():
    planner = DWAPlanner(default_robot(), 0.1)
    at_goal = np.array([0.05, 0.0])
    assert planner.plan(at_goal, NO_OBSTACLES, (0.5, 0.0)) == (0.0, 0.0)  # static: stop
    v_cmd, _ = planner.plan(at_goal, NO_OBSTACLES, (0.5, 0.0), np.array([0.5, 0.0]))
    assert v_cmd >= 0.4  # the goal walks on at 0.5 m/s: keep going


@pytest.mark.parametrize("source", ["lidar", "ground_truth"])
def test_arrival_rate_in_cluttered_scenes(source):
    """A small sample of the 200-case check (python -m fa_marl.envs.navigation_check)."""
    results = [run_case(seed, check_config(source)) for seed in range(24)]
    assert not any(r.collided for r in results)
    assert sum(r.arrived for r in results) >= 22
