"""TorchRL faces of the follow-ahead env, built by one constructor, ``make_torchrl_env``.

Imported on demand (``from fa_marl.envs.torchrl_face import make_torchrl_env``):
``import fa_marl.envs`` does not import torchrl.

Two modes:

``mode="robot"`` (single agent, for TD3/World-Model learners and TorchRL's sota scripts)
    robot_0 alone, the person policy walking human_0 inside (``ScriptedHuman`` by default;
    any object with ``reset(seed)`` and ``act(observation, env=None)``, e.g.
    ``fa_marl.algos.people.make_person("scripted", config)``). Keys at the ROOT, as TorchRL's
    single-agent modules and losses expect them:

    ==============================  ==========================================================
    ``"observation"``               robot_0's observation, float32 ``[obs]``
                                    (``fa_marl.envs.observation.robot_layout``)
    ``"action"``                    float32 ``[2]`` in [-1, 1] (velocities or a goal, as
                                    ``config.robot_action`` says)
    ``("next", "reward")``          float32 ``[1]``, robot_0's reward
    ``"done"``, ``"terminated"``,   bool ``[1]`` (done = terminated or truncated)
    ``"truncated"``
    ``("info", KEY)``               float32 scalars: robot_0's numeric infos (``distance``,
                                    ``in_front_zone``, ``person_collision``, ...), present at
                                    reset and at every step
    ``"human_observation"``         only with ``human_observation=True``: human_0's
                                    observation, float32 ``[80]`` at the defaults
                                    (``human_layout``), privileged information for a critic
    ==============================  ==========================================================

    Seeding: ``env.set_seed(s)`` (or ``make_torchrl_env(seed=s)``) makes the NEXT reset draw
    the scenario ``parallel_env().reset(seed=s)`` draws; later resets continue that scenario
    stream, as the raw env's unseeded resets do.

``mode="multi"`` (both agents, for adversarial training)
    TorchRL's ``PettingZooWrapper`` over ``parallel_env(config)``: groups ``"robot"`` and
    ``"human"``, keys nested (``("robot", "observation")`` of shape ``[1, obs]``,
    ``("robot", "action")`` ``[1, 2]``, ``("next", "robot", "reward")`` ``[1, 1]``,
    ``("robot", "info", KEY)``). ``person`` is not used: the human group is an agent here.
    Drive it with the scripted person like this::

        from fa_marl.config import EnvConfig
        from fa_marl.envs import ScriptedHuman
        from fa_marl.envs.torchrl_face import make_torchrl_env, scripted_human_module

        config = EnvConfig(max_steps=50)
        env = make_torchrl_env(config, mode="multi", seed=0)
        human = scripted_human_module(ScriptedHuman(config))  # writes ("human", "action")

        def policy(td):
            td["robot", "action"] = env.full_action_spec["robot", "action"].rand()
            return human(td)

        rollout = env.rollout(50, policy)
        rollout["next", "robot", "reward"]  # [T, 1, 1]

Why a thin ``EnvBase`` for the robot face instead of ``GymWrapper(robot_env(config))``: both
pass ``check_env_specs``; ``GymWrapper``'s default info reader fails on this env's float
infos (it needs a custom reader), and ``GymWrapper.set_seed`` resets at once so its next
reset is unseeded, where the thin env seeds by scenario as described above. Speed is the
same within the noise of a loaded 2-core machine (``docs/learners.md``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, INFO_KEYS
from fa_marl.envs.robot_only import ActionRepeat, RobotOnlyEnv

MODES = ("robot", "multi")


def make_torchrl_env(
    config: EnvConfig | None = None,
    mode: str = "robot",
    person: Any = None,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    action_repeat: int = 1,
    human_observation: bool = False,
    **overrides: Any,
) -> EnvBase:
    """A TorchRL env of the follow-ahead task (see the module docstring for the keys).

    Args:
        config: env config (default ``EnvConfig()``); ``overrides`` replace fields of it
            (e.g. ``robot_action="goal"``).
        mode: ``"robot"`` (single agent, root keys, ``person`` walks human_0 inside) or
            ``"multi"`` (``PettingZooWrapper``, groups ``robot`` and ``human``).
        person: the person policy of the robot mode (default: ``ScriptedHuman``).
        device: the TorchRL device of the returned tensors.
        seed: if given, ``set_seed(seed)``: the first reset draws that seed's scenario.
        action_repeat: robot mode only: each action is held for this many env steps
            (``fa_marl.envs.robot_only.ActionRepeat``; rewards summed, ``("next", "info",
            "step")`` still counts real env steps).
        human_observation: robot mode only: also return human_0's observation under
            ``"human_observation"`` (what the person acts on; for an asymmetric critic).
    """
    config = config or EnvConfig()
    if overrides:
        config = config.replace(**overrides)
    if mode == "robot":
        env: EnvBase = RobotTorchRLEnv(
            config,
            person=person,
            device=device,
            action_repeat=action_repeat,
            human_observation=human_observation,
        )
    elif mode == "multi":
        if action_repeat != 1:
            raise ValueError("action_repeat is for mode='robot' only")
        if human_observation:
            raise ValueError(
                "human_observation is for mode='robot' only: in mode='multi' it is the human "
                "group's observation"
            )
        if person is not None:
            raise ValueError(
                "person is used in mode='robot' only: in mode='multi' the human group is an "
                "agent of the env (drive it with scripted_human_module, or learn it)"
            )
        env = multi_agent_env(config, device=device)
    else:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if seed is not None:
        env.set_seed(seed)
    return env


def multi_agent_env(
    config: EnvConfig | None = None, device: str | torch.device = "cpu", return_state: bool = False
) -> EnvBase:
    """``PettingZooWrapper`` over ``parallel_env(config)`` (groups ``robot`` and ``human``),
    seeded as the robot face is (``set_seed(s)``: the next reset draws scenario ``s``).
    ``return_state`` adds the global ``"state"`` (for centralised critics)."""
    import warnings

    from fa_marl.envs import parallel_env

    with warnings.catch_warnings():  # "tested with pettingzoo 1.24.3": it works with 1.27
        warnings.filterwarnings("ignore", message=".*PettingZoo.*", category=UserWarning)
        return MultiAgentTorchRLEnv(
            parallel_env(config or EnvConfig()),
            return_state=return_state,
            use_mask=False,
            device=device,
        )


class MultiAgentTorchRLEnv(PettingZooWrapper):
    """Both agents of the follow-ahead env as TorchRL groups ``robot`` and ``human``;
    ``set_seed(s)`` seeds the next reset (``PettingZooWrapper`` itself resets at once, so a
    rollout's own reset would then draw the scenario after ``s``)."""

    _next_seed: int | None = None

    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        if self._next_seed is not None and kwargs.get("seed") is None:
            kwargs["seed"], self._next_seed = self._next_seed, None
        return super()._reset(tensordict, **kwargs)


class RobotTorchRLEnv(EnvBase):
    """robot_0 as a single-agent TorchRL env (``fa_marl.envs.RobotOnlyEnv`` inside);
    ``human_observation`` adds human_0's observation to every reset and step output."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        person: Any = None,
        device: str | torch.device = "cpu",
        action_repeat: int = 1,
        human_observation: bool = False,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self._robot_env = RobotOnlyEnv(config, person=person)
        self.gym_env = (
            ActionRepeat(self._robot_env, action_repeat) if action_repeat > 1 else self._robot_env
        )
        self.config = self._robot_env.config
        self._info_keys = tuple(INFO_KEYS)
        self._human_observation = human_observation
        human = {}
        if human_observation:
            human_space = self._robot_env.parallel.observation_space(HUMAN_AGENT)
            human["human_observation"] = self._box_spec(human_space)
        self.observation_spec = Composite(
            observation=self._box_spec(self._robot_env.observation_space),
            **human,
            info=Composite(
                {
                    key: Unbounded(shape=(), dtype=torch.float32, device=self.device)
                    for key in self._info_keys
                },
                device=self.device,
            ),
            device=self.device,
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(2,), dtype=torch.float32, device=self.device)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32, device=self.device)
        self.done_spec = Composite(
            done=Categorical(2, shape=(1,), dtype=torch.bool, device=self.device),
            terminated=Categorical(2, shape=(1,), dtype=torch.bool, device=self.device),
            truncated=Categorical(2, shape=(1,), dtype=torch.bool, device=self.device),
            device=self.device,
        )
        self._next_seed: int | None = None

    def _box_spec(self, space) -> Bounded:
        """A float32 TorchRL spec of a Gymnasium ``Box``."""
        return Bounded(
            low=torch.as_tensor(space.low),
            high=torch.as_tensor(space.high),
            shape=space.shape,
            dtype=torch.float32,
            device=self.device,
        )

    @property
    def parallel(self):
        """The ``FollowAheadEnv`` inside (poses, snapshots, rendering)."""
        return self._robot_env.parallel

    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        seed, self._next_seed = self._next_seed, None
        obs, info = self.gym_env.reset(seed=seed)
        return self._out(obs, None, False, False, info)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy()
        obs, reward, terminated, truncated, info = self.gym_env.step(action)
        return self._out(obs, reward, terminated, truncated, info)

    def _out(self, obs, reward, terminated: bool, truncated: bool, info) -> TensorDictBase:
        """The reset/step output (the env's arrays are fresh copies: no aliasing)."""
        device = self.device
        infos = torch.from_numpy(np.array([info[k] for k in self._info_keys], dtype=np.float32))
        flags = torch.tensor([[terminated or truncated], [terminated], [truncated]])
        out = {
            "observation": torch.from_numpy(obs).to(device),
            "info": TensorDict(
                dict(zip(self._info_keys, infos.to(device).unbind(0))), batch_size=(), device=device
            ),
            "done": flags[0].to(device),
            "terminated": flags[1].to(device),
            "truncated": flags[2].to(device),
        }
        if self._human_observation:
            out["human_observation"] = torch.from_numpy(self._robot_env.human_observation).to(
                device
            )
        if reward is not None:
            out["reward"] = torch.tensor([reward], dtype=torch.float32, device=device)
        return TensorDict(out, batch_size=(), device=device)

    def render(self):
        return self.gym_env.render()

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.gym_env.close()
        super().close(raise_if_closed=raise_if_closed)


def scripted_human_module(person: Any):
    """A ``TensorDictModule``-like callable that writes ``("human", "action")`` from
    ``("human", "observation")`` with a person policy (``ScriptedHuman`` or any object with
    ``act(observation)``), for the multi-agent face. Non-privileged people only: the
    TorchRL face does not hand the live env to a policy."""
    if getattr(person, "privileged", False):
        raise ValueError("a privileged person policy needs the live env; use mode='robot'")

    def module(td: TensorDictBase) -> TensorDictBase:
        obs = td.get(("human", "observation"))
        flat = obs.reshape(-1, obs.shape[-1]).detach().cpu().numpy()
        actions = np.stack([np.asarray(person.act(o), dtype=np.float32) for o in flat])
        td.set(
            ("human", "action"),
            torch.as_tensor(actions, device=obs.device).reshape(*obs.shape[:-1], 2),
        )
        return td

    return module


__all__ = [
    "MODES",
    "RobotTorchRLEnv",
    "make_torchrl_env",
    "multi_agent_env",
    "scripted_human_module",
]
