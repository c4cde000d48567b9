"""Does the dream rank C's candidates as the real env does, with M's reward head and with the
env's reward function of M's predicted state (``dream_reward="state"``)?

    python experiments/world_model/dream_reward_ranking.py RUN_DIR OUT.json \
        [--sigma 0.1] [--candidates 16] [--episodes 12] [--rollouts 64] \
        [--kinematics off|velocities|drawn|unicycle|learned] [--person drawn|constant]

RUN_DIR is a World Model run whose last checkpoint holds V and M (any phase from round 0's
``controller`` on: ``fa-marl train world-model ... --max-phases 3`` stops there). The
candidates are one CMA-ES generation drawn around C's start of a search (``--around zero``:
all-zero C, with a goal box the heuristic's goal; ``--around mean``: the run's CMA-ES mean,
if it has one), at step size ``--sigma``. Each plays the same ``--episodes`` real scenarios
(training distribution, seeds no run uses) and dreams from the same starts: V's latents of
the run's real first observations, or of every 20th real observation (mid-episode), for 20,
50 and 300 steps. It prints, per setting, the Spearman correlation of dream against real
mean returns, and first how well the state reward reads real observations (its error
against the env's reward, and why it has no obstacle term: decoded scans' nearest ranges),
and how well the real returns rank the candidates against themselves (two halves of the
scenarios: the ceiling a dream's correlation with them has). ``--kinematics``: the dreams'
geometry (``WorldModelConfig.dream_kinematics``: the pose histories, relative heading and
previous action rebuilt instead of drawn; ``unicycle``, the robot's velocities too, from
MCTS's model of the navigation stack; ``learned``, from MCTS's learned model of it).
``--person constant`` (with ``unicycle`` or ``learned``): the dreamed person walks on at its
start's velocities instead of M's draw, a diagnostic of what M's person costs the ranking.
Everything lands in OUT.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import to_payload
from fa_marl.algos.world_model.config import (
    DREAM_KINEMATICS,
    DREAM_PEOPLE,
    DREAM_ROBOT_MODELS,
)
from fa_marl.algos.world_model.data import concatenate, episode_seed
from fa_marl.algos.world_model.kinematics import dream_kinematics
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.train import (
    build_parts,
    load_rounds,
    load_run_models,
    start_latents,
)
from fa_marl.algos.world_model.vae import latent, lidar_slice
from fa_marl.common.files import atomic_write_json
from fa_marl.envs.observation import robot_layout

REAL_ROUND = 94  #: ``episode_seed`` round of the real scenarios (runs use 0-10, 50-60, 99)


def state_reward_check(vae, episodes, env_config) -> dict:
    """The state reward on the run's real observations against the env's rewards, and the
    decoded scans' nearest ranges against the true ones."""
    lidar = lidar_slice(env_config)
    reward_model = LatentReward(env_config, vae.latent)
    obs = np.concatenate([o[1:] for o in episodes.observations])
    rewards = np.concatenate(episodes.rewards)
    with torch.no_grad():
        z = latent(vae, torch.as_tensor(obs), lidar)
        decoded_min = vae.decode(z[:, : vae.latent]).min(-1).values.numpy()
    predicted, _ = reward_model(z)
    true_min = obs[:, lidar].min(1)
    scale, contact = env_config.lidar_range, 0.3 / env_config.lidar_range
    true_contact = true_min <= contact
    error = np.abs(predicted[:, 0].numpy() - rewards)
    record = {
        "steps": len(rewards),
        "reward_abs_error_mean": float(error.mean()),
        "steps_reward_off_by_0.01": float((error > 0.01).mean()),
        "steps_true_range_within_0.3m": float(true_contact.mean()),
        "decoded": {},
    }
    for within in (0.3, 0.1):
        hit = decoded_min <= within / scale
        record["decoded"][f"{within}m"] = {
            "steps": float(hit.mean()),
            "true_contacts_found": float((hit & true_contact).sum() / max(true_contact.sum(), 1)),
        }
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--sigma", type=float, default=0.1, help="CMA-ES step size")
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=12, help="real scenarios each")
    parser.add_argument("--rollouts", type=int, default=64, help="dreams per candidate")
    parser.add_argument("--around", choices=("zero", "mean"), default="zero")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="CMA-ES's draw and the dreams'")
    parser.add_argument(
        "--temperature", type=float, default=None, help="the dreams' (default: the run's)"
    )
    parser.add_argument(
        "--kinematics",
        choices=DREAM_KINEMATICS,
        default="off",
        help="the dreams' geometry (WorldModelConfig.dream_kinematics; default off: all of "
        "z drawn)",
    )
    parser.add_argument(
        "--person",
        choices=DREAM_PEOPLE,
        default="drawn",
        help="the dreamed person: drawn (M's) or constant (its start's velocities; needs "
        "--kinematics unicycle or learned)",
    )
    parser.add_argument(
        "--real", type=Path, default=None, help="reuse the real returns of an earlier OUT.json"
    )
    args = parser.parse_args()
    if args.person != "drawn" and args.kinematics not in DREAM_ROBOT_MODELS:
        parser.error("--person constant needs --kinematics unicycle or learned")
    torch.set_num_threads(1)
    cfg, vae, m, state = load_run_models(args.run_dir)
    env_config = cfg.env_config()
    shape, mean = build_parts(cfg)[2], state["mean"]
    if args.around == "mean" and mean is None:
        raise SystemExit(f"{args.run_dir} has no CMA-ES mean yet: use --around zero")
    x0 = np.zeros(shape.size) if args.around == "zero" else np.asarray(mean)
    solutions = np.asarray(cmaes.make_es(x0, args.sigma, args.candidates, args.seed).ask())
    episodes = concatenate(load_rounds(args.run_dir, 1, robot_layout(env_config).size))
    check = state_reward_check(vae, episodes, env_config)
    print(
        f"state reward on {check['steps']} real steps: mean |error| "
        f"{check['reward_abs_error_mean']:.2e}, steps off by > 0.01: "
        f"{check['steps_reward_off_by_0.01']:.3f}"
    )
    print(
        f"true nearest range within 0.3 m on {check['steps_true_range_within_0.3m']:.3f} of "
        "the steps; decoded within 0.3 / 0.1 m: "
        + ", ".join(
            f"{v['steps']:.3f} (finds {v['true_contacts_found']:.2f} of the true)"
            for v in check["decoded"].values()
        )
    )

    drawn = {"run": str(args.run_dir), "sigma": args.sigma, "around": args.around}
    drawn.update({"episodes": args.episodes, "candidates": args.candidates, "seed": args.seed})
    if args.real is not None:
        earlier = json.loads(args.real.read_text())
        if {k: earlier.get(k) for k in drawn} != drawn:
            raise SystemExit(f"{args.real} scored other candidates: {earlier.get('run')}")
        real, steps = np.asarray(earlier["real_returns"]), earlier["real_steps"]
    else:
        seeds = [episode_seed(cfg.seed, REAL_ROUND, i) for i in range(args.episodes)]
        base = to_payload(cfg.mode, vae, m, shape, np.zeros(shape.size))
        real, steps, _ = cmaes.real_fitness(env_config, base, solutions, seeds, args.workers)
    real_mean = real.mean(1)
    temperature = cfg.temperature if args.temperature is None else args.temperature
    print(
        f"{args.candidates} candidates, sigma {args.sigma} around {args.around}: real mean "
        f"return {real_mean.mean():.1f}, spread (std) {real_mean.std():.1f} "
        f"({args.episodes} scenarios each, {steps} real steps)"
    )
    half, whole = cmaes.split_half_spearman(real)
    print(
        f"real against real: halves of the scenarios rank the candidates with Spearman "
        f"{half:+.2f} (mean over 500 random halves), stepped up to all {args.episodes}: "
        f"{whole:+.2f}; a dream that knew each candidate's true mean: about "
        f"{np.sqrt(max(whole, 0.0)):+.2f}"
    )
    lidar = lidar_slice(env_config)
    banks = {
        "first": start_latents(vae, episodes, lidar),
        "every 20th": start_latents(vae, episodes, lidar, every=20),
    }
    rewards = {"head": None, "state": LatentReward(env_config, vae.latent)}
    kinematics = dream_kinematics(args.kinematics, env_config, vae.latent, args.person)
    rows = []
    print(
        f"dreams at temperature {temperature}, {args.rollouts} per candidate"
        + (f", dream kinematics {args.kinematics}" if kinematics is not None else "")
        + (f", the person {args.person}" if args.person != "drawn" else "")
    )
    print("| reward | starts | steps | Spearman dream vs real | dream mean, spread (std) |")
    print("|---|---|---:|---:|---|")
    for reward_name, reward_model in rewards.items():
        for bank_name, bank in banks.items():
            for dream_steps in (20, 50, 300):
                dream = cmaes.dream_fitness(
                    m,
                    bank,
                    shape,
                    solutions,
                    args.rollouts,
                    dream_steps,
                    temperature,
                    cfg.done_threshold,
                    args.seed,
                    reward_model=reward_model,
                    kinematics=kinematics,
                ).mean(1)
                rho = cmaes.spearman(dream, real_mean)
                rows.append(
                    {
                        "reward": reward_name,
                        "starts": bank_name,
                        "steps": dream_steps,
                        "spearman": rho,
                        "dream_returns": dream.tolist(),
                    }
                )
                print(
                    f"| {reward_name} | {bank_name} | {dream_steps} | {rho:+.2f} | "
                    f"{dream.mean():.1f}, {dream.std():.1f} |"
                )
    atomic_write_json(
        args.out,
        {
            **drawn,
            "temperature": temperature,
            "rollouts": args.rollouts,
            "kinematics": args.kinematics,  # absent in files written before 2026-12-24's
            "person": args.person,  # absent in files written before 2026-12-25's
            "state_reward_check": check,
            "real_returns": real.tolist(),
            "real_steps": steps,
            "real_split_half_spearman": half,
            "real_spearman_brown": whole,
            "settings": rows,
        },
    )


if __name__ == "__main__":
    main()
