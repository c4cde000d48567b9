"""How deep the MCTS tree grows, and how evenly the root's visits spread, over real searches.

Runs one candidate on the first ``--episodes`` episodes of v1 re-drawn with ``--seed`` (every
``--stride``-th), and after every search of the policy records the deepest level any
simulated path reached in the tree (a path's level k is its k-th goal; below it the rollout
policy acts) and the root's most and fewest visits. Prints, per candidate, the share of
searches by the deepest level reached and the mean of the root's visit counts' max / min:

    python experiments/mcts/tree_shape.py --seed 3000 --stride 10 --episodes 5 \\
        --candidate mcts --candidate 'mcts exploration=0.05'
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from fa_marl.algos.policies import make_policy
from fa_marl.cli import _pairs
from fa_marl.envs import FollowAheadEnv
from fa_marl.evaluation.episodes import run_episode
from fa_marl.evaluation.suite import get_suite, suite_scenario


def path_levels(children: np.ndarray, n_nodes: int) -> int:
    """The deepest tree level (1 = the root's goals) of any node made in the search."""
    level = np.zeros(n_nodes, dtype=int)
    deepest = 0
    for node in range(n_nodes):  # children are always made after their parent
        for child in children[node]:
            if child >= 0:
                level[child] = level[node] + 1
                deepest = max(deepest, level[child])
    return deepest


def tree_shapes(candidate: str, specs: list) -> tuple[Counter, list[float], list[float]]:
    """Per search of ``candidate`` on ``specs``: the deepest level, root max and min visits."""
    name, *pairs = candidate.split()
    kwargs = _pairs(pairs, "candidate")
    depths: Counter = Counter()
    most, fewest = [], []
    for spec in specs:
        config, scenario = suite_scenario(spec, None, {"robot_action": "goal"})
        policy = make_policy(name, config, **kwargs)
        search = policy.search

        def recorded(env, search=search, policy=policy):
            result = search(env)
            depths[path_levels(policy.tree.children, policy.tree.n_nodes)] += 1
            most.append(float(result.visits.max()))
            fewest.append(float(result.visits.min()))
            return result

        policy.search = recorded
        env = FollowAheadEnv(config)
        run_episode(env, policy, scenario, spec)
        env.close()
    return depths, most, fewest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=3000)
    parser.add_argument("--stride", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--candidate", action="append", required=True)
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("--seed 0 is v1 itself: diagnose on another seed")
    suite = get_suite("v1").reseeded(args.seed).every(args.stride)
    specs = list(suite.episodes[: args.episodes])
    print(f"{len(specs)} episodes of {suite.name}")
    print(
        "| candidate | searches | deepest level reached: share of searches "
        "| root visits max / min |"
    )
    print("|---|---:|---|---:|")
    for candidate in args.candidate:
        depths, most, fewest = tree_shapes(candidate, specs)
        total = sum(depths.values())
        shares = ", ".join(f"{k}: {v / total:.2f}" for k, v in sorted(depths.items()))
        print(f"| {candidate} | {total} | {shares} | {np.mean(most):.1f} / {np.mean(fewest):.1f} |")


if __name__ == "__main__":
    main()
