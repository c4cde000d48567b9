"""Library faces of ``BatchedFollowAheadEnv``: TorchRL ``EnvBase`` (robot-only or both
groups) with ``batch_size=[N]``, and a Gymnasium ``VectorEnv`` (robot-only).

Imported on demand (torchrl is not imported by ``fa_marl.envs``).

In the robot-only faces the person policy walks human_0 inside, for all N envs at once if
it has ``act_batch(observations (N, size)) -> (N, 2)`` (``ScriptedHuman``, the default),
else env by env through ``act(observation)``; one policy object serves all N envs, so it
must keep no per-episode state (the scripted person keeps none). Privileged people (which
need a live single env) are refused.

TorchRL keys are those of ``fa_marl.envs.torchrl_face`` with a leading [N]: ``observation``
[N, obs], ``action`` [N, 2], ``("next", "reward")`` [N, 1], ``done``/``terminated``/
``truncated`` [N, 1], ``("info", KEY)`` [N]; the multi-agent face nests them under the
groups ``robot`` and ``human`` ([N, 1, ...], as ``PettingZooWrapper`` lays them out) with the
done flags at the root and in each group. Partial resets follow TorchRL's ``"_reset"``
mask, so ``rollout(..., break_when_any_done=False)`` and collectors restart finished envs
only. Seeding: ``set_seed(s)`` makes the next reset of env i draw the scenario
``FollowAheadEnv().reset(seed=s + i)`` draws.

The Gymnasium face autoresets in ``AutoresetMode.SAME_STEP``: an env whose episode ends on
a step is reset within that step; the step returns its new first observation, and the
last observation and info under ``infos["final_obs"]`` and ``infos["final_info"]`` (with
their ``_final_obs``/``_final_info`` masks). Every env steps on every call, which is what
lets all N step in one batch (``NEXT_STEP`` would hold the finished envs back a step). It
matches ``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=AutoresetMode.SAME_STEP)``
over ``RobotOnlyEnv`` step for step (``tests/test_batched_faces.py``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from fa_marl.config import EnvConfig
from fa_marl.envs.batched import BatchedFollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, INFO_KEYS, ROBOT_AGENT, _obs_box
from fa_marl.envs.scripted_human import ScriptedHuman

GROUPS = {"robot": ROBOT_AGENT, "human": HUMAN_AGENT}


class BatchedPerson:
    """A person policy acting for N envs: batched when it can, env by env otherwise."""

    def __init__(self, person: Any, config: EnvConfig) -> None:
        person = person if person is not None else ScriptedHuman(config)
        if getattr(person, "privileged", False):
            raise ValueError(
                "a privileged person policy reads a live single env; the batched env cannot "
                "hand it one (use FollowAheadEnv / RobotOnlyEnv)"
            )
        self.person = person

    def act(self, observations: np.ndarray) -> np.ndarray:
        if hasattr(self.person, "act_batch"):
            return self.person.act_batch(observations)
        return np.stack([np.asarray(self.person.act(o), np.float32) for o in observations])


def _reset_mask(tensordict: TensorDictBase | None, n: int) -> np.ndarray | None:
    reset = None if tensordict is None else tensordict.get("_reset", None)
    if reset is None:
        return None
    return reset.reshape(n, -1).any(-1).cpu().numpy()


def _done_spec(shape, device) -> Composite:
    return Composite(
        {
            key: Categorical(2, shape=shape, dtype=torch.bool, device=device)
            for key in ("done", "terminated", "truncated")
        },
        shape=shape[:-1],
        device=device,
    )


def _obs_spec(box: gym.spaces.Box, shape, device) -> Bounded:
    low = torch.as_tensor(box.low).expand(shape)
    high = torch.as_tensor(box.high).expand(shape)
    return Bounded(low=low, high=high, shape=shape, dtype=torch.float32, device=device)


class _BatchedTorchRLBase(EnvBase):
    """Shared by the two TorchRL faces: the batched env, seeds and partial resets."""

    def __init__(self, config: EnvConfig | None, num_envs: int, device) -> None:
        self.batched = BatchedFollowAheadEnv(config, num_envs)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.config = self.batched.config
        n = num_envs
        self._boxes = {
            ROBOT_AGENT: _obs_box(self.batched.robot_layout.size, self._lidar_slice("robot")),
            HUMAN_AGENT: _obs_box(self.batched.human_layout.size, self._lidar_slice("human")),
        }
        self._next_seed: int | None = None
        self._n = n
        self._info_keys: tuple[str, ...] = INFO_KEYS
        self._agent: str | None = None  #: the agent a single-agent face exposes

    def _lidar_slice(self, group: str) -> slice:
        layout = self.batched.robot_layout if group == "robot" else self.batched.human_layout
        return layout.slices["lidar"]

    def set_single_agent_specs(self, agent: str, info_keys) -> None:
        """The specs of a face that exposes one agent at the root: its observation [N, obs],
        action [N, 2] in [-1, 1], reward [N, 1], done flags [N, 1], ``("info", KEY)`` [N]."""
        n = self._n
        self._agent, self._info_keys = agent, tuple(info_keys)
        layout = self.batched.robot_layout if agent == ROBOT_AGENT else self.batched.human_layout
        self.observation_spec = Composite(
            observation=_obs_spec(self._boxes[agent], (n, layout.size), self.device),
            info=Composite(
                {key: Unbounded(shape=(n,), dtype=torch.float32) for key in info_keys},
                shape=(n,),
                device=self.device,
            ),
            shape=(n,),
            device=self.device,
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, 2), dtype=torch.float32, device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        self.done_spec = _done_spec((n, 1), self.device)

    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed

    def _batched_reset(self, tensordict):
        mask = _reset_mask(tensordict, self._n)
        seed, self._next_seed = self._next_seed, None
        return mask, self.batched.reset(seed=seed, mask=mask)

    def _info_td(self, info: dict[str, np.ndarray], shape) -> TensorDict:
        return TensorDict(
            {
                key: torch.as_tensor(info[key], dtype=torch.float32).reshape(shape)
                for key in self._info_keys
            },
            batch_size=shape,
            device=self.device,
        )

    def _single_agent_out(self, obs, info, flags) -> TensorDict:
        """A single-agent face's reset/step output (``set_single_agent_specs``'s keys)."""
        out = {
            "observation": torch.from_numpy(obs[self._agent]).to(self.device),
            "info": self._info_td(info, (self._n,)),
            **{k: v.to(self.device) for k, v in flags.items()},
        }
        return TensorDict(out, batch_size=(self._n,), device=self.device)

    def _flags(self, terminated, truncated, shape) -> dict[str, torch.Tensor]:
        term = torch.as_tensor(terminated, dtype=torch.bool).reshape(shape)
        trunc = torch.as_tensor(truncated, dtype=torch.bool).reshape(shape)
        return {"done": term | trunc, "terminated": term, "truncated": trunc}


class BatchedRobotTorchRLEnv(_BatchedTorchRLBase):
    """robot_0 of N envs as one TorchRL env, ``batch_size=[N]``; ``person`` walks human_0."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        num_envs: int = 1,
        person: Any = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(config, num_envs, device)
        self.person = BatchedPerson(person, self.config)
        self.set_single_agent_specs(ROBOT_AGENT, INFO_KEYS)
        self._human_obs: np.ndarray | None = None

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask, (obs, info) = self._batched_reset(tensordict)
        self._human_obs = obs[HUMAN_AGENT]
        flags = self._flags(np.zeros(self._n, bool), np.zeros(self._n, bool), (self._n, 1))
        return self._single_agent_out(obs, info, flags)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        robot = tensordict.get("action").detach().cpu().numpy()
        human = self.person.act(self._human_obs)
        obs, rewards, terminated, truncated, info = self.batched.step(robot, human)
        self._human_obs = obs[HUMAN_AGENT]
        out = self._single_agent_out(obs, info, self._flags(terminated, truncated, (self._n, 1)))
        out["reward"] = torch.as_tensor(
            rewards[ROBOT_AGENT], dtype=torch.float32, device=self.device
        ).reshape(self._n, 1)
        return out


