"""Tests for the constant-velocity / CTRV predictors and their error metrics."""

import re

import numpy as np
import pytest

from fa_marl.algos.predictors import (
    ctrv_predict,
    cv_predict,
    displacement_errors,
    errors_at_horizons,
    estimate_v_w,
)
from fa_marl.envs.geometry import wrap_angle

SPEED = 0.5  # m/s
RADIUS = 2.0  # m
TURN_RATE = SPEED / RADIUS  # 0.25 rad/s
HORIZONS = np.array([0.5, 1.0, 2.0])  # s


def circle_world(times, center, radius, turn_rate, phase):
    """Positions (T, 2) and headings (T,) of a walk around a circle, world frame.

    The walker is at polar angle ``phase + turn_rate * t`` about ``center``;
    positive ``turn_rate`` is counter-clockwise.
    """
    angle = phase + turn_rate * times
    xy = center + radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    heading = angle + np.sign(turn_rate) * np.pi / 2.0
    return xy, heading


def to_person_frame(xy, heading, origin, origin_heading):
    """Express world poses in the frame of a person at ``origin``/``origin_heading``."""
    c, s = np.cos(origin_heading), np.sin(origin_heading)
    d = xy - origin
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    return local, wrap_angle(heading - origin_heading)


def test_wrap_angle_range_and_boundaries():
    a = np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.1, 2 * np.pi - 0.1, -1e-300])
    expected = np.array([np.pi, np.pi, np.pi, np.pi, 0.1, -0.1, -1e-300])
    out = wrap_angle(a)
    assert np.all(out > -np.pi) and np.all(out <= np.pi)
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_straight_walk_cv_and_ctrv_exact():
    v = np.array([SPEED, SPEED])
    truth = np.zeros((2, HORIZONS.size, 3))
    truth[..., 0] = SPEED * HORIZONS
    cv = cv_predict(v, HORIZONS)
    ctrv = ctrv_predict(v, np.zeros(2), HORIZONS)
    assert cv.shape == ctrv.shape == (2, HORIZONS.size, 3)
    np.testing.assert_allclose(cv, truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ctrv, truth, rtol=0, atol=1e-9)


@pytest.mark.parametrize("turn_rate", [TURN_RATE, -TURN_RATE])
def test_circle_ctrv_exact_against_world_frame_arc(turn_rate):
    center, phase = np.array([3.0, -1.0]), 0.7
    radius = SPEED / abs(turn_rate)
    now_xy, now_heading = circle_world(np.array([0.0]), center, radius, turn_rate, phase)
    future_xy, future_heading = circle_world(HORIZONS, center, radius, turn_rate, phase)
    true_xy, true_theta = to_person_frame(future_xy, future_heading, now_xy[0], now_heading[0])

    pred = ctrv_predict(np.array([SPEED]), np.array([turn_rate]), HORIZONS)[0]
    np.testing.assert_allclose(pred[:, :2], true_xy, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pred[:, 2], true_theta, rtol=0, atol=1e-9)


def test_circle_cv_error_is_chord_arc_gap():
    # On the arc the person is a chord c = 2R sin(wt/2) away, in direction wt/2;
    # CV puts them at arc length s = v t straight ahead. Law of cosines:
    arc = SPEED * HORIZONS
    chord = 2.0 * RADIUS * np.sin(TURN_RATE * HORIZONS / 2.0)
    expected = np.sqrt(arc**2 + chord**2 - 2.0 * arc * chord * np.cos(TURN_RATE * HORIZONS / 2.0))

    truth = ctrv_predict(np.array([SPEED]), np.array([TURN_RATE]), HORIZONS)[..., :2]
    cv = cv_predict(np.array([SPEED]), HORIZONS)[..., :2]
    np.testing.assert_allclose(errors_at_horizons(cv, truth)[0], expected, rtol=1e-9, atol=1e-12)
    ade, fde = displacement_errors(cv, truth)
    np.testing.assert_allclose(ade, [expected.mean()], rtol=1e-9)
    np.testing.assert_allclose(fde, [expected[-1]], rtol=1e-9)


def test_ctrv_continuous_as_turn_rate_vanishes():
    # The genuine gap is theta = w t and y = v w t^2 / 2, at most 2e-8 here.
    v = np.full(2, SPEED)
    tiny = ctrv_predict(v, np.array([1e-8, -1e-8]), HORIZONS)
    straight = ctrv_predict(v, np.zeros(2), HORIZONS)
    assert np.all(np.isfinite(tiny))
    np.testing.assert_allclose(tiny, straight, rtol=0, atol=3e-8)


@pytest.mark.parametrize("w", [1e-4, 1.1e-6, 1e-6, 9e-7, 1e-10, -1e-6])
def test_ctrv_matches_small_turn_taylor_expansion(w):
    # Second-order expansion: x = v t (1 - (wt)^2 / 6), y = v w t^2 / 2 (+ O(w^3)).
    t = np.array([0.5, 2.0, 10.0])
    pred = ctrv_predict(np.array([SPEED]), np.array([w]), t)[0]
    np.testing.assert_allclose(pred[:, 0], SPEED * t * (1 - (w * t) ** 2 / 6), rtol=1e-12)
    np.testing.assert_allclose(pred[:, 1], SPEED * w * t**2 / 2, rtol=1e-6)
    np.testing.assert_allclose(pred[:, 2], w * t, rtol=1e-12)


def test_ctrv_heading_is_wrapped():
    pred = ctrv_predict(np.array([SPEED]), np.array([TURN_RATE]), np.array([16.0]))
    assert pred[0, 0, 2] == pytest.approx(4.0 - 2 * np.pi)


