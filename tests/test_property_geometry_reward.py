"""Property-based tests (Hypothesis): the reward's bounds, symmetry and shape against the
formula written out again here; frame transforms round-trip; the lidar never reads longer
than its range nor shorter than the true distance to the nearest surface, and every return
lies on a surface (distances computed analytically in the test)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fa_marl.envs.geometry import from_frame, to_frame, wrap_angle
from fa_marl.envs.lidar import Lidar, ray_angles
from fa_marl.envs.reward import lbgp_reward, robot_reward
from tests.contract_helpers import box_distance, circle_distance, ref_lbgp, wall_distance

SETTINGS = settings(max_examples=80, deadline=None)
distances = st.floats(0.0, 12.0, allow_nan=False)
bearings = st.floats(-180.0, 180.0, allow_nan=False)
bests = st.sampled_from([1.0, 1.5, 2.0, 2.5])


@SETTINGS
@given(distances, bearings, st.booleans(), bests)
def test_reward_is_the_lbgp_formula_bounded_and_symmetric(d, a, hit, best):
    r = lbgp_reward(d, a, hit, best)
    assert -1.0 <= r <= 1.0
    assert r == lbgp_reward(d, -a, hit, best)
    assert math.isclose(r, ref_lbgp(d, a, hit, best), abs_tol=1e-12)


@SETTINGS
@given(distances, bearings, bearings, st.booleans())
def test_reward_never_improves_with_a_larger_bearing(d, a, b, hit):
    small, large = sorted((abs(a), abs(b)))
    assert lbgp_reward(d, small, hit) >= lbgp_reward(d, large, hit)


@SETTINGS
@given(st.floats(0.5, 12.0), st.floats(0.5, 12.0), bearings, st.booleans())
def test_reward_peaks_at_the_best_distance(d1, d2, a, hit):
    lo, hi = sorted((d1, d2))
    if hi <= 1.5:
        assert lbgp_reward(lo, a, hit) <= lbgp_reward(hi, a, hit)
    elif lo >= 1.5:
        assert lbgp_reward(lo, a, hit) >= lbgp_reward(hi, a, hit)
    assert lbgp_reward(1.5, a, hit) >= max(lbgp_reward(lo, a, hit), lbgp_reward(hi, a, hit))


@SETTINGS
@given(distances, bearings, st.booleans(), st.booleans(), st.floats(-1.0, 1.0))
def test_obstacle_term_replaces_the_reward_only_on_contact(d, a, hit, obstacle, value):
    r = robot_reward(d, a, hit, obstacle, 1.5, value)
    assert r == (value if obstacle else ref_lbgp(d, a, hit))


poses = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10))
points = st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=6)


@SETTINGS
@given(points, poses)
def test_frames_round_trip_and_match_the_rotation(pts, pose):
    pts, pose = np.array(pts), np.array(pose)
    local = to_frame(pts, pose)
    np.testing.assert_allclose(from_frame(local, pose), pts, atol=1e-9)
    np.testing.assert_allclose(to_frame(from_frame(pts, pose), pose), pts, atol=1e-9)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    for p, q in zip(pts, local):
        dx, dy = p[0] - pose[0], p[1] - pose[1]
        np.testing.assert_allclose(q, [c * dx + s * dy, -s * dx + c * dy], atol=1e-9)
    # distances are preserved; the pose's own position is the origin; x points ahead
    np.testing.assert_allclose(
        np.hypot(*local.T), np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]), atol=1e-9
    )
    np.testing.assert_allclose(to_frame(pose[:2], pose), [0.0, 0.0], atol=1e-12)
    ahead = from_frame(np.array([1.0, 0.0]), pose)
    np.testing.assert_allclose(ahead, [pose[0] + c, pose[1] + s], atol=1e-9)


@SETTINGS
@given(st.floats(-100, 100))
def test_wrap_angle_lands_in_range_and_keeps_the_direction(angle):
    w = float(wrap_angle(angle))
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(angle), abs_tol=1e-9)


ARENA = 10.0
circles_st = st.lists(
    st.tuples(st.floats(1.0, 9.0), st.floats(1.0, 9.0), st.floats(0.1, 0.8)), max_size=4
)
boxes_st = st.lists(
    st.tuples(
        st.floats(1.0, 9.0),
        st.floats(1.0, 9.0),
        st.floats(0.2, 1.5),
        st.floats(0.2, 1.5),
        st.floats(-math.pi, math.pi),
    ),
    max_size=3,
)


def _surface_distance(p, circles, boxes, arena=ARENA):
    d = wall_distance(p, arena)
    for c in circles:
        d = min(d, circle_distance(p, c))
    for b in boxes:
        d = min(d, box_distance(p, b))
    return d


@settings(max_examples=60, deadline=None)
@given(
    circles_st,
    boxes_st,
    st.tuples(st.floats(0.2, 9.8), st.floats(0.2, 9.8), st.floats(-math.pi, math.pi)),
    st.sampled_from([2.0, 6.0, 20.0]),
)
def test_lidar_ranges_are_bounded_by_the_range_and_the_nearest_surface(
    circles, boxes, pose, max_range
):
    origin = np.array(pose)
    nearest = _surface_distance(origin, circles, boxes)
    assume(nearest > 1e-3)  # the origin lies in free space
    angles = ray_angles(90, 2 * math.pi)
    lidar = Lidar(angles, max_range, np.array(circles), np.array(boxes), ARENA)
    ranges = lidar.scan(origin[None])[0]
    assert ranges.shape == (90,)
    assert np.all(ranges <= max_range)
    assert np.all(ranges >= min(nearest, max_range) - 1e-9)
    directions = origin[2] + angles
    for r, angle in zip(ranges, directions):
        if r < max_range:  # a return lies on a surface
            hit = origin[:2] + r * np.array([math.cos(angle), math.sin(angle)])
            assert abs(_surface_distance(hit, circles, boxes)) < 1e-6
        # and nothing is crossed before it: the free segment stays outside every shape
        for t in np.linspace(0.0, min(r, max_range), 12)[:-1]:
            q = origin[:2] + t * np.array([math.cos(angle), math.sin(angle)])
            assert _surface_distance(q, circles, boxes) > -1e-9


@settings(max_examples=40, deadline=None)
@given(circles_st, st.floats(0.15, 0.4))
def test_lidar_ignores_the_body_around_its_origin_and_sees_another(circles, radius):
    # The scanning agent's own body (a circle around the origin) is invisible to its rays;
    # another agent's body 2 m ahead is seen along the heading.
    origin = np.array([5.0, 5.0, 0.3])
    assume(all(circle_distance(origin, c) > 0.05 for c in circles))
    other = origin[:2] + 2.0 * np.array([math.cos(0.3), math.sin(0.3)])
    assume(all(circle_distance(other, c) > radius + 0.05 for c in circles))
    angles = ray_angles(64, 2 * math.pi)
    lidar = Lidar(angles, 6.0, np.array(circles), np.zeros((0, 5)), ARENA)
    bodies = np.array([[origin[0], origin[1], 0.25], [other[0], other[1], radius]])
    with_bodies = lidar.scan(origin[None], bodies)[0]
    expected = lidar.scan(origin[None], bodies[1:])[0]
    np.testing.assert_array_equal(with_bodies, expected)
    forward = int(np.argmin(np.abs(angles)))
    assert with_bodies[forward] <= 2.0 - radius + 1e-9
