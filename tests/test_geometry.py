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
