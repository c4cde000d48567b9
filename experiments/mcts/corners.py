"""The front-zone share around the person's turns, second by second, per candidate.

For the first ``--episodes`` episodes of ``--route`` in v1 re-drawn with ``--seed``, finds
every turn the person starts (its turn rate rising past ``--turn-rate`` rad/s) and prints
per candidate the share of steps in the front zone in each second from 3 s before a turn
to 5 s after it, with the overall front-zone fraction of those episodes:

    python experiments/mcts/corners.py --seed 3000 --route zigzag --episodes 6 \\
        --candidate heuristic --candidate mcts --candidate mcts-oracle

A policy that anticipates turns holds the zone through them; one that reacts loses it in
the seconds after each turn.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from fa_marl.cli import _pairs
from fa_marl.envs.reward import in_front_zone
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import get_suite

SECONDS = np.arange(-3, 5)  #: window starts, s relative to a turn's start


def turn_starts(person_poses: np.ndarray, dt: float, turn_rate: float) -> np.ndarray:
    """Steps (indices into the per-step trace) where the person's turn rate rises past
    ``turn_rate``, from its poses (T + 1, 3)."""
    rate = np.abs(np.diff(np.unwrap(person_poses[:, 2]))) / dt
    turning = rate > turn_rate
    return np.flatnonzero(turning[1:] & ~turning[:-1]) + 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=3000)
    parser.add_argument("--route", default="zigzag")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--turn-rate", type=float, default=0.3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--candidate", action="append", required=True)
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("--seed 0 is v1 itself: diagnose on another seed")
    suite = get_suite("v1").reseeded(args.seed)
    specs = [e for e in suite.episodes if e.route_type == args.route][: args.episodes]
    if not specs:
        parser.error(f"no v1 episode has route {args.route!r}")
    chosen = dataclasses.replace(suite, name=f"{suite.name}/chosen", episodes=tuple(specs))
    print("candidate | front zone | turns | " + " | ".join(f"{s:+d} s" for s in SECONDS))
    for candidate in args.candidate:
        name, *pairs = candidate.split()
        setup = Setup(name, _pairs(pairs, "candidate"))
        results = evaluate(setup, chosen, args.workers, False)
        dt = setup.config().dt
        steps = int(round(1.0 / dt))  # per second
        share, count, overall = np.zeros(len(SECONDS)), np.zeros(len(SECONDS)), []
        for result in results:
            trace = result.trace
            zone = in_front_zone(trace.distance, trace.bearing_deg, trace.best_distance)
            overall.append(zone.mean())
            for start in turn_starts(result.person_poses, dt, args.turn_rate):
                for j, second in enumerate(SECONDS):
                    lo, hi = start + second * steps, start + (second + 1) * steps
                    if lo >= 0 and hi <= len(zone):
                        share[j] += zone[lo:hi].mean()
                        count[j] += 1
        cells = " | ".join(f"{v:.2f}" for v in share / np.maximum(count, 1))
        print(f"{candidate} | {np.mean(overall):.3f} | {int(count[3])} | {cells}", flush=True)


if __name__ == "__main__":
    main()
