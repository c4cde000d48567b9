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

    @property
    def human_observation(self) -> np.ndarray:
        """human_0's observation at the current step (``human_layout``; a copy), what the
        person policy acts on next: training-time privileged information for a critic."""
        return np.array(self._human_obs, dtype=np.float32)

    def render(self):
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()


class ActionRepeat(gym.Wrapper):
    """Holds each action for ``repeat`` env steps (``repeat`` x ``dt`` s), stopping early at
    the episode's end; the reward returned is the sum over the steps taken, the observation,
    flags and info those of the last one (``info["step"]`` counts real env steps, so the
    steps a decision took are the difference of two consecutive ``info["step"]``).

    TorchRL's ``FrameSkipTransform`` would be the library's piece, but it keeps stepping an
    env whose episode ended inside the repeat (0.15: no done check in its loop); its
    ``MultiAction`` stops at the end but takes a stack of actions per step, which the actor
    would have to emit and the replay buffer to store.
    """

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if repeat < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        super().__init__(env)
        self.repeat = repeat

    def step(self, action):
        total = 0.0
        for _ in range(self.repeat):
            observation, reward, terminated, truncated, info = self.env.step(action)
            total += reward
            if terminated or truncated:
                break
        return observation, total, terminated, truncated, info
