"""A single-agent Gymnasium face: robot_0 alone, with a person policy walking human_0 inside.

For single-agent libraries (Stable-Baselines3, TorchRL's ``GymEnv``, CleanRL scripts). The
person is ``ScriptedHuman`` unless another person policy is given (any object with
``reset(seed)`` and ``act(observation, env=None)``, e.g. from ``fa_marl.algos.people``)::

    gymnasium.make("fa_marl/FollowAheadRobot-v0", person=make_person("scripted", config))
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.scripted_human import ScriptedHuman


class RobotOnlyEnv(gym.Env):
    """robot_0's observation, action and reward; the person is scripted inside.

    ``info`` carries the same numeric follow-ahead keys as the parallel env's infos. The
    person policy is reset with the episode's seed; a ``privileged`` one also gets the env.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self, config: EnvConfig | None = None, render_mode: str | None = None, person: Any = None
    ):
        self.parallel = FollowAheadEnv(config, render_mode=render_mode)
        self.config = self.parallel.config
        self.render_mode = render_mode
        self.human = person if person is not None else ScriptedHuman(self.config)
        self.observation_space = self.parallel.observation_space(ROBOT_AGENT)
        self.action_space = self.parallel.action_space(ROBOT_AGENT)
        self._human_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.human.reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        self._human_obs = observations[HUMAN_AGENT]
        return observations[ROBOT_AGENT], infos[ROBOT_AGENT]

    def step(self, action):
        env = self.parallel if getattr(self.human, "privileged", False) else None
        actions = {ROBOT_AGENT: action, HUMAN_AGENT: self.human.act(self._human_obs, env)}
        observations, rewards, terminations, truncations, infos = self.parallel.step(actions)
        self._human_obs = observations[HUMAN_AGENT]
        return (
            observations[ROBOT_AGENT],
            float(rewards[ROBOT_AGENT]),
            terminations[ROBOT_AGENT],
            truncations[ROBOT_AGENT],
            infos[ROBOT_AGENT],
        )

    def render(self):
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
