"""Compiled (numba) inner loops of the lidar and the planner's clearance queries.

At these sizes (2 agents x 64 rays x a dozen primitives; a few hundred planner queries x a
few dozen lidar points) numpy spends most of a call on per-operation overhead and on
temporaries; a loop compiled by numba does the same arithmetic once per element. Each
kernel performs exactly the floating-point operations of the numpy code it replaces, in the
same order (the sines and cosines stay numpy's, computed by the callers), so results are
bit-for-bit those of ``Lidar`` and ``ObstacleGeometry.clearance`` (``tests/test_kernels.py``
checks them against the numpy formulas). Compiled once per machine and cached beside the
module (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always", error_model="numpy")
def _np_min(a: float, b: float) -> float:
    """``np.minimum`` of two floats: NaN if either is NaN."""
    return a if (a < b or a != a) else b


@njit(cache=True, inline="always", error_model="numpy")
def _np_max(a: float, b: float) -> float:
    """``np.maximum`` of two floats: NaN if either is NaN."""
    return a if (a > b or a != a) else b


@njit(cache=True, error_model="numpy")
def scan_scenes(
    ox: np.ndarray,
    oy: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    circles: np.ndarray,
    circle_start: np.ndarray,
    boxes: np.ndarray,
    box_start: np.ndarray,
    n_walls: int,
    max_range: float,
    out: np.ndarray,
) -> None:
    """Ranges (N, A, R) into ``out`` from the A origins (ox, oy) (N, A) of each of N scenes
    along their rays (dx, dy) (N, A, R), capped at ``max_range``; world frame, m.

    Scene i's circles are rows ``circle_start[i]:circle_start[i + 1]`` of ``circles`` (C, 3)
    x, y, radius (a circle around an origin is invisible to it); its boxes the rows
    ``box_start[i]:box_start[i + 1]`` of ``boxes`` (B, 6) centre x, y, cos and sin of the
    angle, half width, half height, whose first ``n_walls`` (0 or 1) is the arena: its walls
    are hit where a ray leaves it. The formulas of ``Lidar``'s numpy version.
    """
    n_scenes, n_agents, n_rays = dx.shape
    for i in range(n_scenes):
        c0, c1 = circle_start[i], circle_start[i + 1]
        b0, b1 = box_start[i], box_start[i + 1]
        for a in range(n_agents):
            x0, y0 = ox[i, a], oy[i, a]
            for r in range(n_rays):
                out[i, a, r] = _cast(
                    x0,
                    y0,
                    dx[i, a, r],
                    dy[i, a, r],
                    circles,
                    c0,
                    c1,
                    boxes,
                    b0,
                    b1,
                    n_walls,
                    max_range,
                )


@njit(cache=True, inline="always", error_model="numpy")
def _cast(x0, y0, ddx, ddy, circles, c0, c1, boxes, b0, b1, n_walls, max_range) -> float:
    """One ray's range: the first circle or box surface it crosses (``scan_scenes``)."""
    best = max_range
    for k in range(c0, c1):
        fx = x0 - circles[k, 0]
        fy = y0 - circles[k, 1]
        outside = fx * fx + fy * fy - circles[k, 2] * circles[k, 2]
        if not outside > 0.0:
            continue
        b = ddx * fx + ddy * fy
        disc = b * b - outside
        if not disc >= 0.0:
            continue
        t = -(b + math.sqrt(disc))
        if t >= 0.0 and t < best:
            best = t
    for k in range(b0, b1):
        c, s = boxes[k, 2], boxes[k, 3]
        rx = x0 - boxes[k, 0]
        ry = y0 - boxes[k, 1]
        bx = rx * c + ry * s
        by = ry * c - rx * s
        inv_x = 1.0 / (ddx * c + ddy * s)
        inv_y = 1.0 / (ddy * c - ddx * s)
        hx, hy = boxes[k, 4], boxes[k, 5]
        tx1, tx2 = (-hx - bx) * inv_x, (hx - bx) * inv_x
        ty1, ty2 = (-hy - by) * inv_y, (hy - by) * inv_y
        near = _np_max(_np_min(tx1, tx2), _np_min(ty1, ty2))
        far = _np_min(_np_max(tx1, tx2), _np_max(ty1, ty2))
        if k - b0 < n_walls:
            hit = far
        elif _np_min(far - near, near) >= 0.0:
            hit = near
        else:
            continue
        if hit < best:
            best = hit
    return best


@njit(cache=True, error_model="numpy")
def point_cloud_min_square(
    qx: np.ndarray, qy: np.ndarray, px: np.ndarray, py: np.ndarray, counts: np.ndarray
) -> np.ndarray:
    """Smallest squared distance (B, Q) from each query (qx, qy) (B, Q) to the first
    ``counts[b]`` points (px, py) (B, P) of its row; inf where a row has none.

    ``(qx - px)^2 + (qy - py)^2`` as ``ObstacleGeometry.clearance`` forms it for a point cloud
    (take the square root of the result).
    """
    n_rows, n_queries = qx.shape
    out = np.full((n_rows, n_queries), np.inf)
    for b in range(n_rows):
        best = out[b]
        for p in range(counts[b]):  # queries innermost: independent, so the loop vectorises
            x, y = px[b, p], py[b, p]
            for q in range(n_queries):
                ex = qx[b, q] - x
                ey = qy[b, q] - y
                d = ex * ex + ey * ey
                best[q] = d if d < best[q] else best[q]
    return out