@pytest.mark.parametrize("turn_rate", [TURN_RATE, -TURN_RATE])
def test_estimate_v_w_on_circle(turn_rate):
    dt, k = 0.1, 5
    # Phase chosen so the heading wraps across +-pi between the two newest samples.
    phase = np.sign(turn_rate) * (np.pi / 2.0 - 0.0875)
    xy, heading = circle_world(np.arange(k) * dt, np.array([-4.0, 2.5]), RADIUS, turn_rate, phase)
    heading = wrap_angle(heading)
    assert abs(heading[-1] - heading[-2]) > np.pi  # the newest step really wraps

    v, w = estimate_v_w(xy[None], heading[None], dt)
    chord_speed = 2.0 * RADIUS * np.sin(TURN_RATE * dt / 2.0) / dt
    assert v.shape == w.shape == (1,)
    assert abs(v[0] - SPEED) <= SPEED - chord_speed + 1e-12
    assert v[0] == pytest.approx(chord_speed, rel=1e-12)
    assert w[0] == pytest.approx(turn_rate, rel=1e-9)


def test_estimate_v_w_uses_only_newest_pair():
    positions = np.array([[[0.0, 0.0], [10.0, 0.0], [10.0, 0.3], [10.4, 0.3]]])
    headings = np.array([[2.0, -1.0, 0.0, 0.05]])
    v, w = estimate_v_w(positions, headings, 0.2)
    np.testing.assert_allclose(v, [2.0])
    np.testing.assert_allclose(w, [0.25])


def test_displacement_errors_hand_example():
    pred = np.zeros((2, 3, 2))
    true = np.zeros((2, 3, 2))
    true[0] = [[3.0, 4.0], [0.0, 1.0], [6.0, 8.0]]  # errors 5, 1, 10
    pred[1] = true[1] = [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]  # perfect
    np.testing.assert_allclose(errors_at_horizons(pred, true), [[5.0, 1.0, 10.0], [0.0, 0.0, 0.0]])
    ade, fde = displacement_errors(pred, true)
    np.testing.assert_allclose(ade, [16.0 / 3.0, 0.0])
    np.testing.assert_allclose(fde, [10.0, 0.0])


ONE = np.ones(1)
GOOD_H = np.array([1.0])
XY = np.zeros((1, 2, 2))
HIST = np.zeros((1, 3, 2))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: cv_predict(np.ones((2, 1)), GOOD_H), r"v must have shape \(N,\)"),
        (lambda: cv_predict(ONE, np.ones((1, 1))), r"horizons must have shape \(H,\)"),
        (lambda: cv_predict(ONE, np.array([1.0, -0.5])), r"horizons must be >= 0"),
        (lambda: cv_predict(np.array([np.nan]), GOOD_H), r"v contains NaN"),
        (lambda: ctrv_predict(ONE, np.ones(2), GOOD_H), r"w must have shape \(1,\)"),
        (lambda: ctrv_predict(ONE, ONE, np.array([np.nan])), r"horizons contains NaN"),
        (
            lambda: errors_at_horizons(np.zeros((1, 2, 3)), XY),
            r"pred_xy must have shape",
        ),
        (
            lambda: errors_at_horizons(XY, np.zeros((1, 3, 2))),
            r"true_xy must have shape",
        ),
        (
            lambda: displacement_errors(np.zeros((1, 0, 2)), np.zeros((1, 0, 2))),
            r"H >= 1",
        ),
        (
            lambda: displacement_errors(XY, np.full((1, 2, 2), np.nan)),
            r"true_xy contains NaN",
        ),
        (lambda: estimate_v_w(np.zeros((1, 1, 2)), np.zeros((1, 1)), 0.1), r"K >= 2"),
        (
            lambda: estimate_v_w(np.zeros((3, 2)), np.zeros((1, 3)), 0.1),
            r"positions must",
        ),
        (
            lambda: estimate_v_w(HIST, np.zeros((1, 2)), 0.1),
            r"headings must have shape",
        ),
        (lambda: estimate_v_w(HIST, np.zeros((1, 3)), 0.0), r"dt must be a positive"),
        (lambda: estimate_v_w(HIST, np.zeros((1, 3)), np.nan), r"dt contains NaN"),
    ],
)
def test_bad_inputs_raise_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: displacement_errors(np.zeros((1, 0, 2)), np.zeros((1, 0, 2))),
            "pred_xy and true_xy need at least one horizon (H >= 1)",
        ),
        (
            lambda: errors_at_horizons(np.full((1, 2, 2), np.inf), XY),
            "pred_xy contains NaN or infinite values",
        ),
        (
            lambda: estimate_v_w(np.full((1, 3, 2), np.nan), np.zeros((1, 3)), 0.1),
            "positions contains NaN or infinite values",
        ),
        (
            lambda: estimate_v_w(HIST, np.array([[0.0, np.nan, 0.0]]), 0.1),
            "headings contains NaN or infinite values",
        ),
        (
            lambda: estimate_v_w(HIST, np.zeros((1, 2)), 0.1),
            "headings must have shape (N, K) = (1, 3) to match positions, got (1, 2)",
        ),
    ],
)
def test_bad_input_messages_name_the_argument_exactly(call, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        call()


def test_estimate_v_w_accepts_the_shortest_history_of_two_samples():
    v, w = estimate_v_w(np.array([[[1.0, 2.0], [1.3, 2.4]]]), np.array([[0.5, 0.4]]), 0.5)
    np.testing.assert_allclose(v, [1.0])
    np.testing.assert_allclose(w, [-0.2])