class BatchedMultiAgentTorchRLEnv(_BatchedTorchRLBase):
    """Both agents of N envs as TorchRL groups ``robot`` and ``human``, ``batch_size=[N]``."""

    def __init__(
        self, config: EnvConfig | None = None, num_envs: int = 1, device: str | torch.device = "cpu"
    ) -> None:
        super().__init__(config, num_envs, device)
        n = num_envs
        sizes = {
            "robot": self.batched.robot_layout.size,
            "human": self.batched.human_layout.size,
        }
        self.observation_spec = Composite(
            {
                group: Composite(
                    observation=_obs_spec(self._boxes[agent], (n, 1, sizes[group]), self.device),
                    info=Composite(
                        {k: Unbounded(shape=(n, 1), dtype=torch.float32) for k in INFO_KEYS},
                        shape=(n, 1),
                        device=self.device,
                    ),
                    shape=(n, 1),
                    device=self.device,
                )
                for group, agent in GROUPS.items()
            },
            shape=(n,),
            device=self.device,
        )
        self.action_spec = Composite(
            {
                group: Composite(
                    action=Bounded(-1.0, 1.0, shape=(n, 1, 2), dtype=torch.float32),
                    shape=(n, 1),
                    device=self.device,
                )
                for group in GROUPS
            },
            shape=(n,),
            device=self.device,
        )
        self.reward_spec = Composite(
            {
                group: Composite(
                    reward=Unbounded(shape=(n, 1, 1), dtype=torch.float32),
                    shape=(n, 1),
                    device=self.device,
                )
                for group in GROUPS
            },
            shape=(n,),
            device=self.device,
        )
        done = _done_spec((n, 1), self.device)
        for group in GROUPS:
            done[group] = _done_spec((n, 1, 1), self.device)
        self.done_spec = done

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        _, (obs, info) = self._batched_reset(tensordict)
        none = np.zeros(self._n, bool)
        return self._out(obs, info, None, none, none)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = [
            tensordict.get((group, "action")).detach().cpu().numpy().reshape(self._n, 2)
            for group in GROUPS
        ]
        obs, rewards, terminated, truncated, info = self.batched.step(*actions)
        return self._out(obs, info, rewards, terminated, truncated)

    def _out(self, obs, info, rewards, terminated, truncated) -> TensorDict:
        n = self._n
        out: dict[str, Any] = self._flags(terminated, truncated, (n, 1))
        for group, agent in GROUPS.items():
            entry = {
                "observation": torch.from_numpy(obs[agent]).reshape(n, 1, -1),
                "info": self._info_td(info, (n, 1)),
                **self._flags(terminated, truncated, (n, 1, 1)),
            }
            if rewards is not None:
                entry["reward"] = torch.as_tensor(rewards[agent], dtype=torch.float32).reshape(
                    n, 1, 1
                )
            out[group] = TensorDict(entry, batch_size=(n, 1))
        return TensorDict(out, batch_size=(n,), device=self.device)


