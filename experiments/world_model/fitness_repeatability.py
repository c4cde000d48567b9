"""Is CMA-ES's real-env fitness a ranking of the candidates or of the draws? Score the same
candidates on independent scenario sets and compare the rankings.

    python experiments/world_model/fitness_repeatability.py RUN_DIR OUT.json \
        [--sigma 0.02] [--candidates 16] [--episodes 2] [--reference-episodes 8]

The candidates are one generation as CMA-ES draws it at the start of a search: ``cma``
around C of ``RUN_DIR/checkpoints/best.pt`` with step size ``--sigma`` (the run's V and M).
Each candidate plays two independent sets of ``--episodes`` scenarios (A and B: a fitness as
the search computes it, the same scenarios for every candidate of a set) and one set of
``--reference-episodes`` (R), all from the training distribution, on seeds the run never used.
Spearman(A, B) near 1: the fitness ranks the candidates; near 0: it ranks the draws, and
CMA-ES follows noise. It prints the correlations and writes every return to OUT.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import load_run_parts, to_payload
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.data import episode_seed
from fa_marl.common.files import atomic_write_json

#: ``episode_seed`` round indices of the three scenario sets (the runs use 0-10 and 50-60)
SET_ROUNDS = {"A": 97, "B": 96, "R": 95}


def variance_parts(returns: np.ndarray) -> tuple[float, float]:
    """(candidate variance, noise variance per episode) of returns [candidates, scenarios]
    as a two-way layout without interaction: return = overall + candidate + scenario + noise.

    The noise is the residual after both main effects (its mean square, (C-1)(S-1) degrees
    of freedom); the candidates' variance is that of their means less the noise's share.
    """
    c, s = returns.shape
    residual = (
        returns - returns.mean(1, keepdims=True) - returns.mean(0, keepdims=True) + returns.mean()
    )
    noise = float((residual**2).sum() / ((c - 1) * (s - 1)))
    candidate = float(returns.mean(1).var(ddof=1) - noise / s)
    return max(candidate, 0.0), noise


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--sigma", type=float, default=0.02, help="CMA-ES step size")
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=2, help="scenarios in sets A and B")
    parser.add_argument("--reference-episodes", type=int, default=8, help="scenarios in R")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="CMA-ES's draw")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = WorldModelConfig.from_run(args.run_dir)
    vae, m, shape, params = load_run_parts(args.run_dir)
    es = cmaes.make_es(params.numpy(), args.sigma, args.candidates, seed=args.seed)
    solutions = np.asarray(es.ask())
    base = to_payload(cfg.mode, vae, m, shape, np.zeros(shape.size))
    sizes = {"A": args.episodes, "B": args.episodes, "R": args.reference_episodes}
    returns = {}
    for name, size in sizes.items():
        seeds = [episode_seed(cfg.seed, SET_ROUNDS[name], i) for i in range(size)]
        real, _, _ = cmaes.real_fitness(cfg.env_config(), base, solutions, seeds, args.workers)
        returns[name] = real
    means = {name: r.mean(1) for name, r in returns.items()}
    pairs = {f"{a}-{b}": cmaes.spearman(means[a], means[b]) for a, b in ("AB", "AR", "BR")}
    signal, noise = variance_parts(returns["R"])
    reliability = signal / (signal + noise / args.episodes) if signal + noise > 0 else 0.0
    record = {
        "run": str(args.run_dir),
        "sigma": args.sigma,
        "candidates": args.candidates,
        "episodes": sizes,
        "spearman": pairs,
        "candidate_std": float(np.sqrt(signal)),
        "scenario_noise_std": float(np.sqrt(noise)),
        "reliability_of_fitness": reliability,
        "returns": {name: r.tolist() for name, r in returns.items()},
    }
    atomic_write_json(args.out, record)
    print(f"{args.candidates} candidates, sigma {args.sigma}, around {args.run_dir}'s best.pt")
    for key, rho in pairs.items():
        print(f"  Spearman {key}: {rho:+.2f}")
    print(f"  mean return over candidates: A {means['A'].mean():.1f}, R {means['R'].mean():.1f}")
    print(
        f"  on R: the candidates' own differences (std) {np.sqrt(signal):.1f}, one episode's "
        f"noise around them (std) {np.sqrt(noise):.1f}; share of a {args.episodes}-episode "
        f"fitness's variance that is the candidates': {reliability:.2f}"
    )


if __name__ == "__main__":
    main()
