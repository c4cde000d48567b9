"""``ScriptedHuman``: a person that walks its route with the navigation stack.

It is a policy on human_0's observation alone (lidar, route guidance, velocity), with the
person-policy interface of ``fa_marl.algos.people`` (``reset(seed)``, ``act(observation,
env=None)``, ``describe()``), so a learned person replaces it one for one. Calling it,
``policy(observation)``, is ``act``. It is deterministic: ``reset`` has nothing to reseed.
"""

from __future__ import annotations

import numpy as np

from fa_marl.config import EnvConfig
from fa_marl.envs.batched_planner import lidar_point_batch, plan_many
from fa_marl.envs.lidar import lidar_points, ray_angles
from fa_marl.envs.observation import human_layout
from fa_marl.envs.planner import DWAPlanner, PlannerConfig


class ScriptedHuman:
    """Walks toward the route point ``lookahead`` guidance points ahead, avoiding what its
    lidar sees (obstacles, walls and the robot), at the scenario's cruising speed."""

    def __init__(
        self,
        config: EnvConfig,
        lookahead: int = 1,
        planner: PlannerConfig | None = None,
    ) -> None:
        if not 1 <= lookahead <= config.guidance_waypoints:
            raise ValueError(
                f"lookahead must lie in [1, {config.guidance_waypoints}], got {lookahead}"
            )
        self.config = config
        self.lookahead = lookahead
        self.layout = human_layout(config)
        self.planner = DWAPlanner(
            config.person, config.dt, planner, cruise_speed=config.scenario.person_speed
        )
        self._angles = ray_angles(config.lidar_rays, config.lidar_fov)

    privileged = False  #: reads human_0's observation only, never the env

    def reset(self, seed: int | None = None) -> None:
        """Start of an episode: the walker keeps no state between steps."""

    def describe(self) -> dict:
        return {"lookahead": self.lookahead}

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.act(observation)

    def act(self, observation: np.ndarray, env=None) -> np.ndarray:
        """human_0's action in [-1, 1]^2 for one observation (float vector)."""
        cfg, sl = self.config, self.layout.slices
        obs = np.asarray(observation, dtype=float)
        if obs.shape != (self.layout.size,):
            raise ValueError(
                f"expected a human_0 observation of shape ({self.layout.size},), got {obs.shape}"
            )
        ranges = obs[sl["lidar"]] * cfg.lidar_range
        guidance = obs[sl["route_guidance"]].reshape(-1, 2) * cfg.position_scale
        goal = guidance[self.lookahead - 1]
        v, w = obs[sl["velocity"]] * (cfg.person.max_speed, cfg.person.max_turn_rate)
        obstacles = lidar_points(ranges, self._angles, cfg.lidar_range, self.planner.reach)
        v_cmd, w_cmd = self.planner.plan(goal, obstacles, (v, w))
        return np.array(
            [v_cmd / cfg.person.max_speed, w_cmd / cfg.person.max_turn_rate], dtype=np.float32
        )

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """``act`` for N observations (N, size) at once (``plan_many``): actions (N, 2)."""
        cfg, sl = self.config, self.layout.slices
        obs = np.asarray(observations, dtype=float)
        if obs.ndim != 2 or obs.shape[1] != self.layout.size:
            raise ValueError(
                f"expected human_0 observations of shape (N, {self.layout.size}), got {obs.shape}"
            )
        ranges = obs[:, sl["lidar"]] * cfg.lidar_range
        guidance = obs[:, sl["route_guidance"]].reshape(len(obs), -1, 2) * cfg.position_scale
        goal = guidance[:, self.lookahead - 1]
        velocity = obs[:, sl["velocity"]] * (cfg.person.max_speed, cfg.person.max_turn_rate)
        points, real = lidar_point_batch(ranges, self._angles, cfg.lidar_range, self.planner.reach)
        command = plan_many(self.planner, goal, points, real, velocity, np.zeros_like(goal))
        scale = (cfg.person.max_speed, cfg.person.max_turn_rate)
        return (command / scale).astype(np.float32)
