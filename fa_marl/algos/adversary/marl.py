"""The adversary on TorchRL's multi-agent layout: both agents as groups ``robot`` and
``human``, the robot group driven by a fixed policy module, the human group learned.

This is the layout of TorchRL's ``PettingZooWrapper`` over ``fa_marl.envs.parallel_env``
(``("human", "observation")`` [.., 1, 80], ``("robot", "action")`` [.., 1, 2], rewards
``("next", GROUP, "reward")`` [.., 1, 1], done flags at the root and in each group, infos
``(GROUP, "info", KEY)``), and of ``BatchedMultiAgentTorchRLEnv``, which lays N envs out the
same way with ``batch_size=[N]``. Three pieces turn either into the adversary's task:

- ``AdversaryRewardTransform`` replaces the human group's env reward (its route progress) by
  ``AdversaryReward``, computed from the step's keys alone: the robot group's reward, the
  human's progress, the contact and ``route_done`` infos, and the change of the person's
  measured velocity between the step's two observations;
- ``robot_module`` writes ``("robot", "action")`` with a fixed robot policy (the heuristic, or
  any policy with ``act_batch``);
- ``residual_modules`` make the learner's sample a correction to the scripted person's
  action, as ``AdversaryTorchRLEnv(residual=True)`` does inside its env.

The learned actor is ``make_actor``'s network reading ``("human", "observation")``; with one
agent in the group it is what TorchRL's ``MultiAgentMLP`` with shared parameters computes,
and its weights are those of the single-group face, so one ``adversary`` policy file serves
both. The critic is MAPPO's centralised one (both groups' observations) or IPPO's (the human
group's own), ``AdversaryConfig.centralised_critic``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import SerialEnv, Transform, TransformedEnv

from fa_marl.algos.adversary.env import robot_actions
from fa_marl.algos.adversary.reward import AdversaryReward
from fa_marl.config import EnvConfig
from fa_marl.envs.observation import human_layout
from fa_marl.envs.scripted_human import ScriptedHuman

HUMAN, ROBOT = "human", "robot"
#: the envs the multi-agent face can run on (``AdversaryConfig.face``)
MULTI_FACES = ("multi", "pettingzoo")


class AdversaryRewardTransform(Transform):
    """``("next", "human", "reward")`` := ``AdversaryReward`` of the step (module docstring).

    The person's speed and turn-rate changes are read from the ``velocity`` field of human_0's
    observation before and after the step (measured v / max_speed, w / max_turn_rate), so the
    transform needs nothing but the step's tensordicts and works on any env of this layout.
    """

    def __init__(self, config: EnvConfig, reward: AdversaryReward | None = None) -> None:
        super().__init__(in_keys=[], out_keys=[(HUMAN, "reward")])
        self.config = config
        self.reward = reward or AdversaryReward()
        self._velocity = human_layout(config).slices["velocity"]
        self._scale = np.array([config.person.max_speed, config.person.max_turn_rate])

    def _person_velocity(self, td: TensorDictBase) -> np.ndarray:
        obs = td.get((HUMAN, "observation")).detach().cpu().numpy()
        return obs[..., self._velocity] * self._scale  # [..., 1, 2], m/s and rad/s

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        change = self._person_velocity(next_tensordict) - self._person_velocity(tensordict)
        info = next_tensordict.get((HUMAN, "info"))

        def flag(key) -> np.ndarray:  # [..., 1]
            return info.get(key).detach().cpu().numpy() > 0

        def group(key) -> np.ndarray:  # [..., 1, 1] -> [..., 1]
            return next_tensordict.get(key).detach().cpu().numpy()[..., 0]

        done = group((HUMAN, "done")).astype(bool)
        reward = self.reward(
            self.config,
            robot_reward=group((ROBOT, "reward")),
            progress_m=group((HUMAN, "reward")),
            person_obstacle_contact=flag("person_obstacle_collision"),
            robot_person_contact=flag("person_collision"),
            speed_change=change[..., 0],
            turn_change=change[..., 1],
            route_unfinished_at_end=done & ~flag("route_done"),
        )
        reference = next_tensordict.get((HUMAN, "reward"))
        next_tensordict.set(
            (HUMAN, "reward"),
            torch.as_tensor(reward, dtype=reference.dtype, device=reference.device)[..., None],
        )
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset


def _numpy_module(act, in_key, out_key) -> TensorDictModule:
    """A TensorDictModule around ``act(observations (M, size)) -> (M, 2)`` in numpy, over any
    leading dims of ``in_key``."""

    def forward(obs: torch.Tensor) -> torch.Tensor:
        flat = obs.reshape(-1, obs.shape[-1]).detach().cpu().numpy()
        action = np.asarray(act(flat), dtype=np.float32)
        return torch.as_tensor(action, device=obs.device).reshape(*obs.shape[:-1], 2)

    return TensorDictModule(forward, in_keys=[in_key], out_keys=[out_key])


def robot_module(robot: Any) -> TensorDictModule:
    """``("robot", "observation")`` and each env's step count ``("robot", "info", "step")``
    -> ``("robot", "action")`` by ``robot.act_batch`` (``env.robot_actions``: the step counts
    go to a robot that holds its actions)."""
    if not hasattr(robot, "act_batch"):
        raise TypeError("the robot policy needs act_batch(observations (N, obs)) -> (N, 2)")

    def forward(obs: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
        flat = obs.reshape(-1, obs.shape[-1]).detach().cpu().numpy()
        steps = step.reshape(-1).detach().cpu().numpy().round().astype(int)
        action = np.asarray(robot_actions(robot, flat, steps), dtype=np.float32)
        return torch.as_tensor(action, device=obs.device).reshape(*obs.shape[:-1], 2)

    return TensorDictModule(
        forward,
        in_keys=[(ROBOT, "observation"), (ROBOT, "info", "step")],
        out_keys=[(ROBOT, "action")],
    )


def residual_modules(config: EnvConfig) -> tuple[TensorDictModule, TensorDictModule]:
    """(before the actor) the scripted person's action into ``("human", "scripted")``;
    (after it) ``("human", "action") = clip(scripted + ("human", "correction"), -1, 1)``."""
    scripted = _numpy_module(
        ScriptedHuman(config).act_batch, (HUMAN, "observation"), (HUMAN, "scripted")
    )
    combine = TensorDictModule(
        lambda base, correction: (base + correction).clamp(-1.0, 1.0),
        in_keys=[(HUMAN, "scripted"), (HUMAN, "correction")],
        out_keys=[(HUMAN, "action")],
    )
    return scripted, combine


class CentralisedValue(nn.Module):
    """MAPPO's critic: one MLP on both groups' observations, concatenated."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, human: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([human, robot], dim=-1))


def make_multi_agent_env(
    config: EnvConfig, num_envs: int, reward: AdversaryReward, face: str = "multi"
) -> TransformedEnv:
    """The adversary's multi-agent env: ``BatchedMultiAgentTorchRLEnv`` (``face="multi"``,
    N envs in one object) or a ``SerialEnv`` of N ``PettingZooWrapper`` envs
    (``face="pettingzoo"``), with ``AdversaryRewardTransform``."""
    if face == "multi":
        from fa_marl.envs.batched_faces import BatchedMultiAgentTorchRLEnv

        base = BatchedMultiAgentTorchRLEnv(config, num_envs)
    elif face == "pettingzoo":
        from fa_marl.envs.torchrl_face import multi_agent_env

        base = SerialEnv(num_envs, lambda: multi_agent_env(config))
    else:
        raise ValueError(f"face must be one of {MULTI_FACES}, got {face!r}")
    return TransformedEnv(base, AdversaryRewardTransform(config, reward))
