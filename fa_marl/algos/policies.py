"""The robot-side policy interface, the registry of policies by name, and the simple ones.

A policy maps robot_0's observation to robot_0's action. It declares the action mode it
speaks (``"velocity"`` or ``"goal"``, see ``EnvConfig.robot_action``) and whether it needs
privileged information: a privileged policy also receives the live ``FollowAheadEnv``
(ground truth: poses, scenario, snapshots); the others never touch it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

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


_REGISTRY: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str):
    """Class decorator: make a policy constructible by ``make_policy(name, config)``."""

    def decorate(cls):
        if name in _REGISTRY:
            raise ValueError(f"a policy named {name!r} is already registered")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return decorate


def policy_names() -> list[str]:
    _load_plugins()
    return sorted(_REGISTRY)


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name``; an unknown name lists the known ones."""
    _load_plugins()
    if name not in _REGISTRY:
        raise KeyError(f"unknown policy {name!r}; known policies: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]


def make_policy(name: str, config: EnvConfig, **kwargs: Any) -> Policy:
    return policy_class(name)(config, **kwargs)


def _load_plugins() -> None:
    """Import the modules that register the learned policies."""
    import importlib

    for module in ("fa_marl.algos.hinn_policy", "fa_marl.algos.oracle"):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as err:
            if err.name != module:
                raise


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
