"""Compiled per-step bookkeeping of the single env: both agents' observations, the pose
history and the route progress, each one call where numpy took a dozen (numpy's
per-operation overhead was a third of a velocity-action step).

Each kernel performs the floating-point operations of the numpy code it replaced, in the
same order, so episodes are bit for bit what they were (``tests/test_step_kernels.py``
checks them against those numpy formulas, written out there). Frames: ``to_frame``'s
rotation is a matrix product, which numpy hands to OpenBLAS, whose kernels on a machine
with fused multiply-add compute each entry ``x m0 + y m1`` as ``fma(y, m1, x m0)`` into an
accumulator that starts at +0 (so a zero entry is never -0); ``in_frame`` computes exactly
that (``fma``: LLVM's ``llvm.fma``, correctly rounded on any machine). Where OpenBLAS does
not fuse, the two differ in the last bit. Sines and cosines are the C library's, as in the
planner's kernels (``fa_marl.envs.kernels``).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from numba import config as numba_config
from numba import njit, types
from numba.extending import intrinsic

if numba_config.DISABLE_JIT:  # the kernels run as Python (coverage, mutation testing)

    def fma(a: float, b: float, c: float) -> float:
        """a * b + c, rounded once."""
        return float(Fraction(a) * Fraction(b) + Fraction(c))

else:

    @intrinsic
    def fma(typingctx, a, b, c):
        """a * b + c, rounded once (LLVM's ``llvm.fma.f64``)."""

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return types.float64(types.float64, types.float64, types.float64), codegen


@njit(cache=True, inline="always", error_model="numpy")
def in_frame(x: float, y: float, px: float, py: float, c: float, s: float):
    """The world point (x, y) in the frame at (px, py) with heading cos c, sin s (m):
    ``to_frame``'s arithmetic."""
    dx, dy = x - px, y - py
    return fma(dy, s, dx * c) + 0.0, fma(dy, c, dx * -s) + 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _unit(value: float) -> np.float32:
    """As float32, clipped to [-1, 1] (NaN stays NaN)."""
    v = np.float32(value)
    if v > 1.0:
        return np.float32(1.0)
    if v < -1.0:
        return np.float32(-1.0)
    return v


@njit(cache=True, error_model="numpy")
def observe(
    poses: np.ndarray,
    history: np.ndarray,
    velocity: np.ndarray,
    velocity_scale: np.ndarray,
    lidar: np.ndarray,
    lidar_range: float,
    prev_action: np.ndarray,
    guidance: np.ndarray,
    position_scale: float,
    rel_heading: float,
):
    """robot_0's and human_0's observations (float32), laid out as
    ``fa_marl.envs.observation``'s ``robot_layout`` and ``human_layout``.

    poses: (2, 3) x, y, heading (m, rad) of robot and person now; the person's is the
    frame. history: (2, k, 3) past poses, oldest first. velocity, velocity_scale: (2, 2)
    measured (v, w) and the agents' limits. lidar: (2, R) ranges, m. prev_action: (2,)
    float32. guidance: (n, 2) route points, world frame, m. rel_heading: the robot's heading
    in the person's frame, rad, in [-pi, pi).
    """
    k = history.shape[1]
    n_rays = lidar.shape[1]
    px, py, heading = poses[1, 0], poses[1, 1], poses[1, 2]
    c, s = math.cos(heading), math.sin(heading)
    robot = np.empty(4 * k + 7 + n_rays, np.float32)
    # histories in the person's frame, then both velocities: clipped to [-1, 1]
    for a in range(2):
        for j in range(k):
            x, y = in_frame(history[a, j, 0], history[a, j, 1], px, py, c, s)
            robot[2 * (a * k + j)] = _unit(x / position_scale)
            robot[2 * (a * k + j) + 1] = _unit(y / position_scale)
    for a in range(2):
        for m in range(2):
            robot[4 * k + 2 * a + m] = _unit(velocity[a, m] / velocity_scale[a, m])
    robot[4 * k + 4] = rel_heading / math.pi
    robot[4 * k + 5] = prev_action[0]
    robot[4 * k + 6] = prev_action[1]
    for r in range(n_rays):
        robot[4 * k + 7 + r] = lidar[0, r] / lidar_range
    # human_0: its lidar; then clipped: the route guidance and the robot's position in its
    # frame, the robot's relative heading as (sin, cos), its own velocity
    n = guidance.shape[0]
    human = np.empty(n_rays + 2 * n + 6, np.float32)
    for r in range(n_rays):
        human[r] = lidar[1, r] / lidar_range
    for g in range(n + 1):
        if g < n:
            x, y = in_frame(guidance[g, 0], guidance[g, 1], px, py, c, s)
        else:
            x, y = in_frame(poses[0, 0], poses[0, 1], px, py, c, s)
        human[n_rays + 2 * g] = _unit(x / position_scale)
        human[n_rays + 2 * g + 1] = _unit(y / position_scale)
    human[n_rays + 2 * n + 2] = _unit(math.sin(rel_heading))
    human[n_rays + 2 * n + 3] = _unit(math.cos(rel_heading))
    for m in range(2):
        human[n_rays + 2 * n + 4 + m] = _unit(velocity[1, m] / velocity_scale[1, m])
    return robot, human


@njit(cache=True, error_model="numpy")
def guidance_points(route: np.ndarray, index: int, offsets: np.ndarray) -> np.ndarray:
    """The route points (n, 2) ``offsets`` (n,) ahead of route index ``index``, the last
    point where they run past the end."""
    out = np.empty((offsets.shape[0], 2))
    last = route.shape[0] - 1
    for g in range(offsets.shape[0]):
        i = min(index + offsets[g], last)
        out[g, 0], out[g, 1] = route[i, 0], route[i, 1]
    return out


@njit(cache=True, error_model="numpy")
def nearest_route_index(route: np.ndarray, start: int, window: int, x: float, y: float) -> int:
    """The index of the route point (of ``route[start:start + window]``) nearest (x, y);
    the first of equals (``argmin`` of the squared distances; no NaN expected)."""
    best_index, best = start, np.inf
    for i in range(start, min(start + window, route.shape[0])):
        dx, dy = route[i, 0] - x, route[i, 1] - y
        d = dx * dx + dy * dy
        if d < best:
            best_index, best = i, d
    return best_index


@njit(cache=True, error_model="numpy")
def record_pose(history: np.ndarray, times: np.ndarray, poses: np.ndarray, t: float) -> None:
    """Shift the (2, k, 3) pose history and its (k,) times one slot toward the oldest and
    put the (2, 3) poses at time t (s) last, in place."""
    k = times.shape[0]
    for j in range(k - 1):
        times[j] = times[j + 1]
        for a in range(2):
            for m in range(3):
                history[a, j, m] = history[a, j + 1, m]
    times[k - 1] = t
    for a in range(2):
        for m in range(3):
            history[a, k - 1, m] = poses[a, m]


# -- the batched env's: the kernels above for each of N envs -------------------------------
@njit(cache=True, error_model="numpy")
def observe_envs(
    poses: np.ndarray,
    history: np.ndarray,
    velocity: np.ndarray,
    velocity_scale: np.ndarray,
    lidar: np.ndarray,
    lidar_range: float,
    prev_action: np.ndarray,
    guidance: np.ndarray,
    position_scale: float,
    rel_heading: np.ndarray,
    robot: np.ndarray,
    human: np.ndarray,
) -> None:
    """``observe`` for each of N envs into the rows of ``robot`` and ``human`` (N, size),
    float32. Each argument is ``observe``'s with a leading env axis (N), except
    ``velocity_scale`` (2, 2), shared, and the scales."""
    for i in range(poses.shape[0]):
        robot_row, human_row = observe(
            poses[i],
            history[i],
            velocity[i],
            velocity_scale,
            lidar[i],
            lidar_range,
            prev_action[i],
            guidance[i],
            position_scale,
            rel_heading[i],
        )
        robot[i] = robot_row
        human[i] = human_row


@njit(cache=True, error_model="numpy")
def guidance_envs(
    routes: np.ndarray, route_last: np.ndarray, index: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """``guidance_points`` (N, n, 2) of N envs: env i's route is ``routes[i, :route_last[i]
    + 1]`` (routes (N, L, 2), padded), its route index ``index[i]``."""
    out = np.empty((routes.shape[0], offsets.shape[0], 2))
    for i in range(routes.shape[0]):
        out[i] = guidance_points(routes[i, : route_last[i] + 1], index[i], offsets)
    return out


@njit(cache=True, error_model="numpy")
def nearest_route_indices(
    routes: np.ndarray, route_last: np.ndarray, start: np.ndarray, window: int, points: np.ndarray
) -> np.ndarray:
    """``nearest_route_index`` (N,) of N envs' points (N, 2); routes as ``guidance_envs``'s,
    ``start`` (N,) each env's route index."""
    out = np.empty(routes.shape[0], np.intp)
    for i in range(routes.shape[0]):
        out[i] = nearest_route_index(
            routes[i, : route_last[i] + 1], start[i], window, points[i, 0], points[i, 1]
        )
    return out
