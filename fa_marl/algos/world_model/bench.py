"""``fa-marl bench --only world-model``: dream steps per second beside the real env's.

Real: robot_0's single-agent env in goal mode (the navigation stack plans every step) on
World Model's training distribution, driven by the world-model agent (V, M and C each
step), one process, one torch thread. Dream: ``DreamEnv`` at the CMA-ES batch (population
64 x 16 rollouts = 1,024 dreams per call) and at 64, with C acting; a dream step counts one
env step of one rollout. The M is untrained (its cost does not depend on its weights).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from fa_marl.benchmark import Figure, register_benchmark


def _parts():
    """The default config, its training env config, and untrained V, M and C's shape."""
    from fa_marl.algos.world_model.config import WorldModelConfig
    from fa_marl.algos.world_model.controller import ControllerShape
    from fa_marl.algos.world_model.mdn_rnn import MDNRNN
    from fa_marl.algos.world_model.vae import VAE, lidar_slice

    cfg = WorldModelConfig()
    config = cfg.env_config()
    lidar = lidar_slice(config)
    torch.manual_seed(0)
    vae = VAE(lidar.stop - lidar.start, cfg.latent_size, cfg.vae_hidden).eval()
    m = MDNRNN(cfg.latent_size + lidar.start, 2, cfg.rnn_hidden, cfg.mixtures).eval()
    with torch.no_grad():
        m.outcome_head.net[-1].bias[1] = -30.0  # no predicted ends: dreams run the horizon
    shape = ControllerShape(m.latent, m.hidden, 2, cfg.controller_hidden)
    return cfg, config, vae, m, shape


def real_steps_per_s(steps: int, repeats: int) -> float:
    from fa_marl.algos.world_model.agent import WorldModelAgent
    from fa_marl.envs.robot_only import RobotOnlyEnv

    _, config, vae, m, shape = _parts()
    agent = WorldModelAgent(config, vae, m, shape, np.zeros(shape.size))
    env = RobotOnlyEnv(config)
    best = 0.0
    for r in range(repeats):
        obs, _ = env.reset(seed=r)
        agent.reset()
        start = time.perf_counter()
        for _ in range(steps):
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            if terminated or truncated:
                obs, _ = env.reset()
                agent.reset()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def dream_steps_per_s(batch: int, steps: int, repeats: int) -> float:
    from fa_marl.algos.world_model.dream import DreamEnv, population_returns

    cfg, _, _, m, shape = _parts()
    rollouts = min(cfg.rollouts, batch)
    params = torch.zeros(batch // rollouts, shape.size)
    env = DreamEnv(m, torch.zeros(1, m.latent), batch, cfg.temperature, cfg.done_threshold)
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        population_returns(env, shape, params, rollouts, steps)
        best = max(best, batch * steps / (time.perf_counter() - start))
    return best


@register_benchmark("world-model")
def bench_world_model(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """World Model: dream steps/s (batched) beside the real env's, one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        real = real_steps_per_s(max(steps // 4, 100), repeats)
        figures = [
            Figure(
                "world_model_real_steps_per_s",
                "REFERENCE: real env, goal mode, V+M+C acting",
                real,
                "steps/s",
            )
        ]
        for batch in (64, 1024):
            rate = dream_steps_per_s(batch, max(steps // 20, 20), repeats)
            figures.append(
                Figure(
                    f"world_model_dream_steps_per_s_n{batch}",
                    f"dream, {batch} rollouts per call",
                    rate,
                    "steps/s",
                )
            )
            figures.append(
                Figure(
                    f"world_model_dream_speedup_n{batch}",
                    f"  dream / real at {batch}",
                    rate / real,
                    "x",
                )
            )
    finally:
        torch.set_num_threads(threads)
    return figures
