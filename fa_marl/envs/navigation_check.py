"""The navigation stack's acceptance check: drive to reachable static goals in clutter.

Each case is a seeded dense scenario (default 10 obstacles), the robot at its start pose, the
person standing still where the scenario put it (one more obstacle), and a goal 3-8 m away
that is clear of every obstacle. The robot is driven by ``FollowAheadEnv.drive_to`` every
step; a case succeeds when the robot gets within ``tolerance`` of the goal without touching
anything before ``time_limit``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fa_marl.config import AgentLimits, EnvConfig, ScenarioConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.world import ROBOT


@dataclass(frozen=True)
class ArrivalResult:
    seed: int
    arrived: bool
    collided: bool
    time: float  #: s until arrival, or until the case ended
    path_length: float  #: m driven


def velocity_action(v: float, w: float, limits: AgentLimits) -> np.ndarray:
    """The velocity-mode action in [-1, 1]^2 that commands (v, w)."""
    a0 = v / limits.max_speed if v >= 0 else v / max(limits.max_reverse_speed, 1e-9)
    return np.clip([a0, w / limits.max_turn_rate], -1.0, 1.0)


def sample_goal(env: FollowAheadEnv, rng: np.random.Generator, margin: float = 0.4):
    """A world point 3-8 m from the robot, inside the arena and clear of all obstacles."""
    start = env.world.poses()[ROBOT]
    size = env.scenario.arena_size
    for _ in range(1000):
        distance = rng.uniform(3.0, 8.0)
        angle = rng.uniform(-math.pi, math.pi)
        goal = start[:2] + distance * np.array([math.cos(angle), math.sin(angle)])
        person = env.world.poses()[1, :2]
        if (
            env.world.clearance(goal) > env.config.robot.radius + margin
            and np.linalg.norm(goal - person) > 1.0
            and min(goal.min(), size - goal.max()) > 1.0
        ):
            return goal
    raise RuntimeError(f"no free goal found in scenario {env.scenario.seed}")


def run_case(seed: int, config: EnvConfig, tolerance: float = 0.2, time_limit: float = 40.0):
    env = FollowAheadEnv(config)
    env.reset(seed=seed)
    goal = sample_goal(env, np.random.default_rng(seed))
    path, last = 0.0, env.world.poses()[ROBOT, :2].copy()
    steps = int(time_limit / config.dt)
    for step in range(1, steps + 1):
        v, w = env.drive_to(goal, ROBOT)
        actions = {ROBOT_AGENT: velocity_action(v, w, config.robot), HUMAN_AGENT: np.zeros(2)}
        _, _, _, _, infos = env.step(actions)
        here = env.world.poses()[ROBOT, :2]
        path += float(np.linalg.norm(here - last))
        last = here.copy()
        info = infos[ROBOT_AGENT]
        if info["robot_obstacle_collision"] or info["person_collision"]:
            return ArrivalResult(seed, False, True, step * config.dt, path)
        if np.linalg.norm(here - goal) < tolerance:
            return ArrivalResult(seed, True, False, step * config.dt, path)
    return ArrivalResult(seed, False, False, time_limit, path)


def check_config(planner_obstacles: str = "lidar", n_obstacles: int = 10) -> EnvConfig:
    """Dense scenes; the episode never ends on its own (the check decides)."""
    return EnvConfig(
        planner_obstacles=planner_obstacles,
        max_steps=10_000,
        terminate_on_obstacle_collision=False,
        terminate_on_person_collision=False,
        terminate_on_lost=False,
        truncate_on_route_end=False,
        scenario=ScenarioConfig(n_obstacles=(n_obstacles, n_obstacles)),
    )


def main(argv: list[str] | None = None) -> int:
    import argparse

    from tqdm import tqdm

    parser = argparse.ArgumentParser(
        prog="python -m fa_marl.envs.navigation_check",
        description="Arrival rate of the navigation stack on seeded cluttered cases.",
    )
    parser.add_argument("--cases", type=int, default=200, help="number of seeded cases")
    parser.add_argument("--obstacles", type=int, default=10, help="static obstacles per case")
    parser.add_argument(
        "--planner-obstacles",
        choices=("lidar", "ground_truth"),
        default="lidar",
        help="what the planner avoids",
    )
    args = parser.parse_args(argv)
    config = check_config(args.planner_obstacles, args.obstacles)
    results = [run_case(seed, config) for seed in tqdm(range(args.cases), desc="cases")]
    arrived = [r for r in results if r.arrived]
    collided = [r for r in results if r.collided]
    print(f"cases: {len(results)}  obstacles: {args.obstacles}  planner: {args.planner_obstacles}")
    print(f"arrived without collision: {len(arrived)} ({100 * len(arrived) / len(results):.1f}%)")
    print(f"collided: {len(collided)}  timed out: {len(results) - len(arrived) - len(collided)}")
    if arrived:
        print(f"mean time to goal: {np.mean([r.time for r in arrived]):.1f} s")
    failed = [r.seed for r in results if not r.arrived]
    print(f"failed seeds: {failed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
