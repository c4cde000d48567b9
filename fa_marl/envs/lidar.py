"""A vectorised, analytic 2D lidar.

Rays start at each agent's centre and stop at the first circle or segment they cross, or at
``max_range``. Every ray is solved in closed form against every primitive in one compiled
loop (``fa_marl.envs.kernels.scan_scenes``): at 64 rays and ten obstacles this is about 40x
cheaper than casting ray by ray with pymunk's ``segment_query_first``, and agrees with it to
1e-6 m (``tests/test_lidar.py``).
"""

from __future__ import annotations

import numpy as np
import pymunk

from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.kernels import box_rows, lidar_point_rows, scan_poses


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
    circles (the agents' bodies, moving obstacles) are passed at each scan.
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
        self._n_walls = int(arena_size is not None)  #: the arena, as box 0, or none
        if self._n_walls:
            half = arena_size / 2
            boxes = np.concatenate(([[half, half, arena_size, arena_size, 0.0]], boxes))
        self._boxes = box_rows(boxes)
        self._box_start = np.array([0, len(boxes)])

    def scan(self, poses: np.ndarray, moving_circles: np.ndarray | None = None) -> np.ndarray:
        """Ranges (A, R), m, from each pose (A, 3) along its rays, capped at max_range.

        A shape that contains a ray's origin (the agent's own body) is invisible to it.
        """
        if moving_circles is None:
            moving_circles = np.zeros((0, 3))
        return scan_poses(
            np.asarray(poses, float),
            self.angles,
            self.circles,
            np.asarray(moving_circles, float).reshape(-1, 3),
            self._boxes,
            self._box_start,
            self._n_walls,
            self.max_range,
        )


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
    points = lidar_point_rows(np.asarray(ranges, float), angles, float(max_range), float(reach))
    return ObstacleGeometry(points, np.zeros((0, 4)))
