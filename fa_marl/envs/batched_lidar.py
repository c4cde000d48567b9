"""The analytic lidar of ``fa_marl.envs.lidar``, for many scenes in one set of array operations.

Each ray's range is the single ``Lidar``'s, computed with the same formulas element by
element (``tests/test_batched_env.py`` checks the two agree exactly), but only where a hit
is possible: each (primitive, agent) pair is first culled by range and by the angular
sector its bounding circle subtends, and the hit is computed for the rays in that sector
alone (a ray outside it provably misses). At ten obstacles most pairs see a few of the 64
rays, so this does a tenth of the full (primitive x agent x ray) work. The arena's walls
are hit by every ray and are computed in full.
"""

from __future__ import annotations

import numpy as np

from fa_marl.envs.lidar import _keep_nonnegative

_SECTOR_MARGIN = 1e-6  #: rad added to each sector: rounding never drops a ray that hits


class BatchedLidar:
    """Casts the rays of A agents in each of N scenes.

    Rays are evenly spaced ``angles`` (as ``ray_angles`` makes them: a full circle or a
    span). Static cylinders and boxes are set per scene (``set_scene``); circles that move
    (the agents' bodies, moving obstacles) are passed at each scan. Every origin must lie
    inside its scene's square arena.
    """

    def __init__(self, angles: np.ndarray, max_range: float, n_envs: int) -> None:
        self.angles = np.asarray(angles, float)
        self.max_range = float(max_range)
        self.n_envs = int(n_envs)
        n_rays = len(self.angles)
        self._first = float(self.angles[0])
        self._spacing = float(self.angles[1] - self.angles[0]) if n_rays > 1 else 1.0
        self._full_circle = n_rays > 1 and np.isclose(self._spacing * n_rays, 2 * np.pi)
        self._arena = np.full(n_envs, np.nan)
        self._scene_circles = [np.zeros((0, 3)) for _ in range(n_envs)]
        self._scene_boxes = [np.zeros((0, 5)) for _ in range(n_envs)]
        self._packed = None

    def set_scene(self, env: int, circles: np.ndarray, boxes: np.ndarray, arena_size: float):
        """Scene ``env``'s static cylinders (C, 3) x, y, radius and boxes (B, 5) centre x, y,
        width, height, angle; world frame, m. The arena is the square [0, arena_size]^2."""
        self._scene_circles[env] = np.asarray(circles, float).reshape(-1, 3)
        self._scene_boxes[env] = np.asarray(boxes, float).reshape(-1, 5)
        self._arena[env] = float(arena_size)
        self._packed = None

    def _pack(self):
        """All scenes' static primitives in flat arrays, each row led by its env index."""
        if self._packed is None:
            circles = [
                np.column_stack((np.full(len(c), i), c)) for i, c in enumerate(self._scene_circles)
            ]
            boxes = [
                np.column_stack((np.full(len(b), i), b)) for i, b in enumerate(self._scene_boxes)
            ]
            boxes = np.concatenate(boxes).reshape(-1, 6)
            self._packed = (
                np.concatenate(circles).reshape(-1, 4),
                boxes,
                np.cos(boxes[:, 5]),
                np.sin(boxes[:, 5]),
                0.5 * np.hypot(boxes[:, 3], boxes[:, 4]),  # bounding radius
            )
        return self._packed

    def scan(self, poses: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Ranges (N, A, R), m, from poses (N, A, 3) along their rays, capped at max_range.

        ``moving`` (M, 4): env index, x, y, radius of circles that move. A shape that
        contains a ray's origin (the agent's own body) is invisible to it.
        """
        static_circles, boxes, box_cos, box_sin, box_bound = self._pack()
        directions = poses[..., 2:3] + self.angles  # (N, A, R)
        dx = np.cos(directions)
        dy = np.sin(directions)
        circles = np.concatenate((static_circles, moving))
        with np.errstate(divide="ignore", invalid="ignore"):
            best = self._walls(poses, dx, dy)
            flat = best.reshape(-1)
            # One culling pass for the circles and the boxes (fewer, larger array operations).
            pairs = self._pairs(
                poses,
                np.concatenate((circles[:, 0], boxes[:, 0])),
                np.concatenate((circles[:, 1:3], boxes[:, 1:3])),
                np.concatenate((circles[:, 3], box_bound)),
            )
            n_agents = poses.shape[1]
            is_circle = pairs[2] < len(circles) * n_agents
            circle_pairs = tuple(a[is_circle] for a in pairs)
            box_pairs = tuple(a[~is_circle] for a in pairs)
            if len(circle_pairs[0]):
                self._add_circles(flat, poses, dx, dy, circles, circle_pairs)
            if len(box_pairs[0]):
                first_box = len(circles) * n_agents
                box_pairs = box_pairs[:2] + (box_pairs[2] - first_box,) + box_pairs[3:]
                self._add_boxes(flat, poses, dx, dy, boxes, box_cos, box_sin, box_pairs)
        return best

    def _walls(self, poses, dx, dy) -> np.ndarray:
        """(N, A, R) where each ray leaves its arena (the slab method on the arena box, as
        ``Lidar`` casts it, at angle 0), capped at max_range."""
        half = (self._arena / 2)[:, None, None]
        ox = (poses[..., 0] - half[..., 0])[..., None]  # origin in the arena's frame
        oy = (poses[..., 1] - half[..., 0])[..., None]
        inv_x = 1.0 / (dx * 1.0 + dy * 0.0)
        inv_y = 1.0 / (dy * 1.0 - dx * 0.0)
        tx1, tx2 = (-half - ox) * inv_x, (half - ox) * inv_x
        ty1, ty2 = (-half - oy) * inv_y, (half - oy) * inv_y
        far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        return np.fmin(far, self.max_range)

    def _pairs(self, poses, env, centre, bound):
        """The (primitive, agent) pairs within range, and for each the first ray index and
        the number of rays in the sector its bounding circle subtends."""
        n_agents = poses.shape[1]
        env = np.repeat(env.astype(int), n_agents)
        agent = np.tile(np.arange(n_agents), len(centre))
        centre, bound = np.repeat(centre, n_agents, 0), np.repeat(bound, n_agents)
        origin = poses[env, agent]
        rel = centre - origin[:, :2]
        distance = np.hypot(rel[:, 0], rel[:, 1])
        near = distance - bound < self.max_range
        inside = distance <= bound
        # arcsin(x) <= x pi / 2 on [0, 1]: a wider sector than the exact one, never narrower
        # (the extra rays compute their exact miss), for a multiplication instead of arcsin
        half = np.where(inside, np.pi, 0.5 * np.pi * np.minimum(bound / distance, 1.0))
        half = half + _SECTOR_MARGIN
        bearing = np.arctan2(rel[:, 1], rel[:, 0]) - origin[:, 2]  # in the agent's frame
        bearing = (bearing + np.pi) % (2 * np.pi) - np.pi - self._first
        lo = np.ceil((bearing - half) / self._spacing)
        hi = np.floor((bearing + half) / self._spacing)
        n_rays = len(self.angles)
        if self._full_circle:
            count = np.where(inside, n_rays, np.minimum(hi - lo + 1, n_rays))
            lo = np.where(inside, 0, lo) % n_rays
        else:
            lo, hi = np.maximum(lo, 0), np.minimum(hi, n_rays - 1)
            count = np.where(inside, n_rays, hi - lo + 1)
            lo = np.where(inside, 0, lo)
        keep = near & (count > 0)
        lo, count = lo[keep].astype(int), count[keep].astype(int)
        return env[keep], agent[keep], np.flatnonzero(keep), lo, count

    def _rays(self, env, agent, lo, count):
        """Expand pairs into one row per ray of their sectors: the pair and the ray index."""
        n_rays = len(self.angles)
        pair = np.repeat(np.arange(len(count)), count)
        start = np.cumsum(count) - count
        ray = lo[pair] + (np.arange(len(pair)) - start[pair])
        if self._full_circle:
            ray %= n_rays
        return pair, ray

    def _flat_index(self, poses, env, agent, ray):
        """Index of (env, agent, ray) in the flattened (N, A, R) ranges."""
        n_agents, n_rays = poses.shape[1], len(self.angles)
        return (env * n_agents + agent) * n_rays + ray

    def _add_circles(self, flat, poses, dx, dy, circles, pairs) -> None:
        """fmin the circles' hits into the flat ranges (the formulas of ``_circle_hits``)."""
        fx_all = poses[circles[:, 0].astype(int), :, 0] - circles[:, 1, None]  # (P, A)
        fy_all = poses[circles[:, 0].astype(int), :, 1] - circles[:, 2, None]
        outside_all = fx_all * fx_all + fy_all * fy_all - (circles[:, 3] ** 2)[:, None]
        env, agent, which, lo, count = pairs
        # A circle around the origin (the agent's own body) is never hit: skip the pair.
        origin_outside = outside_all.reshape(-1)[which] > 0
        env, agent, which = env[origin_outside], agent[origin_outside], which[origin_outside]
        lo, count = lo[origin_outside], count[origin_outside]
        pair, ray = self._rays(env, agent, lo, count)
        index = self._flat_index(poses, env[pair], agent[pair], ray)
        fx = fx_all.reshape(-1)[which][pair]
        fy = fy_all.reshape(-1)[which][pair]
        outside = outside_all.reshape(-1)[which][pair]
        ddx, ddy = dx.reshape(-1)[index], dy.reshape(-1)[index]
        b = ddx * fx + ddy * fy
        t = -(b + np.sqrt(b * b - outside))
        np.fmin.at(flat, index, _keep_nonnegative(t, t))

    def _add_boxes(self, flat, poses, dx, dy, boxes, box_cos, box_sin, pairs) -> None:
        """fmin the boxes' hits into the flat ranges (the slab method of ``Lidar``)."""
        env, agent, which, lo, count = pairs
        n_agents = poses.shape[1]
        box = which // n_agents
        pair, ray = self._rays(env, agent, lo, count)
        index = self._flat_index(poses, env[pair], agent[pair], ray)
        b = box[pair]
        c, s = box_cos[b], box_sin[b]
        origin = poses[env[pair], agent[pair]]
        rx = origin[:, 0] - boxes[b, 1]
        ry = origin[:, 1] - boxes[b, 2]
        ox = rx * c + ry * s
        oy = ry * c - rx * s
        ddx, ddy = dx.reshape(-1)[index], dy.reshape(-1)[index]
        inv_x = 1.0 / (ddx * c + ddy * s)
        inv_y = 1.0 / (ddy * c - ddx * s)
        hx, hy = boxes[b, 3] / 2, boxes[b, 4] / 2
        tx1, tx2 = (-hx - ox) * inv_x, (hx - ox) * inv_x
        ty1, ty2 = (-hy - oy) * inv_y, (hy - oy) * inv_y
        near = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
        far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        np.fmin.at(flat, index, _keep_nonnegative(near, np.minimum(far - near, near)))
