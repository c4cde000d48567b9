"""The planar frames and obstacle primitives of ``fa_marl.envs.geometry``, on hand-built
cases with exact binary coordinates: values worked out by hand, strict bounds on them,
shapes. Fast on purpose: the module's mutation selection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.envs.geometry import (
    ObstacleGeometry,
    box_corners,
    from_frame,
    point_segment_distance,
    polygon_edges,
    to_frame,
    wrap_angle,
)

PI = math.pi
NO_SEGMENTS = np.zeros((0, 4))


def test_wrap_angle_by_hand():
    inside = np.array([0.0, -1e-300, 1e-300, 1.0, -3.0, PI, np.nextafter(-PI, 0.0)])
    np.testing.assert_array_equal(wrap_angle(inside), inside)  # in range: unchanged, exactly
    cases = {3 * PI: PI, -PI: PI, -3 * PI / 2: PI / 2, 5.0: 5.0 - 2 * PI, -7.0: -7.0 + 2 * PI}
    for angle, expected in cases.items():
        assert wrap_angle(angle) == pytest.approx(expected, abs=1e-15), angle
    # just past pi: np.mod rounds up to 2 pi, the result stays in (-pi, pi]
    for angle in (np.nextafter(PI, 4.0), -PI, 3 * PI, -5 * PI):
        assert -PI < float(wrap_angle(angle)) <= PI
    assert wrap_angle(2.0).shape == () and wrap_angle(np.zeros((2, 3))).shape == (2, 3)
    assert wrap_angle(1).dtype == float


def test_frames_by_hand():
    pose = np.array([1.0, 2.0, PI / 2])  # at (1, 2), facing +y: its x is the world's +y
    world = np.array([[1.0, 3.0], [0.0, 2.0], [2.0, 2.0]])
    local = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # ahead, to the left, right
    np.testing.assert_allclose(to_frame(world, pose), local, atol=1e-15)
    np.testing.assert_allclose(from_frame(local, pose), world, atol=1e-15)
    behind = np.array([-2.0, 0.5])  # one point (2,), facing -x from (0, 0)
    np.testing.assert_allclose(from_frame(behind, np.array([0.0, 0.0, PI])), [2.0, -0.5])
    stack = np.zeros((4, 5, 2))
    assert to_frame(stack, pose).shape == from_frame(stack, pose).shape == (4, 5, 2)


def test_box_corners_and_edges_by_hand():
    corners = box_corners(1.0, 2.0, 4.0, 2.0, 0.0)  # 4 m along x, 2 m along y
    np.testing.assert_array_equal(corners, [[-1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]])
    turned = box_corners(0.0, 0.0, 4.0, 2.0, PI / 2)  # its width now along y
    np.testing.assert_allclose(
        turned, [[1.0, -2.0], [1.0, 2.0], [-1.0, 2.0], [-1.0, -2.0]], atol=1e-15
    )
    edges = polygon_edges(corners)
    np.testing.assert_array_equal(
        edges,
        [[-1, 1, 3, 1], [3, 1, 3, 3], [3, 3, -1, 3], [-1, 3, -1, 1]],  # the last closes it
    )


def test_point_cloud_is_only_zero_radius_circles_without_segments():
    cloud = np.array([[1.0, 0.0, 0.0], [2.0, 1.0, 0.0]])
    assert ObstacleGeometry(cloud, NO_SEGMENTS).is_point_cloud()
    assert ObstacleGeometry(np.zeros((0, 3)), NO_SEGMENTS).is_point_cloud()
    with_radius = cloud.copy()
    with_radius[1, 2] = 0.25
    assert not ObstacleGeometry(with_radius, NO_SEGMENTS).is_point_cloud()
    assert not ObstacleGeometry(cloud, np.array([[0.0, 0.0, 1.0, 0.0]])).is_point_cloud()


def test_point_segment_distance_by_hand():
    segments = np.array([[0.0, 0.0, 2.0, 0.0], [5.0, 5.0, 5.0, 5.0]])  # a segment, a point
    points = np.array([[1.0, 1.0], [3.0, 0.0], [-1.0, -1.0], [5.0, 8.0], [0.5, 0.0]])
    expected = [
        [1.0, math.hypot(4.0, 4.0)],  # above its middle
        [1.0, math.hypot(2.0, 5.0)],  # past its end: to the end point
        [math.sqrt(2.0), math.hypot(6.0, 6.0)],  # before its start: to the start point
        [math.hypot(3.0, 8.0), 3.0],  # a degenerate segment is its point
        [0.0, math.hypot(4.5, 5.0)],  # on it
    ]
    np.testing.assert_allclose(point_segment_distance(points, segments), expected, rtol=1e-15)
    assert point_segment_distance(np.zeros((3, 4, 2)), segments).shape == (3, 4, 2)


def test_clearance_of_circles_segments_and_clouds_by_hand():
    circles = np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 0.5]])
    geometry = ObstacleGeometry(circles, NO_SEGMENTS)
    points = np.array([[2.0, 0.0], [0.5, 0.0], [4.0, 3.0], [6.0, 0.0]])
    np.testing.assert_allclose(geometry.clearance(points), [1.0, -0.5, 2.5, 1.5], rtol=1e-15)
    # a point cloud (radius 0): distances to the nearest point
    cloud = ObstacleGeometry(np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]]), NO_SEGMENTS)
    np.testing.assert_allclose(
        cloud.clearance(np.array([[0.0, 1.0], [3.0, 6.0], [1.5, 2.0]])), [1.0, 2.0, 2.5]
    )
    # circles of radius 0 beside one that has a radius: each its own distance
    mixed = ObstacleGeometry(np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 2.0]]), NO_SEGMENTS)
    np.testing.assert_allclose(mixed.clearance(np.array([[1.0, 0.0], [7.0, 0.0]])), [1.0, 1.0])
    # segments alone, then segments and circles together: the nearest surface wins
    wall = np.array([[0.0, 2.0, 4.0, 2.0]])
    np.testing.assert_allclose(
        ObstacleGeometry(np.zeros((0, 3)), wall).clearance(np.array([[1.0, 0.5]])), [1.5]
    )
    both = ObstacleGeometry(circles, wall)
    np.testing.assert_allclose(both.clearance(np.array([[0.0, 1.5], [4.0, 1.0]])), [0.5, 0.5])
    empty = ObstacleGeometry(np.zeros((0, 3)), NO_SEGMENTS)
    assert np.isinf(empty.clearance(np.zeros((2, 3, 2)))).all()
    assert both.clearance(np.zeros((2, 3, 2))).shape == cloud.clearance(np.ones((2, 3, 2))).shape
    assert cloud.clearance(np.ones((2, 3, 2))).shape == (2, 3)


def test_occupied_is_strictly_within_the_inflation():
    """Exactly the inflation away is free; a hair closer is occupied; for each primitive."""
    half = 0.5
    cases = {
        "cloud": ObstacleGeometry(np.array([[0.0, 0.0, 0.0], [9.0, 9.0, 0.0]]), NO_SEGMENTS),
        "circle": ObstacleGeometry(np.array([[9.0, 9.0, 0.25], [0.0, 0.0, 0.25]]), NO_SEGMENTS),
        "segment": ObstacleGeometry(
            np.zeros((0, 3)), np.array([[9.0, 9.0, 9.0, 10.0], [0.0, -1.0, 0.0, 1.0]])
        ),
    }
    inflation = {"cloud": half, "circle": half - 0.25, "segment": half}
    for name, geometry in cases.items():
        at = np.array([[half, 0.0], [-half, 0.0]])
        closer = np.array([[np.nextafter(half, 0.0), 0.0], [0.25, 0.0]])
        assert not geometry.occupied(at, inflation[name]).any(), name
        assert geometry.occupied(closer, inflation[name]).all(), name
        far = geometry.occupied(np.array([[3.0, 3.0]]), inflation[name])
        assert far.tolist() == [False], name
    assert not ObstacleGeometry(np.zeros((0, 3)), NO_SEGMENTS).occupied(np.zeros((1, 2)), 9.0)
    grid = cases["segment"].occupied(np.zeros((3, 4, 2)), 0.1)
    assert grid.shape == (3, 4) and grid.all()
    assert cases["cloud"].occupied(np.zeros((3, 4, 2)), 0.1).shape == (3, 4)
    # circles and segments together: either one occupies
    together = ObstacleGeometry(cases["circle"].circles, cases["segment"].segments)
    points = np.array([[0.4, 0.1], [0.1, -0.9], [2.0, 2.0]])  # circle, segment, neither
    assert together.occupied(points, 0.2).tolist() == [True, True, False]


def test_wrap_angle_computes_in_float64_and_lands_past_pi_at_pi():
    single = np.array([5.0, -7.0, 1.0], np.float32)
    np.testing.assert_allclose(wrap_angle(single), wrap_angle(single.astype(float)), rtol=1e-15)
    assert wrap_angle(single).dtype == float
    # np.mod(pi - a, 2 pi) is exactly 2 pi here: the raw result, -pi, is moved up to pi
    past = np.nextafter(PI, 4.0)
    assert np.mod(PI - past, 2 * PI) == 2 * PI
    assert float(wrap_angle(past)) == pytest.approx(PI, abs=1e-15)


def test_a_segment_shorter_than_a_metre_is_measured_along_its_own_length():
    short = np.array([[0.0, 0.0, 0.5, 0.0]])
    points = np.array([[0.5, 1.0], [0.25, -0.5], [1.0, 0.0]])
    np.testing.assert_allclose(point_segment_distance(points, short)[:, 0], [1.0, 0.5, 0.5])


def _clearance_by_loops(points, circles, segments):
    """Each point alone: the nearest circle surface or segment (projection clipped to it)."""
    out = []
    for x, y in points.reshape(-1, 2):
        best = math.inf
        for cx, cy, r in circles:
            best = min(best, math.sqrt((x - cx) ** 2 + (y - cy) ** 2) - r)
        for x0, y0, x1, y1 in segments:
            dx, dy = x1 - x0, y1 - y0
            t = min(max(((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
            best = min(best, math.hypot(x - x0 - t * dx, y - y0 - t * dy))
        out.append(best)
    return np.array(out).reshape(points.shape[:-1])


def test_clearance_and_occupancy_of_a_grid_of_points_are_each_points_own():
    """Points (2, 3, 2) among circles and segments off every axis of symmetry: each value is
    the point's own, recomputed one point at a time (no axis mixed up, no sign flipped)."""
    rng = np.random.default_rng(2)
    points = rng.uniform(-3.0, 3.0, (2, 3, 2))
    circles = np.array([[1.5, -0.5, 0.4], [-1.0, 2.0, 0.3], [0.25, 1.0, 0.2], [2, 2, 0.1]])
    segments = np.array([[-2.0, -1.0, 0.5, -2.5], [1.0, 0.5, 2.5, 1.5]])
    for c, s in ((circles, NO_SEGMENTS), (np.zeros((0, 3)), segments), (circles, segments)):
        geometry = ObstacleGeometry(c, s)
        expected = _clearance_by_loops(points, c, s)
        np.testing.assert_allclose(geometry.clearance(points), expected, rtol=1e-12, atol=1e-12)
        for inflation in (0.3, 0.8, 1.5):
            np.testing.assert_array_equal(
                geometry.occupied(points, inflation), expected < inflation - 1e-9
            )


def test_a_point_clouds_clearance_is_one_square_root_of_the_squared_distances():
    """Exactly ``sqrt(min((x - px)^2 + (y - py)^2))``: the value the batched planner's
    kernels use, which the single planner must match bit for bit."""
    rng = np.random.default_rng(4)
    cloud = np.column_stack((rng.uniform(-3, 3, (40, 2)), np.zeros(40)))
    points = rng.uniform(-3, 3, (500, 2))
    square = (points[:, None, 0] - cloud[:, 0]) ** 2 + (points[:, None, 1] - cloud[:, 1]) ** 2
    expected = np.sqrt(square.min(1))
    got = ObstacleGeometry(cloud, NO_SEGMENTS).clearance(points)
    np.testing.assert_array_equal(got, expected)
