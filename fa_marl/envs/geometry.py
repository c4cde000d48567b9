"""Planar frames and obstacle geometry shared by the world, the sensors and the planner.

A pose is ``(x, y, theta)`` in metres and radians. "Frame of pose p" means: origin at p's
position, x axis along p's heading, y axis to its left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fa_marl.envs.kernels import point_cloud_min_square


def wrap_angle(a):
    """Wrap angles (radians) to the interval ``(-pi, pi]`` (the range of ``atan2``).

    Accepts a scalar or an array of any shape; returns a float array of the same shape (a
    0-d array for scalar input). Angles already in range are returned unchanged, so small
    angles keep full relative precision.
    """
    a = np.asarray(a, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # np.mod can round up to exactly 2*pi for tiny negative inputs, giving -pi.
    wrapped = np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)
    return np.where((a > -np.pi) & (a <= np.pi), a, wrapped)


def to_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World-frame points (..., 2) expressed in the frame of ``pose`` (x, y, theta)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return (points - pose[:2]) @ np.array([[c, -s], [s, c]])


def from_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points (..., 2) given in the frame of ``pose``, expressed in the world frame."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + pose[:2]


def box_corners(cx: float, cy: float, width: float, height: float, angle: float) -> np.ndarray:
    """The 4 corners (4, 2) of a box centred at (cx, cy), world frame, counter-clockwise."""
    half = np.array([[-width, -height], [width, -height], [width, height], [-width, height]]) / 2
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return half @ rot.T + np.array([cx, cy])


def polygon_edges(corners: np.ndarray) -> np.ndarray:
    """Closed polygon (N, 2) -> its edges as segments (N, 4): x0, y0, x1, y1."""
    return np.concatenate((corners, np.roll(corners, -1, axis=0)), axis=1)


@dataclass
class ObstacleGeometry:
    """Obstacles as primitives the sensors and planner understand, in one frame.

    circles: (C, 3) centre x, y and radius (m). segments: (S, 4) x0, y0, x1, y1 (m): box
    edges and the arena's walls.
    """

    circles: np.ndarray
    segments: np.ndarray

    def is_point_cloud(self) -> bool:
        """Only circles of radius 0 (lidar returns), no segments."""
        return not len(self.segments) and not np.count_nonzero(self.circles[:, 2])

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from each point (..., 2) to the nearest obstacle surface (inf if none).

        Points inside a circle get a negative distance; segment distances are never negative.
        """
        best = np.full(points.shape[:-1], np.inf)
        if len(self.circles) and self.circles[:, 2].any():
            dx = points[..., 0, None] - self.circles[:, 0]
            dy = points[..., 1, None] - self.circles[:, 1]
            best = np.minimum(best, (np.hypot(dx, dy) - self.circles[:, 2]).min(-1))
        elif len(self.circles):  # a point cloud: one square root per query point
            best = np.minimum(best, _point_cloud_clearance(points, self.circles))
        if len(self.segments):
            best = np.minimum(best, point_segment_distance(points, self.segments).min(-1))
        return best

    def occupied(self, points: np.ndarray, inflation: float) -> np.ndarray:
        """Whether each point (..., 2) lies within ``inflation`` m of an obstacle (bool)."""
        hit = np.zeros(points.shape[:-1], bool)
        if len(self.circles) and not self.circles[:, 2].any():  # a point cloud
            hit |= _point_cloud_square_distance(points, self.circles) < inflation * inflation
        elif len(self.circles):
            dx = points[..., 0, None] - self.circles[:, 0]
            dy = points[..., 1, None] - self.circles[:, 1]
            hit |= (dx * dx + dy * dy < (self.circles[:, 2] + inflation) ** 2).any(-1)
        if len(self.segments):
            hit |= (point_segment_distance(points, self.segments) < inflation).any(-1)
        return hit


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances (..., S) from points (..., 2) to segments (S, 4)."""
    a = segments[:, :2]
    ab = segments[:, 2:] - a
    ap = points[..., None, :] - a
    length2 = np.maximum((ab * ab).sum(-1), 1e-12)
    t = np.clip((ap * ab).sum(-1) / length2, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.hypot(d[..., 0], d[..., 1])


def _point_cloud_clearance(points: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """Distances (...) from points (..., 2) to the nearest of the cloud's points (C, >=2)."""
    return np.sqrt(_point_cloud_square_distance(points, cloud))


def _point_cloud_square_distance(points: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """Squared distances (...) from points (..., 2) to the nearest of the cloud's points."""
    queries = points.reshape(1, -1, 2)
    square = point_cloud_min_square(
        np.ascontiguousarray(queries[..., 0]),
        np.ascontiguousarray(queries[..., 1]),
        np.ascontiguousarray(cloud[None, :, 0]),
        np.ascontiguousarray(cloud[None, :, 1]),
        np.array([len(cloud)]),
    )
    return square[0].reshape(points.shape[:-1])