class BatchedRobotVectorEnv(VectorEnv):
    """robot_0 of N envs as a Gymnasium ``VectorEnv`` (``AutoresetMode.SAME_STEP``)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, config: EnvConfig | None = None, num_envs: int = 1, person: Any = None):
        self.batched = BatchedFollowAheadEnv(config, num_envs)
        self.config = self.batched.config
        self.num_envs = num_envs
        self.person = BatchedPerson(person, self.config)
        layout = self.batched.robot_layout
        self.single_observation_space = _obs_box(layout.size, layout.slices["lidar"])
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._human_obs: np.ndarray | None = None

    def reset(self, *, seed=None, options=None):
        """Reset every env (``seed``: an int s seeds env i with s + i, or one per env)."""
        obs, info = self.batched.reset(seed=seed, options=options)
        self._human_obs = obs[HUMAN_AGENT]
        return obs[ROBOT_AGENT], self._infos(info)

    def step(self, actions):
        """One step of every env; an env whose episode ends resets in the same step, its
        last observation and info in ``infos["final_obs"]`` / ``infos["final_info"]``."""
        human = self.person.act(self._human_obs)
        obs, rewards, terminated, truncated, info = self.batched.step(actions, human)
        infos = self._infos(info)
        done = terminated | truncated
        if done.any():
            final = {}
            for i in np.flatnonzero(done):
                final_info = {key: float(info[key][i]) for key in INFO_KEYS}
                final_obs = obs[ROBOT_AGENT][i].copy()
                final = self._add_info(final, {"final_obs": final_obs, "final_info": final_info}, i)
            obs, info = self.batched.reset(mask=done)
            for key in INFO_KEYS:  # a restarted env reports its reset info
                infos[key] = np.where(done, info[key], infos[key])
            infos.update(final)
        self._human_obs = obs[HUMAN_AGENT]
        return obs[ROBOT_AGENT], rewards[ROBOT_AGENT].astype(float), terminated, truncated, infos

    def _infos(self, info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for key in INFO_KEYS:
            out[key] = np.asarray(info[key], dtype=float)
            out["_" + key] = np.ones(self.num_envs, bool)
        return out
