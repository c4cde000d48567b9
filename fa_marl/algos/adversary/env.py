"""The adversary's training env: human_0 of N batched envs as one TorchRL env, the robot
driven inside by a fixed robot policy, the reward ``AdversaryReward``.

Keys (``batch_size=[N]``): ``observation`` [N, 80] (human_0's layout), ``action`` [N, 2]
(human_0's velocities in [-1, 1]), ``("next", "reward")`` [N, 1] the adversarial reward,
``done``/``terminated``/``truncated`` [N, 1], and ``("info", KEY)`` [N]: the env's infos plus
``robot_reward``. Partial resets follow TorchRL's ``"_reset"`` mask;
``set_seed(s)`` seeds env i's next reset with s + i (``fa_marl.envs.batched_faces``).

With ``residual=True`` the learner's action is a correction: human_0 walks
``clip(scripted + action, -1, 1)``, the scripted person's action (``ScriptedHuman``, from
human_0's observation) plus the learner's, so that an untrained adversary already walks
its route and learning only has to find the deviations that hurt the robot.

The robot policy acts on robot_0's observations of all N envs: anything with
``act_batch(observations (N, 111)) -> (N, 2)``, or ``None`` for the heuristic (its goal,
``best_distance`` straight ahead of the person, is the same action in every state), with
``action_mode`` ``"goal"`` or ``"velocity"`` matching ``config.robot_action``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase

from fa_marl.algos.adversary.reward import AdversaryReward
from fa_marl.algos.policies import heuristic_action
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs.batched_faces import _BatchedTorchRLBase
from fa_marl.envs.follow_ahead import HUMAN_AGENT, INFO_KEYS, ROBOT_AGENT
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.envs.world import PERSON

EXTRA_INFO = ("robot_reward",)


class HeuristicRobot:
    """The heuristic for N envs: its goal action, the same in every state."""

    action_mode = "goal"

    def __init__(self, config: EnvConfig) -> None:
        self._action = heuristic_action(config, config.best_distance)

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        return np.tile(self._action, (len(observations), 1))


def robot_actions(robot: Any, observations: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """``robot.act_batch`` for N envs; a robot that holds its actions (``action_repeat`` > 1)
    also gets each env's step count in its episode (``steps``, 0 at a reset)."""
    if getattr(robot, "action_repeat", 1) > 1:
        return robot.act_batch(observations, steps=steps)
    return robot.act_batch(observations)


class AdversaryTorchRLEnv(_BatchedTorchRLBase):
    """human_0 as the learner, against a fixed robot policy (see the module docstring)."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        num_envs: int = 1,
        robot: Any = None,
        reward: AdversaryReward | None = None,
        residual: bool = False,
        device: str | torch.device = "cpu",
    ) -> None:
        config = config or EnvConfig(robot_action="goal")
        robot = robot if robot is not None else HeuristicRobot(config)
        mode = getattr(robot, "action_mode", config.robot_action)
        if mode != config.robot_action:
            raise ConfigError(
                f"the robot policy acts in {mode!r} mode but config.robot_action is "
                f"{config.robot_action!r}"
            )
        if not hasattr(robot, "act_batch"):
            raise TypeError("the robot policy needs act_batch(observations (N, obs)) -> (N, 2)")
        super().__init__(config, num_envs, device)
        self.robot = robot
        self.reward = reward or AdversaryReward()
        #: the action is a correction added to the scripted person's (then clipped)
        self.residual = ScriptedHuman(self.config) if residual else None
        self._human_obs: np.ndarray | None = None
        self.set_single_agent_specs(HUMAN_AGENT, (*INFO_KEYS, *EXTRA_INFO))
        self._robot_obs: np.ndarray | None = None

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        _, (obs, info) = self._batched_reset(tensordict)
        self._robot_obs, self._human_obs = obs[ROBOT_AGENT], obs[HUMAN_AGENT]
        none = np.zeros(self._n, bool)
        extra = {"robot_reward": np.zeros(self._n)}
        return self._single_agent_out(obs, {**info, **extra}, self._flags(none, none, (self._n, 1)))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        human = tensordict.get("action").detach().cpu().numpy()
        if self.residual is not None:
            human = np.clip(self.residual.act_batch(self._human_obs) + human, -1.0, 1.0)
        batched = self.batched
        before = batched.velocity[:, PERSON].copy()
        robot = robot_actions(self.robot, self._robot_obs, batched.steps)
        obs, rewards, terminated, truncated, info = batched.step(robot, human)
        self._robot_obs, self._human_obs = obs[ROBOT_AGENT], obs[HUMAN_AGENT]
        change = batched.velocity[:, PERSON] - before
        route_done = info["route_done"] > 0
        reward = self.reward(
            self.config,
            robot_reward=rewards[ROBOT_AGENT],
            progress_m=rewards[HUMAN_AGENT],
            person_obstacle_contact=info["person_obstacle_collision"] > 0,
            robot_person_contact=info["person_collision"] > 0,
            speed_change=change[:, 0],
            turn_change=change[:, 1],
            route_unfinished_at_end=(terminated | truncated) & ~route_done,
        )
        extra = {"robot_reward": rewards[ROBOT_AGENT]}
        out = self._single_agent_out(
            obs, {**info, **extra}, self._flags(terminated, truncated, (self._n, 1))
        )
        out["reward"] = torch.as_tensor(reward, dtype=torch.float32).reshape(self._n, 1)
        return out
