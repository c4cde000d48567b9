"""The follow-ahead world and its PettingZoo and Gymnasium faces.

Factories follow PettingZoo's convention: ``parallel_env()`` (native ParallelEnv), ``env()``
(AEC, wrapped with PettingZoo's order-enforcing and out-of-bounds checks) and ``raw_env()``.
"""

from __future__ import annotations

from pettingzoo.utils import parallel_to_aec, wrappers

from fa_marl.common.heap import keep_freed_memory
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import AGENTS, HUMAN_AGENT, ROBOT_AGENT, ActionError, FollowAheadEnv
from fa_marl.envs.robot_only import RobotOnlyEnv
from fa_marl.envs.scripted_human import ScriptedHuman

keep_freed_memory()  # the step's large temporaries reuse heap pages (fa_marl.common.heap)

PARALLEL_ID = "fa_marl/FollowAhead-v0"
GYM_ID = "fa_marl/FollowAheadRobot-v0"


def parallel_env(config: EnvConfig | None = None, render_mode=None, max_cycles=None, **overrides):
    """The native parallel env. ``overrides`` replace fields of ``config`` (e.g.
    ``robot_action="goal"``)."""
    config = (config or EnvConfig()).replace(**overrides) if overrides else config
    return FollowAheadEnv(config, render_mode=render_mode, max_cycles=max_cycles)


def raw_env(config: EnvConfig | None = None, render_mode=None, max_cycles=None, **overrides):
    """The AEC env, unwrapped (agents act in turn; the world steps after human_0)."""
    return parallel_to_aec(parallel_env(config, render_mode, max_cycles, **overrides))


def env(config: EnvConfig | None = None, render_mode=None, max_cycles=None, **overrides):
    """The AEC env with PettingZoo's standard safety wrappers."""
    aec = raw_env(config, render_mode, max_cycles, **overrides)
    return wrappers.OrderEnforcingWrapper(wrappers.AssertOutOfBoundsWrapper(aec))


def robot_env(
    config: EnvConfig | None = None, render_mode=None, person=None, **overrides
) -> RobotOnlyEnv:
    """The single-agent Gymnasium env; ``person`` walks human_0 inside (default: scripted)."""
    config = (config or EnvConfig()).replace(**overrides) if overrides else config
    return RobotOnlyEnv(config, render_mode=render_mode, person=person)


def register_envs() -> None:
    """Register the envs with PettingZoo (parallel and AEC) and Gymnasium; idempotent."""
    import gymnasium
    import pettingzoo
    from pettingzoo.env_registry.registration import aec_registry, parallel_registry

    if PARALLEL_ID not in parallel_registry:
        pettingzoo.register("parallel", PARALLEL_ID, entry_point=parallel_env)
    if PARALLEL_ID not in aec_registry:
        pettingzoo.register("aec", PARALLEL_ID, entry_point=env)
    if GYM_ID not in gymnasium.registry:
        gymnasium.register(GYM_ID, entry_point=robot_env)


__all__ = [
    "AGENTS",
    "GYM_ID",
    "HUMAN_AGENT",
    "PARALLEL_ID",
    "ROBOT_AGENT",
    "ActionError",
    "FollowAheadEnv",
    "RobotOnlyEnv",
    "ScriptedHuman",
    "env",
    "parallel_env",
    "raw_env",
    "register_envs",
    "robot_env",
]
