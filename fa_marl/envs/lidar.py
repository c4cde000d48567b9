"""A vectorised, analytic 2D lidar.

Rays start at each agent's centre and stop at the first circle or segment they cross, or at
``max_range``. Everything is closed-form numpy over (agents x rays x primitives) arrays: at
64 rays and ten obstacles this is several times cheaper than casting ray by ray with pymunk's
``segment_query_first``, and agrees with it to 1e-6 m (``tests/test_lidar.py``).
"""

from __future__ import annotations

import numpy as np
import pymunk

from fa_marl.envs.geometry import ObstacleGeometry


def ray_angles(n_rays: int, fov: float) -> np.ndarray:
    """Ray directions (n_rays,) in the agent's frame, rad, centred on its heading.

    A full circle (fov = 2 pi) has no duplicated ray at +-pi.
    """
    if np.isclose(fov, 2 * np.pi):
        return -np.pi + 2 * np.pi * np.arange(n_rays) / n_rays
    if n_rays == 1:
        return np.zeros(1)
    return np.linspace(-fov / 2, fov / 2, n_rays)


class Lidar:
    """Casts every agent's rays against one episode's scene.

    Static obstacles (cylinders, boxes, the square arena's walls) are prepared once; moving
    circles (the agents' bodies, moving obstacles) are passed at each scan. Arrays are laid
    out (primitive, agent, ray): at these sizes numpy's per-call cost, not arithmetic,
    dominates, and reductions over a leading axis are the cheap ones.
    """

    def __init__(
        self,
        angles: np.ndarray,
        max_range: float,
        circles: np.ndarray,
        boxes: np.ndarray,
        arena_size: float | None = None,
    ) -> None:
        """angles: (R,) ray directions in the agent's frame, rad. circles: (C, 3) x, y,
        radius. boxes: (B, 5) centre x, y, width, height, angle; all world frame, m.
        ``arena_size``: the walls of the square [0, arena_size]^2 (origins must lie inside)."""
        self.angles = np.asarray(angles, float)
        self.max_range = float(max_range)
        self.circles = np.asarray(circles, float).reshape(-1, 3)
        boxes = np.asarray(boxes, float).reshape(-1, 5)
        self.has_arena = arena_size is not None
        if self.has_arena:
            half = arena_size / 2
            boxes = np.concatenate(([[half, half, arena_size, arena_size, 0.0]], boxes))
        self._box_centre = boxes[:, :2]
        self._box_cos = np.cos(boxes[:, 4])[:, None]
        self._box_sin = np.sin(boxes[:, 4])[:, None]
        self._box_half = (boxes[:, 2:4] / 2)[:, None, None, :]

    def scan(self, poses: np.ndarray, moving_circles: np.ndarray | None = None) -> np.ndarray:
        """Ranges (A, R), m, from each pose (A, 3) along its rays, capped at max_range.

        A shape that contains a ray's origin (the agent's own body) is invisible to it.
        """
        circles = self.circles
        if moving_circles is not None and len(moving_circles):
            circles = np.concatenate((circles, moving_circles))
        directions = poses[:, 2:3] + self.angles
        dx = np.cos(directions)
        dy = np.sin(directions)
        origins = poses[:, :2]
        best = np.full(directions.shape, self.max_range)
        with np.errstate(divide="ignore", invalid="ignore"):
            if len(circles):
                np.fmin(best, _circle_hits(origins, dx, dy, circles), out=best)
            if len(self._box_centre):
                np.fmin(best, self._box_hits(origins, dx, dy), out=best)
        return best

    def _box_hits(self, origins, dx, dy) -> np.ndarray:
        """Slab method in each box's own frame: a ray enters a box where it has entered both
        its x slab and its y slab, and leaves it where it leaves the first of them. Every
        origin is inside the arena (box 0): its walls are hit where the ray leaves it."""
        c, s = self._box_cos, self._box_sin  # (B, 1)
        rx = origins[:, 0] - self._box_centre[:, 0, None]  # (B, A)
        ry = origins[:, 1] - self._box_centre[:, 1, None]
        ox = (rx * c + ry * s)[:, :, None]  # origin in the box frame, (B, A, 1)
        oy = (ry * c - rx * s)[:, :, None]
        c, s = c[:, :, None], s[:, :, None]
        inv_x = 1.0 / (dx * c + dy * s)  # (B, A, R): 1 / ray direction in the box frame
        inv_y = 1.0 / (dy * c - dx * s)
        hx, hy = self._box_half[..., 0], self._box_half[..., 1]
        tx1, tx2 = (-hx - ox) * inv_x, (hx - ox) * inv_x
        ty1, ty2 = (-hy - oy) * inv_y, (hy - oy) * inv_y
        near = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
        far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        hits = _keep_nonnegative(near, np.minimum(far - near, near))
        if self.has_arena:
            hits[0] = far[0]
        return np.fmin.reduce(hits, axis=0)


def _keep_nonnegative(t: np.ndarray, condition: np.ndarray) -> np.ndarray:
    """``t`` where ``condition >= 0``, NaN elsewhere (NaN-ignoring fmin then skips it).

    Cheaper than ``np.where``: sqrt of a negative number is NaN, and 0 * NaN stays NaN.
    """
    return t + 0.0 * np.sqrt(condition)


def _circle_hits(origins, dx, dy, circles) -> np.ndarray:
    fx = (origins[:, 0] - circles[:, 0, None])[:, :, None]  # origin - centre, (C, A, 1)
    fy = (origins[:, 1] - circles[:, 1, None])[:, :, None]
    outside = fx * fx + fy * fy - (circles[:, 2] ** 2)[:, None, None]  # > 0: origin outside
    outside[outside <= 0] = -np.inf  # a circle around the origin: no real root below
    b = dx * fx + dy * fy  # (C, A, R)
    t = -(b + np.sqrt(b * b - outside))  # NaN where the ray misses
    return np.fmin.reduce(_keep_nonnegative(t, t), axis=0)


def cast_rays_pymunk(
    space: pymunk.Space,
    origin: np.ndarray,
    directions: np.ndarray,
    max_range: float,
    shape_filter: pymunk.ShapeFilter,
) -> np.ndarray:
    """The reference: one ``segment_query_first`` per ray (R,), metres, capped at max_range.

    ``shape_filter`` should exclude the casting agent's own shape (its group).
    """
    out = np.full(len(directions), float(max_range))
    ox, oy = float(origin[0]), float(origin[1])
    for i, angle in enumerate(directions):
        end = (ox + max_range * np.cos(angle), oy + max_range * np.sin(angle))
        hit = space.segment_query_first((ox, oy), end, 0.0, shape_filter)
        if hit is not None:
            out[i] = hit.alpha * max_range
    return out


def lidar_points(ranges: np.ndarray, angles: np.ndarray, max_range: float, reach: float):
    """Lidar returns (R,) as obstacle points in the sensor's frame, within ``reach`` m.

    Rays that saw nothing (range = max_range) give no point.
    """
    keep = (ranges < max_range - 1e-9) & (ranges < reach)
    r, a = ranges[keep], angles[keep]
    points = np.zeros((len(r), 3))  # circles of radius 0
    points[:, 0] = r * np.cos(a)
    points[:, 1] = r * np.sin(a)
    return ObstacleGeometry(points, np.zeros((0, 4)))
