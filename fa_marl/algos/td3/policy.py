"""The TD3 policies: ``td3`` (goal mode, the default) and ``td3-velocity``; and
``TD3PrivilegedPolicy`` (not registered), whose actor also reads human_0's observation from
the live env: a diagnostic, and the teacher of ``td3-robust`` (``fa_marl.algos.td3.student``).

Each loads an actor written by the TD3 training loop (``fa-marl train td3``): the shipped one
in ``fa_marl/checkpoints/`` by default, any other with ``checkpoint=PATH``
(``--policy-arg checkpoint=PATH``). Loading, the SHA-256 check against the manifest, and the
refusal of a checkpoint made for the other action mode or another observation layout are
``CheckpointedPolicy``'s; what is here is only the actor and ``act``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch

from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointedPolicy, CheckpointError
from fa_marl.algos.policies import register_policy
from fa_marl.config import EnvConfig

PAYLOAD_FORMAT = "fa_marl.td3.actor/1"


class _TD3Policy(CheckpointedPolicy):
    """A TD3 actor acting deterministically (no exploration noise), every
    ``action_repeat``-th step of an episode (the actor's training setting, from the
    checkpoint; 1: every step), holding its action in between."""

    method = "td3"
    train_hint: ClassVar[str] = "train one with `fa-marl train td3`"
    action_repeat: int = 1
    sees_person: ClassVar[bool] = False  # the actor reads human_0's observation too

    @classmethod
    def from_actor(cls, config: EnvConfig, actor, action_repeat: int = 1) -> _TD3Policy:
        """A policy around an actor in memory (the training loop's evaluations)."""
        policy = cls.__new__(cls)
        policy.init_unloaded(config)
        policy.actor = actor.eval()
        policy.action_repeat = action_repeat
        return policy

    def reset(self, seed: int | None = None) -> None:
        self._held, self._held_for = None, 0

    def load_payload(self, payload: Any) -> None:
        from fa_marl.algos.td3.config import TD3Config
        from fa_marl.algos.td3.factories import make_actor

        if not isinstance(payload, dict) or payload.get("format") != PAYLOAD_FORMAT:
            raise CheckpointError(
                f"checkpoint {self.checkpoint or ''} is not a TD3 actor ({PAYLOAD_FORMAT})"
            )
        if bool(payload.get("actor_sees_person", False)) != self.sees_person:
            raise CheckpointError(
                f"checkpoint {self.checkpoint or ''} holds an actor that "
                + ("reads" if payload.get("actor_sees_person") else "does not read")
                + " human_0's observation; load it with "
                + ("TD3PrivilegedPolicy" if payload.get("actor_sees_person") else "td3")
            )
        if payload["mode"] != self.action_mode:
            raise CheckpointError(
                f"checkpoint holds a {payload['mode']}-mode actor; {type(self).__name__} acts "
                f"in {self.action_mode} mode"
            )
        box = payload.get("goal_box")
        cfg = TD3Config(
            mode=self.action_mode,
            hidden_sizes=tuple(payload["hidden_sizes"]),
            goal_box=None if box is None else tuple(box),
            critic_sees_person=self.sees_person,
            actor_sees_person=self.sees_person,
        )
        self.actor = make_actor(cfg, self.config)
        try:
            self.actor.load_state_dict(payload["actor"])
        except RuntimeError as err:
            raise CheckpointError(f"TD3 actor weights do not fit: {err}") from None
        self.actor.eval()
        self.goal_box = cfg.goal_box  # what the actor's tanh spans (None: the whole box)
        self.action_repeat = int(payload.get("action_repeat", 1))

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if self.action_repeat == 1:
            return self._actor_action(observation)
        if getattr(self, "_held_for", 0) == 0:
            self._held = self._actor_action(observation)
            self._held_for = self.action_repeat
        self._held_for -= 1
        return self._held.copy()

    def _actor_inputs(self, observation: np.ndarray) -> dict[str, torch.Tensor]:
        """The actor's input tensors by key (robot_0's observation)."""
        return {"observation": torch.as_tensor(np.asarray(observation, dtype=np.float32))}

    def _actor_action(self, observation: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            outputs = self.actor(**self._actor_inputs(observation))  # all its out_keys
            action = outputs[self.actor.out_keys.index("action")]
            return action.numpy().astype(np.float64)

    def act_batch(self, observations: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
        """``act`` for N observations (N, obs) at once (the batched envs' robots). An actor
        that holds its actions needs ``steps``, each env's step count in its episode (0 at a
        reset): it decides where ``steps % action_repeat == 0`` and repeats its last action
        for that env elsewhere, as ``act`` does for one env."""
        fresh = self._actor_action(observations)
        if self.action_repeat == 1:
            return fresh
        if steps is None:
            raise ValueError(
                f"this TD3 actor holds each action for {self.action_repeat} steps of an "
                "episode: act_batch needs each env's step count (steps=...)"
            )
        decide = np.asarray(steps).reshape(-1).astype(int) % self.action_repeat == 0
        held = getattr(self, "_held_batch", None)
        if held is None or held.shape != fresh.shape:
            held = fresh.copy()
        held[decide] = fresh[decide]
        self._held_batch = held
        return held.copy()


@register_policy("td3")
class TD3Policy(_TD3Policy):
    """TD3 choosing the goal in the person's frame; the navigation stack drives there."""

    action_mode = "goal"
    default_checkpoint = SHIPPED_DIR / "td3_goal_v2.pt"


@register_policy("td3-velocity")
class TD3VelocityPolicy(_TD3Policy):
    """TD3 driving the wheels (linear and turn rate), avoiding obstacles from its lidar."""

    action_mode = "velocity"
    default_checkpoint = SHIPPED_DIR / "td3_velocity_v3.pt"


def policy_for_mode(mode: str) -> type[_TD3Policy]:
    return {"goal": TD3Policy, "velocity": TD3VelocityPolicy}[mode]


class TD3PrivilegedPolicy(_TD3Policy):
    """A diagnostic: a TD3 actor (goal mode) that also reads human_0's observation
    (``TD3Config.actor_sees_person``), taken from the live env each decision. Privileged:
    no robot could run it; not registered (``--policy
    fa_marl.algos.td3.policy:TD3PrivilegedPolicy``). The shipped one (``td3_privileged_v1``)
    is ``td3-robust``'s teacher."""

    action_mode = "goal"
    privileged = True
    sees_person: ClassVar[bool] = True
    default_checkpoint = SHIPPED_DIR / "td3_privileged_v1.pt"

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if env is None:
            raise ValueError(
                "TD3PrivilegedPolicy reads human_0's observation from the live env: run it "
                "where privileged policies get the env (fa-marl eval, run_episode)"
            )
        self._env = env  # read on decision steps only (_actor_inputs)
        return super().act(observation, env)

    def decide(self, observation: np.ndarray, env: Any) -> np.ndarray:
        """The actor's action now (no holding): from robot_0's ``observation`` and human_0's
        view of the live ``env`` (a DAgger teacher's label)."""
        self._env = env
        return self._actor_action(observation)

    def _actor_inputs(self, observation: np.ndarray) -> dict[str, torch.Tensor]:
        from fa_marl.envs.follow_ahead import HUMAN_AGENT

        human = np.asarray(self._env.observe(HUMAN_AGENT), dtype=np.float32)
        return {**super()._actor_inputs(observation), "human_observation": torch.as_tensor(human)}
