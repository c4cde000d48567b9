"""How much do walls cap the front zone on a suite? (issue: routes that end near a wall)

For every episode of the suite, run a policy (default: the heuristic) and count the steps on
which the person's front zone (``|d - best| < 0.5`` m, ``|bearing| < 25`` deg) holds no point
where the robot fits (centre at least its radius inside the arena walls): on those steps no
robot can be in the zone. Prints the number of such episodes, the share of steps lost, and
the policy's front-zone fraction on the affected episodes beside the others.

    python experiments/route_ends.py [--suite v1] [--policy heuristic] [--workers 2]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from fa_marl.envs.reward import FRONT_ZONE_BEARING_DEG, FRONT_ZONE_DIST_TOL
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import get_suite


def zone_points(best: float, n_r: int = 9, n_a: int = 15) -> np.ndarray:
    """Sample points (K, 2) of the front zone in the person's frame."""
    radii = np.linspace(best - FRONT_ZONE_DIST_TOL, best + FRONT_ZONE_DIST_TOL, n_r)[1:-1]
    half = math.radians(FRONT_ZONE_BEARING_DEG)
    angles = np.linspace(-half, half, n_a)[1:-1]
    r, a = np.meshgrid(radii, angles)
    return np.stack((r * np.cos(a), r * np.sin(a)), axis=-1).reshape(-1, 2)


def unreachable_steps(person_poses: np.ndarray, arena: float, margin: float, best: float):
    """Per pose (T,), True where no zone point lies ``margin`` m inside the arena."""
    pts = zone_points(best)
    c, s = np.cos(person_poses[:, 2]), np.sin(person_poses[:, 2])
    x = person_poses[:, :1] + c[:, None] * pts[:, 0] - s[:, None] * pts[:, 1]
    y = person_poses[:, 1:2] + s[:, None] * pts[:, 0] + c[:, None] * pts[:, 1]
    inside = (x > margin) & (x < arena - margin) & (y > margin) & (y < arena - margin)
    return ~inside.any(axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="v1")
    parser.add_argument("--policy", default="heuristic")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    suite = get_suite(args.suite)
    setup = Setup(args.policy)
    config = setup.config()
    results = evaluate(setup, suite, workers=args.workers, progress=False)
    lost, affected, fz_hit, fz_clear = [], 0, [], []
    for r in results:
        blocked = unreachable_steps(
            r.person_poses[1:],
            config.scenario.arena_size,
            config.robot.radius,
            config.best_distance,
        )
        lost.append(blocked.mean())
        (fz_hit if blocked.any() else fz_clear).append(r.metrics["front_zone_frac"])
        affected += bool(blocked.any())
    lost = np.array(lost)
    near_wall, end_near_wall, fz_near, fz_far = 0, 0, [], []
    for r in results:
        config_i, scenario = setup.episode_config(r.spec)
        end = scenario.route[-1]
        end_near_wall += min(end.min(), scenario.arena_size - end.max()) < config_i.best_distance
        heading = np.arctan2(*(scenario.route[-1] - scenario.route[-2])[::-1])
        best = scenario.route[-1] + config_i.best_distance * np.array(
            [np.cos(heading), np.sin(heading)]
        )
        margin = min(best.min(), scenario.arena_size - best.max())
        hit = margin < config_i.robot.radius
        near_wall += hit
        (fz_near if hit else fz_far).append(r.metrics["front_zone_frac"])
    print(f"suite {suite.name}, policy {args.policy}: {len(results)} episodes")
    print(f"routes ending within best_distance of a wall: {end_near_wall}")
    print(
        f"routes whose end puts the best point (best_distance ahead) within the robot's "
        f"radius of a wall or beyond it: {near_wall}"
    )
    if fz_near:
        print(
            f"{args.policy} front-zone fraction on those: {np.mean(fz_near):.3f} "
            f"(n={len(fz_near)}), on the others {np.mean(fz_far):.3f} (n={len(fz_far)})"
        )
    print(f"episodes with steps where the front zone is out of reach: {affected}")
    print(f"share of all steps out of reach: {lost.mean():.4f} (the cap on the suite's front-zone")
    print(f"  fraction: at most {1 - lost.mean():.3f}); worst episode {lost.max():.3f}")
    if fz_hit:
        print(
            f"{args.policy} front-zone fraction: affected episodes {np.mean(fz_hit):.3f} "
            f"(n={len(fz_hit)}), others {np.mean(fz_clear):.3f} (n={len(fz_clear)})"
        )


if __name__ == "__main__":
    main()
