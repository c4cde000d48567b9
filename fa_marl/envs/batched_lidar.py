"""The analytic lidar of ``fa_marl.envs.lidar`` for many scenes in one call.

Each ray's range is the single ``Lidar``'s: the same compiled loop
(``fa_marl.envs.kernels.scan_scenes``) over each scene's own primitives, so the two agree
exactly (``tests/test_batched_env.py``).
"""

from __future__ import annotations

import numpy as np

from fa_marl.envs.kernels import box_rows, scan_scenes


class BatchedLidar:
    """Casts the rays of A agents in each of N scenes.

    Static cylinders and boxes are set per scene (``set_scene``); circles that move (the
    agents' bodies, moving obstacles) are passed at each scan. Every origin must lie inside
    its scene's square arena.
    """

    def __init__(self, angles: np.ndarray, max_range: float, n_envs: int) -> None:
        self.angles = np.asarray(angles, float)
        self.max_range = float(max_range)
        self.n_envs = int(n_envs)
        self._scene_circles = [np.zeros((0, 3)) for _ in range(n_envs)]
        #: each scene's arena (as a box) and its boxes, in ``scan_scenes``'s rows
        self._scene_boxes = [np.zeros((0, 6)) for _ in range(n_envs)]
        self._packed = None

    def set_scene(self, env: int, circles: np.ndarray, boxes: np.ndarray, arena_size: float):
        """Scene ``env``'s static cylinders (C, 3) x, y, radius and boxes (B, 5) centre x, y,
        width, height, angle; world frame, m. The arena is the square [0, arena_size]^2."""
        half = float(arena_size) / 2
        arena = [[half, half, float(arena_size), float(arena_size), 0.0]]
        boxes = np.concatenate((arena, np.asarray(boxes, float).reshape(-1, 5)))
        self._scene_circles[env] = np.asarray(circles, float).reshape(-1, 3)
        self._scene_boxes[env] = box_rows(boxes)
        self._packed = None

    def _pack(self):
        """All scenes' static circles (with their env index) and boxes in flat arrays, and
        where each scene's boxes start."""
        if self._packed is None:
            circles = np.concatenate(
                [
                    np.column_stack((np.full(len(c), i), c))
                    for i, c in enumerate(self._scene_circles)
                ]
            ).reshape(-1, 4)
            box_start = np.zeros(self.n_envs + 1, int)
            np.cumsum([len(b) for b in self._scene_boxes], out=box_start[1:])
            self._packed = circles, np.concatenate(self._scene_boxes), box_start
        return self._packed

    def scan(self, poses: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Ranges (N, A, R), m, from poses (N, A, 3) along their rays, capped at max_range.

        ``moving`` (M, 4): env index, x, y, radius of circles that move. A shape that
        contains a ray's origin (the agent's own body) is invisible to it.
        """
        static_circles, boxes, box_start = self._pack()
        circles = np.concatenate((static_circles, moving))
        order = np.argsort(circles[:, 0], kind="stable")  # each scene's circles together
        circle_start = np.zeros(self.n_envs + 1, int)
        np.cumsum(
            np.bincount(circles[:, 0].astype(int), minlength=self.n_envs), out=circle_start[1:]
        )
        directions = poses[..., 2:3] + self.angles  # (N, A, R)
        best = np.empty(directions.shape)
        scan_scenes(
            poses[..., 0],
            poses[..., 1],
            np.cos(directions),
            np.sin(directions),
            np.ascontiguousarray(circles[order, 1:]),
            circle_start,
            boxes,
            box_start,
            1,
            self.max_range,
            best,
        )
        return best
