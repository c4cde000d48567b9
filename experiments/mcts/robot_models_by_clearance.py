"""MCTS's learned robot models against the real navigation stack, by how close the stack's
path comes to an obstacle.

On the first ``--episodes`` episodes of v1 re-drawn with ``--seed`` (never v1's seeds), the
robot driving to the heuristic's goal, every ``--every`` steps a copy of the live env is
rolled 2 s ahead under one goal of MCTS's set held (as ``train_robot_model.py``'s open-loop
check) and each model drives from the same start to the same goals around the person's true
poses, given the robot's lidar points at the start (``models.stack_points``). The mean
position error at 1 and 2 s is printed per bin of the true path's least clearance (the
robot's centre to the nearest obstacle surface, true geometry; walls not counted, so paths
in open ground fall in the last bin).

    python experiments/mcts/robot_models_by_clearance.py \\
        fa_marl/checkpoints/robot_mlp_v1.pt fa_marl/checkpoints/robot_mlp_v2.pt
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fa_marl.algos.mcts.robot_mlp import load_robot_mlp
from fa_marl.config import EnvConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_robot_model import rollout_errors  # noqa: E402

EDGES = (0.4, 0.7, 1.0, 1.5)  #: m: the clearance bins' edges


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", help="robot model checkpoints (.pt)")
    parser.add_argument("--seed", type=int, default=2100, help="suite seed (not 0: v1)")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--every", type=int, default=10, help="steps between rollouts")
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("seed 0 is v1 itself: compare on a re-drawn suite")
    config = EnvConfig(robot_action="goal")
    models = {path: load_robot_mlp(config, path) for path in args.checkpoints}
    rng = np.random.default_rng(args.seed)
    clearance, errors = rollout_errors(models, args.seed, args.episodes, args.every, rng)
    names = [Path(path).stem for path in args.checkpoints]
    print(f"position error, m, mean over rollouts ({len(clearance)} rollouts)")
    print(
        "| least clearance, m | rollouts | "
        + " | ".join(f"{n} 1 s | {n} 2 s" for n in names)
        + " |"
    )
    print("|---|---:|" + "---:|---:|" * len(names))
    edges = (-np.inf, *EDGES, np.inf)
    bins = [(f"< {EDGES[0]}", edges[0], edges[1])]
    bins += [(f"{lo}-{hi}", lo, hi) for lo, hi in zip(edges[1:-2], edges[2:-1], strict=True)]
    bins += [(f">= {EDGES[-1]} (or none)", edges[-2], edges[-1])]
    bins.append(("all", -np.inf, np.inf))
    for label, lo, hi in bins:
        inside = (
            (clearance >= lo) & (clearance < hi)
            if label != "all"
            else np.ones_like(clearance, bool)
        )
        if label.endswith("(or none)"):
            inside |= ~np.isfinite(clearance)
        cells = " | ".join(
            f"{errors[path][inside, 9].mean():.3f} | {errors[path][inside, 19].mean():.3f}"
            for path in args.checkpoints
        )
        print(f"| {label} | {inside.sum()} | {cells} |")


if __name__ == "__main__":
    main()
