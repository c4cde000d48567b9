"""The batched env's compiled helpers on hand-built cases: each scene's circles grouped for
the lidar, the clearance of one point per scene, the route index and guidance points of N
envs whose routes have different lengths (padded), and the observations of N envs.

Expected values are worked out by hand here (distances to hand-placed shapes, indices on
straight routes); the episode-level agreement with the single env is in
``tests/test_batched_env.py``.
"""

from __future__ import annotations

import math

import numpy as np

from fa_marl.envs.batched_lidar import BatchedLidar
from fa_marl.envs.kernels import group_circles
from fa_marl.envs.step_kernels import (
    guidance_envs,
    nearest_route_indices,
    observe,
    observe_envs,
)

NAN_ROW = [np.nan, np.nan, np.nan]


def _padded_routes(lengths: list[int], step: float = 0.1) -> np.ndarray:
    """Straight routes along x (point k at (k * step, 0)), inf-padded to the longest."""
    routes = np.full((len(lengths), max(lengths), 2), np.inf)
    for i, n in enumerate(lengths):
        routes[i, :n, 0] = step * np.arange(n)
        routes[i, :n, 1] = 0.0
    return routes


def test_group_circles_puts_each_scenes_static_then_moving_rows_together():
    static = np.array([[1.0, 1.0, 0.1], [2.0, 2.0, 0.2], [3.0, 3.0, 0.3]])
    static_start = np.array([0, 2, 2, 3])  # scene 0: two, scene 1: none, scene 2: one
    moving = np.array(
        [
            [[5.0, 5.0, 0.5], NAN_ROW],
            [[6.0, 6.0, 0.6], [7.0, 7.0, 0.7]],
            [NAN_ROW, NAN_ROW],
        ]
    )
    circles, start = group_circles(static, static_start, moving)
    expected = [
        [1.0, 1.0, 0.1],
        [2.0, 2.0, 0.2],
        [5.0, 5.0, 0.5],
        [6.0, 6.0, 0.6],
        [7.0, 7.0, 0.7],
        [3.0, 3.0, 0.3],
    ]
    np.testing.assert_array_equal(circles, expected)
    assert start.tolist() == [0, 3, 5, 6]


def test_clearance_is_the_nearest_surface_padding_and_arena_box_left_out():
    """Arena 10 m. Scene 0: point (2, 5), wall 2 m away, a cylinder at (4, 5) r 0.5 (1.5 m),
    a box centred (2, 3.5), 1 x 0.5 m (its top face 1.25 m away) and a moving cylinder at
    (2, 6) r 0.2 (0.8 m), then a padding row. Scene 1: the same static shapes, its moving
    rows all padding: the box's 1.25 m. Scene 2: a point inside the cylinder (by 0.3 m)."""
    lidar = BatchedLidar(np.zeros(1), 6.0, 3)
    for i in range(3):
        lidar.set_scene(i, [[4.0, 5.0, 0.5]], [[2.0, 3.5, 1.0, 0.5, 0.0]], 10.0)
    points = np.array([[2.0, 5.0], [2.0, 5.0], [4.2, 5.0]])
    moving = np.array([[[2.0, 6.0, 0.2], NAN_ROW], [NAN_ROW, NAN_ROW], [NAN_ROW, NAN_ROW]])
    got = lidar.clearance(points, moving)
    np.testing.assert_allclose(got, [0.8, 1.25, -0.3], atol=1e-12)


def test_clearance_of_a_rotated_box_corner():
    """A 1 x 1 m box at (5, 5) turned 45 degrees: its corner points along +x, at
    x = 5 + sqrt(0.5); a point 0.4 m beyond it on the x axis is 0.4 m away."""
    lidar = BatchedLidar(np.zeros(1), 6.0, 1)
    lidar.set_scene(0, np.zeros((0, 3)), [[5.0, 5.0, 1.0, 1.0, math.pi / 4]], 10.0)
    point = np.array([[5.0 + math.sqrt(0.5) + 0.4, 5.0]])
    np.testing.assert_allclose(lidar.clearance(point, np.zeros((1, 0, 3))), [0.4], atol=1e-12)


def test_route_indices_look_fifteen_points_ahead_never_back_and_stop_at_each_routes_end():
    """Routes of 100, 40 and 100 points, 0.1 m apart along x (padded to 100)."""
    routes = _padded_routes([100, 40, 100])
    last = np.array([99, 39, 99])
    start = np.array([10, 30, 50])
    people = np.array(
        [
            [5.0, 0.3],  # far ahead of index 10: the window's last point, 10 + 14
            [9.0, 0.0],  # past route 1's end (3.9 m): its last point, 39
            [1.0, 0.0],  # behind index 50: never back
        ]
    )
    got = nearest_route_indices(routes, last, start, 15, people)
    assert got.tolist() == [24, 39, 50]
    people[0] = [1.64, -0.2]  # nearest point 16 (1.6 m), inside the window
    assert nearest_route_indices(routes, last, start, 15, people)[0] == 16


def test_guidance_points_stop_at_each_routes_own_last_point():
    routes = _padded_routes([100, 40])
    last = np.array([99, 39])
    offsets = np.array([5, 10, 20])
    got = guidance_envs(routes, last, np.array([30, 30]), offsets)
    np.testing.assert_array_equal(got[0], routes[0, [35, 40, 50]])
    np.testing.assert_array_equal(got[1], routes[1, [35, 39, 39]])  # then its last point


def test_observe_envs_gives_each_env_the_single_observation():
    """Three envs of different states: each row is ``observe`` of that env alone."""
    rng = np.random.default_rng(5)
    n, k, rays, waypoints = 3, 4, 8, 3
    poses = rng.uniform(-3, 3, (n, 2, 3))
    history = rng.uniform(-3, 3, (n, 2, k, 3))
    velocity = rng.uniform(-1, 1, (n, 2, 2))
    scale = np.array([[1.0, 2.0], [0.6, 1.0]])
    lidar = rng.uniform(0, 6, (n, 2, rays))
    prev_action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    guidance = rng.uniform(-3, 3, (n, waypoints, 2))
    rel_heading = rng.uniform(-math.pi, math.pi, n)
    robot = np.empty((n, 4 * k + 7 + rays), np.float32)
    human = np.empty((n, rays + 2 * waypoints + 6), np.float32)
    observe_envs(
        poses, history, velocity, scale, lidar, 6.0, prev_action, guidance, 3.0,
        rel_heading, robot, human,
    )  # fmt: skip
    for i in range(n):
        alone = observe(
            poses[i], history[i], velocity[i], scale, lidar[i], 6.0, prev_action[i],
            guidance[i], 3.0, rel_heading[i],
        )  # fmt: skip
        np.testing.assert_array_equal(robot[i], alone[0])
        np.testing.assert_array_equal(human[i], alone[1])
