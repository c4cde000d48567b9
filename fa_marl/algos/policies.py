"""The robot-side policy interface, the registry of policies by name, and the simple ones.

A policy maps robot_0's observation to robot_0's action. It declares the action mode it
speaks (``"velocity"`` or ``"goal"``, see ``EnvConfig.robot_action``) and whether it needs
privileged information: a privileged policy also receives the live ``FollowAheadEnv``
(ground truth: poses, scenario, snapshots); the others never touch it.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fa_marl.algos.registry import Registry
from fa_marl.config import EnvConfig


class Policy:
    """Base class. Subclasses set ``action_mode`` and implement ``act``."""

    action_mode: ClassVar[str] = "goal"
    privileged: ClassVar[bool] = False

    def __init__(self, config: EnvConfig) -> None:
        if config.robot_action != self.action_mode:
            raise ValueError(
                f"{type(self).__name__} speaks robot_action={self.action_mode!r}, "
                f"but the env config has {config.robot_action!r}"
            )
        self.config = config

    def reset(self, seed: int | None = None) -> None:
        """Called at the start of every episode (clear memory, reseed randomness)."""

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        """robot_0's action (2,) in [-1, 1] for one observation; ``env`` only if privileged."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """What identifies this policy beyond its name and arguments (e.g. a checkpoint's
        hash); recorded in every run folder."""
        return {}


ROBOT_POLICIES = Registry(
    "policy",
    "fa_marl.policies",
    {
        "hinn": "fa_marl.algos.hinn_policy",
        "oracle": "fa_marl.algos.oracle",
        "td3": "fa_marl.algos.td3.policy",
        "td3-velocity": "fa_marl.algos.td3.policy",
        "td3-robust": "fa_marl.algos.td3.student",
        "td3-student": "fa_marl.algos.td3.student",
        "mcts": "fa_marl.algos.mcts.policy",
        "mcts-hinn": "fa_marl.algos.mcts.policy",
        "mcts-cv": "fa_marl.algos.mcts.policy",
        "mcts-oracle": "fa_marl.algos.mcts.policy",
        "mcts-reactive": "fa_marl.algos.mcts.policy",
        "world-model": "fa_marl.algos.world_model.policy",
        "world-model-velocity": "fa_marl.algos.world_model.policy",
    },
)
"""Robot policies by name (see ``fa_marl.algos.registry`` for how names resolve)."""


def register_policy(name: str):
    """Class decorator: make a policy constructible by ``make_policy(name, config)``."""
    return ROBOT_POLICIES.register(name)


def policy_names() -> list[str]:
    return ROBOT_POLICIES.names()


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name`` (or ``module:Class``); an unknown name lists the known
    ones (``KeyError``)."""
    return ROBOT_POLICIES.resolve(name)


def make_policy(name: str, config: EnvConfig, **kwargs: Any) -> Policy:
    """Build a robot policy; bad arguments raise ``PolicyArgumentError`` naming them."""
    return ROBOT_POLICIES.make(name, config, **kwargs)


def heuristic_action(config: EnvConfig, ahead: float, left: float = 0.0) -> np.ndarray:
    """The goal action for a point ``ahead`` m in front of and ``left`` m beside the person."""
    return np.clip(np.array([ahead, left]) / config.goal_range, -1.0, 1.0)


@register_policy("heuristic")
class HeuristicPolicy(Policy):
    """The study's distance heuristic: the goal is the person's position plus an offset
    rotated by the person's heading (default 1.5 m straight ahead, the reward's optimum),
    re-sent to the navigation stack every step. In goal mode the goal is expressed in the
    person's frame, so the action is constant."""

    action_mode = "goal"

    def __init__(self, config: EnvConfig, ahead: float | None = None, left: float = 0.0):
        super().__init__(config)
        for key, value in (("ahead", ahead), ("left", left)):
            if value is not None and not math.isfinite(value):
                raise ValueError(f"heuristic {key} must be a finite distance in m, got {value}")
        self.action = heuristic_action(
            config, config.best_distance if ahead is None else ahead, left
        )

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        return self.action.copy()


@register_policy("idle")
class IdlePolicy(Policy):
    """Never moves: a floor."""

    action_mode = "velocity"

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        return np.zeros(2)


@register_policy("random")
class RandomPolicy(Policy):
    """Uniformly random velocities every step: a floor. Seeded by ``reset(seed)``."""

    action_mode = "velocity"

    def __init__(self, config: EnvConfig) -> None:
        super().__init__(config)
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2)
