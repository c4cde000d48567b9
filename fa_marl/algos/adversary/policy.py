"""The ``adversary`` person policy: a PPO-trained human_0 (``fa-marl train adversary``).

It walks deterministically (the mean of its TanhNormal) from human_0's observation alone;
a residual adversary (the default) adds that action to the scripted person's.
Loading, the SHA-256 check against the manifest and the refusal of a checkpoint made for
another observation layout are ``CheckpointedPolicy``'s (``agent = "human_0"``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch

from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointedPolicy, CheckpointError
from fa_marl.algos.people import register_person
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT
from fa_marl.envs.observation import human_layout
from fa_marl.envs.scripted_human import ScriptedHuman


@register_person("adversary")
class AdversaryPerson(CheckpointedPolicy):
    """A learned adversarial person (its checkpoint: ``checkpoint=PATH``, default shipped)."""

    method = "adversary"
    agent: ClassVar[str] = HUMAN_AGENT
    default_checkpoint = SHIPPED_DIR / "adversary_v2.pt"
    train_hint: ClassVar[str] = "train one with `fa-marl train adversary`"
    privileged = False

    @classmethod
    def from_actor(cls, config: EnvConfig, actor, residual: bool = False) -> AdversaryPerson:
        """A person around an actor in memory (the training loop's evaluations)."""
        person = cls.__new__(cls)
        person.init_unloaded(config)
        person.actor = actor
        person._set_residual(residual)
        return person

    @classmethod
    def from_payload(cls, config: EnvConfig, payload: dict[str, Any]) -> AdversaryPerson:
        """A person from a policy payload in memory (``train.policy_payload``): the training
        loop's evaluations, whichever face trained the actor."""
        person = cls.__new__(cls)
        person.init_unloaded(config)
        person.load_payload(payload)
        return person

    def _set_residual(self, residual: bool) -> None:
        #: a residual adversary adds its action to the scripted person's
        self.scripted = ScriptedHuman(self.config) if residual else None

    def load_payload(self, payload: Any) -> None:
        from fa_marl.algos.adversary.config import AdversaryConfig
        from fa_marl.algos.adversary.train import PAYLOAD_FORMAT, make_actor

        if not isinstance(payload, dict) or payload.get("format") != PAYLOAD_FORMAT:
            raise CheckpointError(
                f"checkpoint {self.checkpoint or ''} is not an adversary actor ({PAYLOAD_FORMAT})"
            )
        cfg = AdversaryConfig(hidden_sizes=tuple(payload["hidden_sizes"]))
        self.actor = make_actor(cfg, human_layout(self.config).size)
        try:
            self.actor.load_state_dict(payload["actor"])
        except RuntimeError as err:
            raise CheckpointError(f"adversary actor weights do not fit: {err}") from None
        self._set_residual(bool(payload.get("residual", False)))

    def reset(self, seed: int | None = None) -> None:
        """The person keeps no state between steps."""

    def describe(self) -> dict[str, Any]:
        return {
            "checkpoint": str(self.checkpoint) if self.checkpoint else None,
            "residual": self.scripted is not None,
        }

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = torch.as_tensor(np.asarray(observation, dtype=np.float32))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = self.actor(TensorDict({"observation": obs}, batch_size=()))
        action = td["action"].numpy()
        if self.scripted is not None:
            action = np.clip(self.scripted.act(observation) + action, -1.0, 1.0)
        return action.astype(np.float32)

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """``act`` for N observations (N, 80) at once (the batched env's people)."""
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = torch.as_tensor(np.asarray(observations, dtype=np.float32))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = self.actor(TensorDict({"observation": obs}, batch_size=(len(obs),)))
        action = td["action"].numpy()
        if self.scripted is not None:
            action = np.clip(self.scripted.act_batch(observations) + action, -1.0, 1.0)
        return action.astype(np.float32)


class MixedPeople:
    """People for N batched envs: the adversary in envs ``0 .. k - 1``, the scripted person
    in the others (``act_batch`` only: it serves the batched faces)."""

    privileged = False

    def __init__(self, config: EnvConfig, adversary: AdversaryPerson, k: int) -> None:
        self.scripted = ScriptedHuman(config)
        self.adversary = adversary
        self.k = int(k)

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        actions = self.scripted.act_batch(observations)
        if self.k:
            actions[: self.k] = self.adversary.act_batch(observations[: self.k])
        return actions


class EpisodeMixedPeople:
    """One env's person, drawn anew each episode: the adversary with probability
    ``fraction``, else the scripted person. The draws come from a stream seeded at the
    env's seeded resets, so a seeded run meets the same people in the same episodes."""

    privileged = False

    def __init__(self, config: EnvConfig, adversary: AdversaryPerson, fraction: float) -> None:
        self.scripted = ScriptedHuman(config)
        self.adversary = adversary
        self.fraction = float(fraction)
        self.current: Any = self.scripted
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0xADE])
        adversarial = self._rng.random() < self.fraction
        self.current = self.adversary if adversarial else self.scripted
        self.current.reset(seed=seed)

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        return self.current.act(observation, env)


@register_person("adversary-r2")
class AdversaryRound2Person(AdversaryPerson):
    """The adversary of the second round: trained from scratch against the ``td3`` robot on
    the multi-agent face (``fa-marl train adversary --face multi --robot td3``)."""

    default_checkpoint = SHIPPED_DIR / "adversary_r2.pt"
    train_hint: ClassVar[str] = "train one with `fa-marl train adversary --robot td3`"


@register_person("adversary-r3")
class AdversaryRound3Person(AdversaryPerson):
    """The adversary of the third round: trained from scratch against the ``td3-robust``
    robot (v2) on the multi-agent face (``fa-marl train adversary --face multi --robot
    td3-robust``)."""

    default_checkpoint = SHIPPED_DIR / "adversary_r3.pt"
    train_hint: ClassVar[str] = "train one with `fa-marl train adversary --robot td3-robust`"
