"""The ``world-model`` policy: V, M and C of a World Model checkpoint acting in goal mode.

Loads the shipped ``fa_marl/checkpoints/world_model_v3.pt`` by default, any other with
``checkpoint=PATH`` (``--policy-arg checkpoint=PATH``), e.g. a run folder's
``checkpoints/best.pt``. ``CheckpointedPolicy`` checks the file against its manifest and the
observation layout against the env; ``agent.parts_from_payload`` / ``check_parts`` refuse
parts that do not belong together (``WorldModelMismatchError``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointedPolicy, CheckpointError
from fa_marl.algos.policies import register_policy
from fa_marl.config import EnvConfig


class _WorldModelPolicy(CheckpointedPolicy):
    method = "world-model"
    train_hint: ClassVar[str] = "train one with `fa-marl train world-model`"

    @classmethod
    def from_parts(cls, config: EnvConfig, vae, m, shape, params) -> _WorldModelPolicy:
        """A policy around parts in memory (the training loop's evaluations)."""
        from fa_marl.algos.world_model.agent import WorldModelAgent

        policy = cls.__new__(cls)
        policy.init_unloaded(config)
        policy.agent = WorldModelAgent(config, vae, m, shape, params)
        return policy

    def load_payload(self, payload: Any) -> None:
        from fa_marl.algos.world_model.agent import WorldModelAgent, parts_from_payload

        vae, m, shape, params = parts_from_payload(payload)
        if payload.get("mode") != self.action_mode:
            raise CheckpointError(
                f"checkpoint holds a {payload.get('mode')}-mode World Model; "
                f"{type(self).__name__} acts in {self.action_mode} mode"
            )
        self.agent = WorldModelAgent(self.config, vae, m, shape, params)

    def reset(self, seed: int | None = None) -> None:
        self.agent.reset()

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        return self.agent.act(observation)


@register_policy("world-model")
class WorldModelPolicy(_WorldModelPolicy):
    """World Model (V + MDN-RNN + CMA-ES controller) choosing the goal in the person's frame."""

    action_mode = "goal"
    default_checkpoint = SHIPPED_DIR / "world_model_v3.pt"


@register_policy("world-model-velocity")
class WorldModelVelocityPolicy(_WorldModelPolicy):
    """The velocity-mode World Model (no shipped checkpoint: pass ``checkpoint=PATH``)."""

    action_mode = "velocity"


def policy_for_mode(mode: str) -> type[_WorldModelPolicy]:
    return {"goal": WorldModelPolicy, "velocity": WorldModelVelocityPolicy}[mode]
