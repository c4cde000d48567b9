"""How fast each candidate brings the robot into the front zone from its start.

For the episodes of v1 re-drawn with ``--seed`` that match ``--route``, ``--placement`` and
``--density`` (the first ``--episodes`` of them), or those with the v1 indices given by
``--index``, prints per candidate the front-zone fraction, the first step in the zone, and
the robot's distance (m) / bearing (degrees, person's frame) every 10 steps (1 s) up to step
``--until`` (40), with ``--clearance`` also the robot's clearance from the nearest obstacle
(m) at those steps:

    python experiments/mcts/start_transient.py --seed 5000 --route straight \\
        --placement beside_left --candidate heuristic --candidate mcts \\
        --candidate 'mcts zone_bonus=1.0 gamma=0.99'
    python experiments/mcts/start_transient.py --seed 6000 --index 148 --until 300 \\
        --clearance --candidate mcts \\
        --candidate 'mcts robot_checkpoint=fa_marl/checkpoints/robot_mlp_v2.pt'
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from fa_marl.cli import _pairs
from fa_marl.envs.reward import in_front_zone
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import get_suite


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--route", default="straight")
    parser.add_argument("--placement", default="beside_left")
    parser.add_argument("--density", default="none")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument(
        "--index",
        type=int,
        action="append",
        default=None,
        help="a v1 episode index (repeatable); replaces the route/placement/density choice",
    )
    parser.add_argument("--until", type=int, default=40, help="the last step printed")
    parser.add_argument("--clearance", action="store_true", help="also print the clearance")
    parser.add_argument("--candidate", action="append", required=True)
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("--seed 0 is v1 itself: diagnose on another seed")
    suite = get_suite("v1").reseeded(args.seed)
    if args.index is not None:
        unknown = sorted(set(args.index) - {e.index for e in suite.episodes})
        if unknown:
            parser.error(f"v1 has no episode {unknown} (indices 0-{len(suite) - 1})")
        specs = [e for e in suite.episodes if e.index in args.index]
    else:
        specs = [
            e
            for e in suite.episodes
            if (e.route_type, e.start_placement, e.density)
            == (args.route, args.placement, args.density)
        ][: args.episodes]
    if not specs:
        parser.error("no v1 episode has that route, placement and density")
    chosen = dataclasses.replace(suite, name=f"{suite.name}/chosen", episodes=tuple(specs))
    runs = {}
    for candidate in args.candidate:
        name, *pairs = candidate.split()
        runs[candidate] = evaluate(Setup(name, _pairs(pairs, "candidate")), chosen, 1, False)
    for i, spec in enumerate(specs):
        print(f"episode {spec.index}: {spec.route_type}, {spec.start_placement}, {spec.density}")
        for candidate, results in runs.items():
            trace = results[i].trace
            d, b = trace.distance, trace.bearing_deg
            zone = in_front_zone(d, b, trace.best_distance)
            first = int(np.argmax(zone)) if zone.any() else None
            c = trace.clearance if args.clearance else None
            path = " ".join(
                f"{d[t]:.2f}/{b[t]:+.0f}" + ("" if c is None else f"/{c[t]:.2f}")
                for t in range(0, min(args.until + 1, len(d)), 10)
            )
            what = "distance/bearing" + ("" if c is None else "/clearance")
            print(
                f"  {candidate}: front zone {zone.mean():.3f}, first in the zone at step "
                f"{first}; {what} every 1 s: {path}",
                flush=True,
            )


if __name__ == "__main__":
    main()
