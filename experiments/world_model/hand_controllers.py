"""Does the dream rank simple controllers as the real env does? Constant goals, dream vs real.

    python experiments/world_model/hand_controllers.py RUN_DIR OUT.json [--episodes 8]

Each hand-built controller is C with W = 0 and a bias that holds one goal in the person's
frame (the heuristic's 1.5 m ahead among them). Each is scored

- in the real env: whole episodes on ``--episodes`` scenarios of the training distribution
  (the same for all), mean return;
- in the dream of the run's last M, as CMA-ES scores candidates: 16 dreams of 300 steps
  from real episode starts (``cmaes.dream_fitness``);
- in short dreams from real mid-episode states (the LSTM state teacher-forced on the real
  episode up to there), 20, 50 and 100 steps, at temperature 1 and with the mixture mean.

It prints a markdown table and writes the numbers to OUT.json.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import to_payload
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.data import concatenate, episode_seed
from fa_marl.algos.world_model.train import load_rounds, load_run_models, sequences, start_latents
from fa_marl.algos.world_model.vae import lidar_slice
from fa_marl.common.files import atomic_write_json

#: name -> goal (ahead, left) in m, in the person's frame
GOALS = {
    "at the person (C = 0)": (0.0, 0.0),
    "0.75 m ahead": (0.75, 0.0),
    "1.5 m ahead (heuristic)": (1.5, 0.0),
    "2.5 m ahead": (2.5, 0.0),
    "1.5 m behind": (-1.5, 0.0),
    "1.5 m ahead, 1.5 m left": (1.5, 1.5),
}


def load_run(run_dir: Path):
    cfg, vae, m, _ = load_run_models(run_dir)
    env_config = cfg.env_config()
    rounds = sum(1 for _ in (run_dir / "data").glob("round_*.npz"))
    return cfg, env_config, lidar_slice(env_config), vae, m, rounds


@torch.no_grad()
def short_dreams(m, shape, params, z0, h0, c0, horizon, temperature, generator) -> float:
    """Mean return of ``horizon``-step dreams from the given states (None: mixture mean)."""
    z, h, c = z0.clone(), h0.clone(), c0.clone()
    total, alive = torch.zeros(len(z)), torch.ones(len(z))
    p = torch.as_tensor(params, dtype=torch.float32)[None]
    for _ in range(horizon):
        a = shape.act(p, z[None], h[:, 0][None])[0]
        out = m.step(z, a, h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        if temperature is None:
            z = m.advance(z, m.expected_delta(out))
        else:
            z = m.advance(z, m.sample_delta(out, temperature, generator))
        reward, done_logit = m.outcome(z, out["hidden"])
        total += alive * reward.squeeze(-1)
        alive = alive * (torch.sigmoid(done_logit.squeeze(-1)) < 0.5).float()
    return float(total.mean())


@torch.no_grad()
def mid_episode_states(m, batch, every: int = 25, n: int = 256, seed: int = 0):
    """(z, h, c) at every ``every``-th real step (LSTM teacher-forced), ``n`` drawn."""
    lat, act, mask = batch["latent"], batch["action"], batch["mask"]
    b, steps, _ = lat.shape
    h, c = m.initial_state(b)
    hs, cs = [], []
    for t in range(steps):
        hs.append(h)
        cs.append(c)
        out = m.step(lat[:, t], act[:, t], h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
    points = [(i, t) for i in range(b) for t in range(0, int(mask[i].sum()) - 1, every)]
    g = torch.Generator().manual_seed(seed)
    chosen = [points[k] for k in torch.randperm(len(points), generator=g)[:n].tolist()]
    z = torch.stack([lat[i, t] for i, t in chosen])
    return z, torch.stack([hs[t][i] for i, t in chosen]), torch.stack([cs[t][i] for i, t in chosen])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg, env_config, lidar, vae, m, rounds = load_run(args.run_dir)
    shape = ControllerShape(m.latent, m.hidden, 2, cfg.controller_hidden)
    solutions = []
    for ahead, left in GOALS.values():
        x = np.zeros(shape.size)
        x[-2] = math.atanh(ahead / env_config.goal_range)
        x[-1] = math.atanh(left / env_config.goal_range)
        solutions.append(x)
    solutions = np.stack(solutions)
    eps = concatenate(load_rounds(args.run_dir, rounds, lidar.stop))
    seeds = [episode_seed(cfg.seed, 98, i) for i in range(args.episodes)]
    payload = to_payload(cfg.mode, vae, m, shape, np.zeros(shape.size))
    real, _, _ = cmaes.real_fitness(env_config, payload, solutions, seeds, args.workers)
    starts = start_latents(vae, eps, lidar)
    dream = cmaes.dream_fitness(
        m,
        starts,
        shape,
        solutions,
        cfg.rollouts,
        cfg.dream_steps,
        cfg.temperature,
        cfg.done_threshold,
        seed=1,
    )
    z0, h0, c0 = mid_episode_states(m, sequences(vae, eps, lidar, 0, sample=False))
    g = torch.Generator().manual_seed(0)
    rows = []
    for name, x, r, d in zip(GOALS, solutions, real.mean(1), dream.mean(1)):
        row = {"controller": name, "real_return": float(r), "dream_return_300": float(d)}
        for horizon in (20, 50, 100):
            row[f"dream_{horizon}_t1"] = short_dreams(m, shape, x, z0, h0, c0, horizon, 1.0, g)
            row[f"dream_{horizon}_mean"] = short_dreams(m, shape, x, z0, h0, c0, horizon, None, g)
        rows.append(row)
    record = {
        "run": str(args.run_dir),
        "rounds_of_data": rounds,
        "real_episodes": args.episodes,
        "rows": rows,
        "spearman_real_vs_dream_300": cmaes.spearman(real.mean(1), dream.mean(1)),
    }
    atomic_write_json(args.out, record)
    keys = list(rows[0])[1:]
    print("| controller | " + " | ".join(keys) + " |")
    print("|---|" + "---:|" * len(keys))
    for row in rows:
        print(f"| {row['controller']} | " + " | ".join(f"{row[k]:.1f}" for k in keys) + " |")
    print(f"Spearman real vs 300-step dream: {record['spearman_real_vs_dream_300']:.2f}")


if __name__ == "__main__":
    main()
