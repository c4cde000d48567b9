"""Does the dream rank a generation's candidates as the real env does? Dream returns of the
candidates that ``fitness_repeatability.py`` scored in the real env, under several dream
settings, against their real returns.

    python experiments/world_model/fitness_repeatability.py RUN_DIR REAL.json --sigma 0.1
    python experiments/world_model/dream_ranking.py RUN_DIR REAL.json [--rollouts 64]

The candidates are redrawn exactly as ``fitness_repeatability.py`` drew them (``cma`` around
C of ``RUN_DIR/checkpoints/best.pt``, its sigma and seed), so REAL.json must have been made
for the same run. For each setting (dreams from V's latents of the real first observations
or of every 20th real observation; 20, 50 or 300 steps; M's mixture at temperature 1) it
prints the Spearman correlation of the mean dream return with the mean real return on the
8-scenario set R, the dream returns' mean and spread over the candidates (beside the real
returns' spread), and how far M's predicted robot drifts from the person: the mean
robot-person distance (m, read from the relative state in z) after 1, 10 and 20 dream steps.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tensordict.nn import TensorDictModule

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import load_run_parts
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.data import concatenate
from fa_marl.algos.world_model.dream import DreamEnv, PopulationController
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.train import load_rounds, start_latents
from fa_marl.algos.world_model.vae import lidar_slice
from fa_marl.envs.observation import robot_layout


def robot_distance(z: np.ndarray, scan_dims: int, env_config) -> np.ndarray:
    """Robot-person distance, m, from latents [..., D] (``LatentReward.robot_position``)."""
    xy = LatentReward(env_config, scan_dims).robot_position(torch.as_tensor(z))
    return xy.norm(dim=-1).numpy()


def dream(m, starts, shape, solutions, rollouts, steps, temperature, seed, scan_dims, env_config):
    """([P] mean dream return, [T] mean robot-person distance per step, m, over the dreams
    that have not ended) of the candidates, every candidate dreaming from the same
    ``rollouts`` starts (as ``cmaes.dream_fitness``)."""
    params = torch.as_tensor(np.asarray(solutions), dtype=torch.float32)
    p = params.shape[0]
    g = torch.Generator().manual_seed(seed)
    chosen = starts[torch.randint(len(starts), (rollouts,), generator=g)]
    env = DreamEnv(m, chosen.repeat(p, 1), p * rollouts, temperature, 0.5, seed, paired=True)
    policy = TensorDictModule(
        PopulationController(shape, params, rollouts),
        in_keys=["latent", "hidden"],
        out_keys=["action"],
    )
    with torch.no_grad():
        td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    reward = td["next", "reward"].squeeze(-1)
    done = td["next", "done"].squeeze(-1).float()
    alive = torch.cumprod(1.0 - done, dim=1)
    counted = torch.cat([torch.ones_like(alive[:, :1]), alive[:, :-1]], dim=1)
    returns = (reward * counted).sum(1).reshape(p, rollouts).mean(1).numpy()
    distance = robot_distance(td["next", "latent"].numpy(), scan_dims, env_config)
    alive_now = counted.numpy() > 0  # a dream restarted after its end no longer counts
    distance = (distance * alive_now).sum(0) / np.maximum(alive_now.sum(0), 1)
    return returns, distance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("real", type=Path, help="fitness_repeatability.py's JSON for RUN_DIR")
    parser.add_argument("--rollouts", type=int, default=64, help="dreams per candidate")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    record = json.loads(args.real.read_text())
    if Path(record["run"]).resolve() != args.run_dir.resolve():
        raise SystemExit(f"{args.real} was made for {record['run']}, not {args.run_dir}")
    cfg = WorldModelConfig.from_run(args.run_dir)
    vae, m, shape, params = load_run_parts(args.run_dir)
    es = cmaes.make_es(params.numpy(), record["sigma"], record["candidates"], seed=0)
    solutions = np.asarray(es.ask())
    real = np.asarray(record["returns"]["R"]).mean(1)
    env_config = cfg.env_config()
    lidar = lidar_slice(env_config)
    scan_dims = m.latent - lidar.start  # z = [the scan's latent, the relative state]
    episodes = concatenate(load_rounds(args.run_dir, 1, robot_layout(env_config).size))
    starts = {
        "first": start_latents(vae, episodes, lidar),
        "every 20th": start_latents(vae, episodes, lidar, every=20),
    }
    print(
        f"{args.run_dir}'s best.pt (M trained with rnn_open_loop_weight "
        f"{cfg.rnn_open_loop_weight}): {len(solutions)} candidates, sigma {record['sigma']}, "
        f"{args.rollouts} dreams each"
    )
    print(f"real returns on R: candidates' means spread (std) {real.std():.1f}")
    print(
        "| starts | steps | Spearman dream vs real (R) | dream returns: mean, spread (std) "
        "| distance after 1 / 10 / 20 steps, m |"
    )
    print("|---|---:|---:|---|---|")
    for label, bank in starts.items():
        for steps in (20, 50, 300):
            returns, distance = dream(
                m,
                bank,
                shape,
                solutions,
                args.rollouts,
                steps,
                1.0,
                args.seed,
                scan_dims,
                env_config,
            )
            rho = cmaes.spearman(returns, real)
            drift = " / ".join(f"{distance[k - 1]:.2f}" for k in (1, 10, 20))
            spread = f"{returns.mean():.1f}, {returns.std():.1f}"
            print(f"| {label} | {steps} | {rho:+.2f} | {spread} | {drift} |")


if __name__ == "__main__":
    main()
