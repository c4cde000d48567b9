"""Baseline predictors of a walking person's future pose, and their error metrics.

Units are metres, radians and seconds throughout.

Predicted poses are expressed in the person's CURRENT frame: the origin is the
person's current position, the x axis points along the current heading and the
y axis points to the person's left. A pose is ``(x, y, theta)`` where ``theta``
is the heading relative to the current heading, wrapped to ``(-pi, pi]``.

Array shapes use ``N`` for samples (people), ``H`` for prediction horizons and
``K`` for history length.
"""

import numpy as np

from fa_marl.envs.geometry import wrap_angle


def cv_predict(v, horizons):
    """Constant-velocity prediction: the person keeps walking straight ahead.

    Args:
        v: linear speed along the current heading (m/s), shape (N,).
        horizons: look-ahead times (s), shape (H,), each >= 0.

    Returns:
        Poses in the person's current frame, shape (N, H, 3):
        ``x = v * t``, ``y = 0``, ``theta = 0``.
    """
    v = _vector(v, "v")
    t = _horizons(horizons)
    poses = np.zeros((v.shape[0], t.shape[0], 3))
    poses[..., 0] = v[:, None] * t[None, :]
    return poses


def ctrv_predict(v, w, horizons):
    """Constant turn rate and velocity prediction: the person walks an arc.

    The exact arc is ``x = v/w sin(w t)``, ``y = v/w (1 - cos(w t))``,
    ``theta = w t``. It is evaluated in the algebraically identical form
    ``x = v t sinc(w t)``, ``y = v t sin(w t / 2) sinc(w t / 2)`` with
    ``sinc(a) = sin(a) / a`` and ``sinc(0) = 1``. This never divides by ``w``, is
    smooth in ``w`` and equals the straight-line prediction exactly at ``w = 0``,
    so no small-``w`` threshold or special case is needed.

    Args:
        v: linear speed along the current heading (m/s), shape (N,).
        w: turn rate, positive counter-clockwise (rad/s), shape (N,).
        horizons: look-ahead times (s), shape (H,), each >= 0.

    Returns:
        Poses in the person's current frame, shape (N, H, 3).
    """
    v = _vector(v, "v")
    w = _vector(w, "w", length=v.shape[0])
    t = _horizons(horizons)[None, :]
    turn = w[:, None] * t
    dist = v[:, None] * t
    poses = np.empty((v.shape[0], t.shape[1], 3))
    poses[..., 0] = dist * _sinc(turn)
    poses[..., 1] = dist * np.sin(turn / 2.0) * _sinc(turn / 2.0)
    poses[..., 2] = wrap_angle(turn)
    return poses


def errors_at_horizons(pred_xy, true_xy):
    """Euclidean position error (m) at every horizon.

    Args:
        pred_xy: predicted positions, shape (N, H, 2).
        true_xy: true positions in the same frame, shape (N, H, 2).

    Returns:
        Errors, shape (N, H).
    """
    pred_xy, true_xy = _paired_xy(pred_xy, true_xy)
    return np.linalg.norm(pred_xy - true_xy, axis=-1)


def displacement_errors(pred_xy, true_xy):
    """Average and final displacement errors (m) per sample.

    Args:
        pred_xy: predicted positions, shape (N, H, 2) with H >= 1.
        true_xy: true positions in the same frame, shape (N, H, 2).

    Returns:
        ``(ade, fde)``, each shape (N,): ADE is the mean Euclidean error over the
        horizons, FDE is the Euclidean error at the last horizon.
    """
    errors = errors_at_horizons(pred_xy, true_xy)
    if errors.shape[1] == 0:
        raise ValueError("pred_xy and true_xy need at least one horizon (H >= 1)")
    return errors.mean(axis=1), errors[:, -1]


