"""A local cost-to-go map: the navigation stack's answer to DWA's local minima.

When the straight line to the goal is blocked, DWA's "distance to goal" points the agent at
the obstacle's face and it stalls there. ROS's move_base pairs its local planner with a
global planner for this; here a grid wavefront (shortest paths on an 8-connected grid by
relaxation sweeps, compiled in ``fa_marl.envs.kernels``) over a window around the agent
gives each point its path length to the goal around the (inflated) obstacles, and DWA
scores rollouts by that instead.
All coordinates are in the agent's frame, metres.
"""

from __future__ import annotations

import functools

import numpy as np

from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.kernels import point_cloud_min_square, relax_cost_to_go


class CostToGo:
    """Path length (m) to ``goal`` around obstacles inflated by ``inflation`` m.

    The grid spans [-half_width, half_width]^2 around the agent at ``resolution`` m. A goal
    outside the window is pulled onto its border (the rest of the way counts as straight).
    Unreachable cells cost +inf.
    """

    def __init__(
        self,
        goal: np.ndarray,
        obstacles: ObstacleGeometry,
        inflation: float,
        half_width: float = 5.0,
        resolution: float = 0.3,
        max_sweeps: int = 80,
    ) -> None:
        self.resolution = resolution
        self.half_width = half_width
        cells, xx, yy, lengths = _grid(half_width, resolution)
        free = ~obstacles.occupied(cells, inflation)
        inside = np.clip(goal, -half_width + resolution / 2, half_width - resolution / 2)
        self.offset = float(np.hypot(*(goal - inside)))
        seed_distance = np.hypot(xx - inside[0], yy - inside[1])
        core, descent = relax_cost_to_go(
            free[None], seed_distance[None], _STEPS, lengths, max_sweeps
        )
        # The way down: from each cell, toward its neighbour that is cheapest to go through.
        self._descent = _STEP_HEADINGS[descent[0]]
        self.grid = core[0] + self.offset

    def _cells(self, points: np.ndarray):
        idx = np.floor((points + self.half_width) / self.resolution).astype(int)
        n = self.grid.shape[0]
        valid = (idx >= 0).all(-1) & (idx < n).all(-1)
        idx = np.clip(idx, 0, n - 1)
        return idx[..., 0], idx[..., 1], valid

    def descent_heading(self, points: np.ndarray) -> np.ndarray:
        """The direction (rad, agent frame) in which the path to the goal leaves each point."""
        i, j, _ = self._cells(points)
        return self._descent[i, j]

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Cost-to-go (...,) of points (..., 2), from their grid cell; +inf outside."""
        i, j, valid = self._cells(points)
        return np.where(valid, self.grid[i, j], np.inf)


def sight_line(goal: np.ndarray, reach: float) -> np.ndarray:
    """Points (n, 2) every 0.15 m along the first ``reach`` m from the origin toward ``goal``."""
    distance = float(np.hypot(goal[0], goal[1]))
    length = min(distance, reach)
    n = max(2, int(np.ceil(length / 0.15)) + 1)
    return (np.arange(n) * (length / max(distance, 1e-9) / (n - 1)))[:, None] * goal


def line_of_sight(
    goal: np.ndarray, obstacles: ObstacleGeometry, inflation: float, reach: float
) -> bool:
    """Whether the first ``reach`` m of the segment from the origin to ``goal`` keep
    ``inflation`` m from obstacles (what lies farther, DWA meets in later steps)."""
    return bool((obstacles.clearance(sight_line(goal, reach)) > inflation).all())


class CostToGoBatch:
    """``CostToGo`` for B agents at once, each on its own point cloud (lidar returns).

    The same grid, seeds and relaxation sweeps as ``CostToGo`` (the same kernel), stacked
    along a leading axis, so each row's map is the one ``CostToGo`` builds for that agent.
    goals (B, 2); points (B, P, 2) and real (B, P) as ``lidar_point_batch`` gives them.
    """

    def __init__(
        self,
        goals: np.ndarray,
        points: np.ndarray,
        real: np.ndarray,
        inflation: float,
        half_width: float = 5.0,
        resolution: float = 0.3,
        max_sweeps: int = 80,
    ) -> None:
        self.resolution = resolution
        self.half_width = half_width
        _, xx, yy, lengths = _grid(half_width, resolution)
        rows, cells = len(goals), xx.size
        nearest = point_cloud_min_square(  # ObstacleGeometry.occupied's test, every row
            np.broadcast_to(xx.reshape(1, -1), (rows, cells)),
            np.broadcast_to(yy.reshape(1, -1), (rows, cells)),
            np.ascontiguousarray(points[..., 0]),
            np.ascontiguousarray(points[..., 1]),
            real.sum(1),
        )
        free = ~(nearest < inflation * inflation).reshape(rows, *xx.shape)
        inside = np.clip(goals, -half_width + resolution / 2, half_width - resolution / 2)
        self.offset = np.hypot(*(goals - inside).T)
        seed_distance = np.hypot(xx - inside[:, 0, None, None], yy - inside[:, 1, None, None])
        core, descent = relax_cost_to_go(free, seed_distance, _STEPS, lengths, max_sweeps)
        self._descent = _STEP_HEADINGS[descent]
        self.grid = core + self.offset[:, None, None]

    def _cells(self, points: np.ndarray):
        idx = np.floor((points + self.half_width) / self.resolution).astype(int)
        n = self.grid.shape[1]
        valid = (idx >= 0).all(-1) & (idx < n).all(-1)
        idx = np.clip(idx, 0, n - 1)
        rows = np.arange(len(points)).reshape((-1,) + (1,) * (points.ndim - 2))
        return rows, idx[..., 0], idx[..., 1], valid

    def descent_heading(self, points: np.ndarray) -> np.ndarray:
        """The direction (rad, agent frame) in which the path leaves each point (B, ..., 2)."""
        rows, i, j, _ = self._cells(points)
        return self._descent[rows, i, j]

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Cost-to-go (B, ...) of points (B, ..., 2), from their grid cells; +inf outside."""
        rows, i, j, valid = self._cells(points)
        return np.where(valid, self.grid[rows, i, j], np.inf)


#: the 8-connected grid's steps (di, dj), and the heading (rad) of each
_STEPS = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)])
_STEP_HEADINGS = np.array([np.arctan2(dj, di) for di, dj in _STEPS])


@functools.lru_cache(maxsize=16)
def _grid(half_width: float, resolution: float):
    """The map's cell centres (n, n, 2), their x and y (n, n) (first index along x), and the
    length (m) of each of ``_STEPS``; one copy per window size (read-only)."""
    n = int(round(2 * half_width / resolution))
    centres = -half_width + resolution * (np.arange(n) + 0.5)
    xx, yy = np.meshgrid(centres, centres, indexing="ij")
    cells = np.stack((xx, yy), axis=-1)
    lengths = np.array([resolution * float(np.hypot(di, dj)) for di, dj in _STEPS])
    for array in (cells, xx, yy, lengths):
        array.flags.writeable = False
    return cells, xx, yy, lengths
