"""Tests written to kill surviving mutants of fa_marl/envs/lidar.py (tools/mutation/run.sh).

Every expected value is derived by hand (exact geometry of hand-built scenes) or asked of
pymunk's own ray casts; docs/mutation/triage.md maps the survivors to these tests.
"""

import math
import warnings

import numpy as np
import pymunk
import pytest

from fa_marl.envs.lidar import Lidar, cast_rays_pymunk, lidar_points, ray_angles


def test_ray_angles_spread_a_limited_fov_evenly_from_edge_to_edge():
    np.testing.assert_array_equal(ray_angles(1, math.pi), [0.0])  # one ray: the heading
    np.testing.assert_allclose(ray_angles(2, math.pi), [-math.pi / 2, math.pi / 2])
    np.testing.assert_allclose(ray_angles(3, 1.0), [-0.5, 0.0, 0.5])
    np.testing.assert_allclose(
        ray_angles(5, math.pi), [-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2]
    )
    np.testing.assert_allclose(ray_angles(4, 2 * math.pi), [-math.pi, -math.pi / 2, 0, math.pi / 2])


def test_lidar_points_keep_the_returns_within_reach_as_zero_radius_circles():
    # Sensor-frame points at r (cos a, sin a) for rays that hit something closer than reach.
    ranges = np.array([1.0, 4.0, 2.0, 3.5, 0.5, 3.0])
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4, 0.3])
    geometry = lidar_points(ranges, angles, max_range=4.0, reach=3.0)
    half = 0.5 / math.sqrt(2)
    expected = [[1.0, 0.0, 0.0], [-2.0, 0.0, 0.0], [half, half, 0.0]]
    np.testing.assert_allclose(geometry.circles, expected, atol=1e-12)
    assert geometry.circles.shape == (3, 3)
    assert geometry.segments.shape == (0, 4)  # a lidar sees points, no segments


def test_lidar_points_drop_rays_that_saw_nothing_even_with_a_long_reach():
    # range == max_range (to 1e-9) is "no return"; 3.5 m < max_range is a return.
    ranges = np.array([4.0, 4.0 - 1e-9, 3.5, 2.0])
    angles = np.array([0.0, 1.0, -math.pi / 2, math.pi])
    geometry = lidar_points(ranges, angles, max_range=4.0, reach=10.0)
    np.testing.assert_allclose(geometry.circles, [[0.0, -3.5, 0.0], [-2.0, 0.0, 0.0]], atol=1e-12)
    assert geometry.segments.shape == (0, 4)


def test_lidar_points_reach_is_strict():
    # A return exactly at reach is not within reach (the planner's convention, pinned here).
    geometry = lidar_points(np.array([3.0, 2.0]), np.array([0.0, 0.0]), 4.0, reach=3.0)
    np.testing.assert_allclose(geometry.circles, [[2.0, 0.0, 0.0]])


def test_pymunk_reference_returns_the_analytic_distance_and_skips_the_filtered_shape():
    space = pymunk.Space()
    space.add(pymunk.Circle(space.static_body, 1.0, (3.0, 0.0)))  # nearest point 2 m east
    own = pymunk.Circle(space.static_body, 0.3, (0.0, 0.0))  # around the origin, group 7
    own.filter = pymunk.ShapeFilter(group=7)
    space.add(own)
    box = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
    space.add(pymunk.Poly(space.static_body, box, transform=pymunk.Transform.translation(0, 4)))
    directions = np.array([0.0, math.pi / 2, math.pi])
    out = cast_rays_pymunk(space, np.zeros(2), directions, 5.0, pymunk.ShapeFilter(group=7))
    np.testing.assert_allclose(out, [2.0, 3.5, 5.0], atol=1e-9)  # box face at y = 3.5; miss


def test_scan_raises_no_numpy_warnings_on_axis_aligned_and_missing_rays():
    # Axis-aligned rays divide by zero in the slab method and missing rays take sqrt of a
    # negative number: scan must handle both silently (a warning per step floods training).
    lidar = Lidar(
        ray_angles(8, 2 * math.pi), 6.0, np.array([[5.0, 2.0, 0.5]]),
        np.array([[2.0, 5.0, 1.0, 1.0, 0.0]]), arena_size=10.0,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ranges = lidar.scan(np.array([[2.0, 2.0, 0.0]]), np.array([[2.0, 2.0, 0.25]]))
    # east: cylinder surface at 3 - 0.5; north: box face at 5 - 0.5 - 2; west/south: walls
    np.testing.assert_allclose(ranges[0, [0, 2, 4, 6]], [2.0, 2.0, 2.5, 2.5], atol=1e-12)


def test_a_ray_from_a_box_face_into_the_box_is_blocked_at_once_like_pymunk():
    lidar = Lidar(np.array([0.0]), 5.0, np.zeros((0, 3)), np.array([[5.0, 2.0, 2.0, 2.0, 0.0]]))
    space = pymunk.Space()
    square = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    space.add(pymunk.Poly(space.static_body, square, transform=pymunk.Transform.translation(5, 2)))
    reference = cast_rays_pymunk(
        space, np.array([4.0, 2.0]), np.array([0.0]), 5.0, pymunk.ShapeFilter()
    )
    assert reference[0] == 0.0
    assert lidar.scan(np.array([[4.0, 2.0, 0.0]]))[0, 0] == 0.0


@pytest.mark.xfail(
    strict=True,
    reason="boundary inconsistency: an origin exactly on a cylinder's surface counts as inside "
    "(ray into it passes), while pymunk and the box code block it at range 0",
)
def test_a_ray_from_a_cylinder_surface_into_it_is_blocked_at_once_like_pymunk():
    lidar = Lidar(np.array([0.0]), 5.0, np.array([[3.0, 0.0, 1.0]]), np.zeros((0, 5)))
    space = pymunk.Space()
    space.add(pymunk.Circle(space.static_body, 1.0, (3.0, 0.0)))
    reference = cast_rays_pymunk(
        space, np.array([2.0, 0.0]), np.array([0.0]), 5.0, pymunk.ShapeFilter()
    )
    assert reference[0] == 0.0
    assert lidar.scan(np.array([[2.0, 0.0, 0.0]]))[0, 0] == 0.0