def estimate_v_w(positions, headings, dt):
    """Estimate speed and turn rate from an observed history.

    This is a backward finite difference on the two newest samples only:
    ``v = |p[-1] - p[-2]| / dt`` and ``w = wrap(h[-1] - h[-2]) / dt``. On a
    curved path ``v`` is the chord speed, slightly below the arc speed, and a
    true turn of more than ``pi`` per step aliases into ``(-pi, pi]``.

    Args:
        positions: world-frame positions (m), oldest to newest, shape (N, K, 2)
            with K >= 2.
        headings: world-frame headings (rad), oldest to newest, shape (N, K).
        dt: sample spacing (s), a positive scalar.

    Returns:
        ``(v, w)``: speed (m/s, >= 0) and turn rate (rad/s, positive
        counter-clockwise), each shape (N,).
    """
    positions = _finite(positions, "positions")
    headings = _finite(headings, "headings")
    if positions.ndim != 3 or positions.shape[1] < 2 or positions.shape[2] != 2:
        raise ValueError(f"positions must have shape (N, K, 2) with K >= 2, got {positions.shape}")
    if headings.shape != positions.shape[:2]:
        raise ValueError(
            f"headings must have shape (N, K) = {positions.shape[:2]} to match "
            f"positions, got {headings.shape}"
        )
    dt = _finite(dt, "dt")
    if dt.ndim != 0 or dt <= 0.0:
        raise ValueError(f"dt must be a positive scalar in seconds, got {dt}")
    step = positions[:, -1] - positions[:, -2]
    v = np.linalg.norm(step, axis=-1) / dt
    w = wrap_angle(headings[:, -1] - headings[:, -2]) / dt
    return v, w


def interpolate_track(poses: np.ndarray, horizons: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses (T, 3) at ``times`` from poses (H, 3) at ``horizons`` and (0, 0, 0) at 0 s:
    linear in x, y and the unwrapped heading; past the last horizon the position continues at
    the last segment's velocity and the heading stays (a turn rate held for seconds would
    swing a goal set in the person's frame around a person who walks straight)."""
    knots = np.concatenate(([0.0], horizons))
    stack = np.concatenate((np.zeros((1, 3)), poses))
    stack[:, 2] = np.unwrap(stack[:, 2])
    out = np.empty((len(times), 3))
    for j in range(3):
        out[:, j] = np.interp(times, knots, stack[:, j])
    late = times > knots[-1]
    if late.any():
        rate = (stack[-1] - stack[-2]) / (knots[-1] - knots[-2])
        rate[2] = 0.0
        out[late] = stack[-1] + np.outer(times[late] - knots[-1], rate)
    return out


def _sinc(a):
    """Unnormalised sinc, ``sin(a) / a`` with value 1 at ``a = 0``."""
    return np.sinc(a / np.pi)


def _finite(x, name):
    """Convert ``x`` to a float array, rejecting NaN and infinite entries."""
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _vector(x, name, length=None):
    """Validate a finite 1-D array of shape (N,), or (length,) when given."""
    arr = _finite(x, name)
    if arr.ndim != 1:
        raise ValueError(f"{name} must have shape (N,), got {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise ValueError(f"{name} must have shape ({length},) to match v, got {arr.shape}")
    return arr


def _horizons(horizons):
    """Validate look-ahead times: finite, shape (H,), all >= 0 seconds."""
    arr = _finite(horizons, "horizons")
    if arr.ndim != 1:
        raise ValueError(f"horizons must have shape (H,), got {arr.shape}")
    if np.any(arr < 0.0):
        raise ValueError(f"horizons must be >= 0 seconds, got {arr}")
    return arr


def _paired_xy(pred_xy, true_xy):
    """Validate two finite position arrays of the same shape (N, H, 2)."""
    pred_xy = _finite(pred_xy, "pred_xy")
    true_xy = _finite(true_xy, "true_xy")
    if pred_xy.ndim != 3 or pred_xy.shape[2] != 2:
        raise ValueError(f"pred_xy must have shape (N, H, 2), got {pred_xy.shape}")
    if true_xy.shape != pred_xy.shape:
        raise ValueError(
            f"true_xy must have shape (N, H, 2) = {pred_xy.shape} to match pred_xy, "
            f"got {true_xy.shape}"
        )
    return pred_xy, true_xy
