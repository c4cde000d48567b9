"""``fa-marl bench --only mcts``: decisions per second of the MCTS policies on one core.

Each ``mcts*`` policy searches from the same mid-episode state (a zig-zag episode of v1
re-drawn with seed 1000, 10 obstacles, after 50 heuristic steps) with its default settings
(256 simulations, a 2 s tree and a 3 s leaf rollout); the figure is searches per second over
``repeats`` timed runs of ``n`` searches, torch limited to one thread. The real-time
requirement is 5 decisions/s (one search every 0.2 s of episode time), shown as a reference
line.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from fa_marl.algos.mcts.robot_mlp import DEFAULT_CHECKPOINT
from fa_marl.benchmark import Figure, register_benchmark

REQUIRED_DECISIONS_PER_S = 5.0
#: the robot model that also reads obstacle sectors (shipped, not the default)
SECTORS = str(DEFAULT_CHECKPOINT.with_name("robot_mlp_v3.pt"))


def _state():
    """A live env at a mid-episode state, in goal mode."""
    from fa_marl.algos.policies import heuristic_action
    from fa_marl.envs import FollowAheadEnv
    from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
    from fa_marl.envs.scripted_human import ScriptedHuman
    from fa_marl.evaluation.suite import EpisodeSpec, suite_scenario

    spec = EpisodeSpec(0, "zigzag", "ahead", "dense", 1000)
    config, scenario = suite_scenario(spec, None, {"robot_action": "goal"})
    env = FollowAheadEnv(config)
    obs, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
    human, action = ScriptedHuman(config), heuristic_action(config, config.best_distance)
    for _ in range(50):
        obs, *_ = env.step({ROBOT_AGENT: action, HUMAN_AGENT: human(obs[HUMAN_AGENT])})
    return config, env


def time_decisions(name: str, searches: int, repeats: int, **policy_args) -> tuple[float, int]:
    """Searches per second of policy ``name`` (built with ``policy_args``) and its
    simulations per search."""
    from fa_marl.algos.policies import make_policy

    config, env = _state()
    policy = make_policy(name, config, **policy_args)
    policy.search(env)  # warm-up (first HINN call, imports)
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(searches):
            result = policy.search(env)
        best = min(best, time.perf_counter() - start)
    return searches / best, result.simulations


@register_benchmark("mcts")
def bench_mcts(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """MCTS searches per second (256 simulations, 2 s tree and 3 s leaf rollout), one core."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    searches = max(steps // 100, 5)
    figures = [
        Figure(
            "mcts_required_decisions_per_s",
            "REFERENCE: real time, one search per 0.2 s",
            REQUIRED_DECISIONS_PER_S,
            "decisions/s",
        )
    ]
    try:
        for name in ("mcts", "mcts-reactive", "mcts-hinn", "mcts-cv", "mcts-oracle"):
            rate, sims = time_decisions(name, searches, repeats)
            key = name.replace("-", "_")
            figures.append(
                Figure(
                    f"{key}_decisions_per_s",
                    f"{name}: {sims} simulations (2 s tree, 3 s leaf rollout), 1 thread",
                    rate,
                    "decisions/s",
                )
            )
            if name == "mcts":
                figures.append(
                    Figure("mcts_simulations_per_decision", "  simulations per search", sims, "")
                )
                rate, _ = time_decisions(name, searches, repeats, robot_model="unicycle")
                figures.append(
                    Figure(
                        "mcts_unicycle_decisions_per_s",
                        "  the same with the unicycle robot model (before 2026-12-24)",
                        rate,
                        "decisions/s",
                    )
                )
                rate, _ = time_decisions(name, searches, repeats, robot_checkpoint=SECTORS)
                figures.append(
                    Figure(
                        "mcts_sectors_decisions_per_s",
                        "  the same with the obstacle-sector robot model (robot_mlp_v3.pt)",
                        rate,
                        "decisions/s",
                    )
                )
    finally:
        torch.set_num_threads(threads)
    return figures
