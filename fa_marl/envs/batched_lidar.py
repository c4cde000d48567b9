"""The analytic lidar of ``fa_marl.envs.lidar`` for many scenes in one call.

Each ray's range is the single ``Lidar``'s: the same compiled loop
(``fa_marl.envs.kernels.scan_scenes``) over each scene's own primitives, so the two agree
exactly (``tests/test_batched_env.py``).
"""

from __future__ import annotations

import numpy as np

from fa_marl.envs.kernels import box_rows, group_circles, scan_scenes, scene_clearances


class BatchedLidar:
    """Casts the rays of A agents in each of N scenes, and measures the scenes' clearance.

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
        self._arena_size = np.zeros(n_envs)
        self._packed = None

    def set_scene(self, env: int, circles: np.ndarray, boxes: np.ndarray, arena_size: float):
        """Scene ``env``'s static cylinders (C, 3) x, y, radius and boxes (B, 5) centre x, y,
        width, height, angle; world frame, m. The arena is the square [0, arena_size]^2."""
        half = float(arena_size) / 2
        arena = [[half, half, float(arena_size), float(arena_size), 0.0]]
        boxes = np.concatenate((arena, np.asarray(boxes, float).reshape(-1, 5)))
        self._scene_circles[env] = np.asarray(circles, float).reshape(-1, 3)
        self._scene_boxes[env] = box_rows(boxes)
        self._arena_size[env] = arena_size
        self._packed = None

    def _pack(self):
        """All scenes' static circles and boxes in flat arrays, and where each scene's
        circles and boxes start."""
        if self._packed is None:
            circle_start = np.zeros(self.n_envs + 1, int)
            np.cumsum([len(c) for c in self._scene_circles], out=circle_start[1:])
            box_start = np.zeros(self.n_envs + 1, int)
            np.cumsum([len(b) for b in self._scene_boxes], out=box_start[1:])
            circles = np.concatenate(self._scene_circles).reshape(-1, 3)
            self._packed = circles, circle_start, np.concatenate(self._scene_boxes), box_start
        return self._packed

    def scan(self, poses: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Ranges (N, A, R), m, from poses (N, A, 3) along their rays, capped at max_range.

        ``moving`` (N, K, 3): x, y, radius of each scene's circles that move (the agents'
        bodies, moving obstacles), rows with a NaN radius left out (padding). A shape that
        contains a ray's origin (the agent's own body) is invisible to it.
        """
        static_circles, static_start, boxes, box_start = self._pack()
        circles, circle_start = group_circles(static_circles, static_start, moving)
        best = np.empty(poses.shape[:2] + self.angles.shape)
        scan_scenes(
            poses[..., 0],
            poses[..., 1],
            poses[..., 2],
            self.angles,
            circles,
            circle_start,
            boxes,
            box_start,
            1,
            self.max_range,
            best,
        )
        return best

    def clearance(self, points: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """``World.clearance`` (N,), m, of one world point (N, 2) per scene, from its walls,
        static shapes and ``moving`` (N, K, 3) circles (x, y, radius; rows from the first
        NaN radius on are padding); negative inside a shape."""
        static_circles, static_start, boxes, box_start = self._pack()
        return scene_clearances(
            points[:, 0],
            points[:, 1],
            self._arena_size,
            static_circles,
            static_start,
            moving,
            boxes,
            box_start,
            1,
        )
