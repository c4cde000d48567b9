"""How well does M predict what matters to the reward: one-step fit of the relative state's
fields, and where it sends the robot under a constant goal, beside the real env.

    python experiments/world_model/m_diagnostics.py RUN_DIR [RUN_DIR ...] [--episodes 30]

RUN_DIR: World Model runs whose last checkpoint holds V and M (``dream_reward_ranking.py``
reads the same). Per run:

1. one-step fit: on the run's held-out episodes (its own train/validation split), M reads
   the real history (teacher forcing) and predicts each step's change; R^2 of the expected
   change against the real one, per field (the robot's newest position x and y in the
   person's frame, its measured speed and turn rate, the relative heading);
2. a constant goal: ``--episodes`` training scenarios, the heuristic's goal for 2 s (a
   mid-episode state), then a constant goal in the person's frame for 5 s; the robot's mean
   position (m, person's frame) 1, 2 and 5 s later, in the real env and in M's dream (M warmed
   up on the same real 2 s, then fed its own mixture means under the goal).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from fa_marl.algos.world_model.dream import predict
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.train import (
    load_rounds,
    load_run_models,
    sequences,
    split_rounds,
)
from fa_marl.algos.world_model.vae import latent, lidar_slice
from fa_marl.envs import robot_env
from fa_marl.envs.observation import robot_layout

WARMUP = 20  #: steps of the heuristic's goal before the constant goal (2 s)
HORIZONS = (10, 20, 50)  #: steps after which the robot's position is read (1, 2, 5 s)
GOALS = ((1.5, 0.0), (-1.5, 0.0), (1.5, 1.5), (4.0, 0.0), (0.0, 0.0))  #: m, person's frame
HEURISTIC_GOAL = (1.5, 0.0)


def one_step_r2(cfg, vae, m, rounds, lidar) -> dict[str, float]:
    """R^2 per field of M's expected one-step change on the held-out episodes."""
    _, val_eps = split_rounds(cfg, rounds)
    val = sequences(vae, val_eps, lidar, seed=0, sample=False)
    with torch.no_grad():
        out = m.sequences(val["latent"], val["action"])
        predicted = m.expected_delta(out)
    real = m.change(val["latent"], val["next_latent"])
    mask = val["mask"].bool()
    slices = robot_layout(cfg.env_config()).slices
    s, newest = vae.latent, LatentReward(cfg.env_config(), vae.latent).newest
    fields = {
        "robot x": newest,
        "robot y": newest + 1,
        "robot speed": s + slices["robot_velocity"].start,
        "robot turn rate": s + slices["robot_velocity"].start + 1,
        "relative heading": s + slices["relative_heading"].start,
    }
    out = {}
    for name, i in fields.items():
        p, r = predicted[..., i][mask], real[..., i][mask]
        out[name] = float(1 - ((p - r) ** 2).mean() / r.var())
    # steps where the relative heading passes +-180 degrees: a raw change of about 2
    heading = fields["relative heading"]
    raw = (val["next_latent"] - val["latent"])[..., heading][mask]
    calm = raw.abs() <= 1.0
    p, r = predicted[..., heading][mask][calm], real[..., heading][mask][calm]
    out["relative heading, steps without a wrap"] = float(1 - ((p - r) ** 2).mean() / r.var())
    out["steps through 180 degrees"] = int((~calm).sum())
    out["steps"] = int(mask.sum())
    return out


def goal_responses(cfg, vae, m, episodes: int) -> dict:
    """{goal: {"real": [(x, y) per horizon], "dream": [...]}}, mean robot positions, m."""
    env_config = cfg.env_config()
    lidar = lidar_slice(env_config)
    reward_model = LatentReward(env_config, vae.latent)
    observed = LatentReward(env_config, 0)  # an observation is z without the scan's latent
    heuristic = np.asarray(HEURISTIC_GOAL, np.float32) / env_config.goal_range
    env = robot_env(env_config)
    result = {}
    for goal in GOALS:
        action = np.asarray(goal, np.float32) / env_config.goal_range
        real = {t: [] for t in HORIZONS}
        dream = {t: [] for t in HORIZONS}
        for episode in range(episodes):
            obs, _ = env.reset(seed=5_000 + episode)
            history = [obs]
            for _ in range(WARMUP):
                obs, _, terminated, truncated, _ = env.step(heuristic)
                history.append(obs)
                if terminated or truncated:
                    break
            if len(history) <= WARMUP:  # ended within the warm-up: no mid-episode state
                continue
            for t in range(1, max(HORIZONS) + 1):
                obs, _, terminated, truncated, _ = env.step(action)
                if t in real:
                    real[t].append(observed.robot_position(torch.as_tensor(obs)).numpy())
                if terminated or truncated:  # later horizons count the episodes still on
                    break
            with torch.no_grad():
                z = latent(vae, torch.as_tensor(np.stack(history)), lidar)
                h, c = m.initial_state(1)
                for k in range(WARMUP):  # M reads the real 2 s, as the policy would
                    step = m.step(z[k : k + 1], torch.as_tensor(heuristic)[None], h, c)
                    h, c = step["next", "recurrent_state_h"], step["next", "recurrent_state_c"]
                actions = torch.as_tensor(action).expand(1, max(HORIZONS), 2).contiguous()
                future = predict(m, z[WARMUP:], actions, state=(h, c))["latents"][0]
            for t in HORIZONS:
                dream[t].append(reward_model.robot_position(future[t - 1]).numpy())
        result[goal] = {
            "real": [np.mean(real[t], 0).tolist() if real[t] else None for t in HORIZONS],
            "dream": [np.mean(dream[t], 0).tolist() for t in HORIZONS],
            "real_episodes": [len(real[t]) for t in HORIZONS],
        }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--episodes", type=int, default=30, help="scenarios per goal")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run_dir in args.run_dirs:
        cfg, vae, m, _ = load_run_models(run_dir)
        env_config = cfg.env_config()
        lidar = lidar_slice(env_config)
        rounds = load_rounds(run_dir, 1, robot_layout(env_config).size)
        print(
            f"== {run_dir} (head width {cfg.rnn_head_width}, scaled changes "
            f"{cfg.rnn_scale_changes}, heading wrapped {cfg.rnn_wrap_heading}, open-loop "
            f"weight {cfg.rnn_open_loop_weight})"
        )
        fits = one_step_r2(cfg, vae, m, rounds, lidar)
        wraps, steps = fits.pop("steps through 180 degrees"), fits.pop("steps")
        print(
            "one-step R^2 on held-out episodes: "
            + ", ".join(f"{k} {v:+.2f}" for k, v in fits.items())
            + f" ({wraps} of {steps} steps turn the relative heading through 180 degrees)"
        )
        print(
            "| goal (m) | "
            + " | ".join(f"real, {t / 10:g} s" for t in HORIZONS)
            + " | "
            + " | ".join(f"dream, {t / 10:g} s" for t in HORIZONS)
            + " |"
        )
        print("|---|" + "---|" * (2 * len(HORIZONS)))
        for goal, row in goal_responses(cfg, vae, m, args.episodes).items():
            cells = ["-" if p is None else f"({p[0]:+.2f}, {p[1]:+.2f})" for p in row["real"]] + [
                f"({p[0]:+.2f}, {p[1]:+.2f})" for p in row["dream"]
            ]
            print(f"| {goal} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
