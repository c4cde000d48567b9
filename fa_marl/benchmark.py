"""Throughput of the environment and the navigation stack (``fa-marl bench``).

Every figure is env-steps per second of one process (one step = both agents), measured as
the best of ``--repeats`` timed runs, with the reference measured in the same run: the same
env casting its lidar ray by ray with pymunk's ``segment_query_first``. Timings on a shared
machine vary by +-10-20%: compare the ratios.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np

from fa_marl.algos.policies import heuristic_action
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman


def _endless(config: EnvConfig) -> EnvConfig:
    """No episode end, so that a timed run never pays for resets."""
    return config.replace(
        max_steps=10**9,
        terminate_on_obstacle_collision=False,
        terminate_on_person_collision=False,
        terminate_on_lost=False,
        truncate_on_route_end=False,
    )


def bench_config(box_fraction: float = 0.5, **changes) -> EnvConfig:
    """2 agents, 64 rays each, 10 static obstacles (half of them boxes by default)."""
    scenario = ScenarioConfig(n_obstacles=(10, 10), box_fraction=box_fraction)
    return _endless(EnvConfig(scenario=scenario, **changes))


def time_velocity_steps(config: EnvConfig, steps: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s of ``step`` with random velocity actions for both agents."""
    env = FollowAheadEnv(config)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = [
        {ROBOT_AGENT: a, HUMAN_AGENT: b}
        for a, b in zip(rng.uniform(-1, 1, (steps, 2)), rng.uniform(-1, 1, (steps, 2)))
    ]

    def run():
        for action in actions:
            env.step(action)

    return steps / _best_time(run, repeats)


def time_planning_steps(config: EnvConfig, steps: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s with a goal-mode robot (heuristic goal) and the scripted person: both
    agents run the navigation stack every step. Whole episodes, resets included."""
    env = FollowAheadEnv(config.replace(robot_action="goal"))
    human = ScriptedHuman(env.config)
    goal = heuristic_action(env.config, env.config.best_distance)
    rng = np.random.default_rng(seed)

    def run():
        observations, _ = env.reset(seed=int(rng.integers(2**31)))
        for _ in range(steps):
            actions = {ROBOT_AGENT: goal, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
            observations = env.step(actions)[0]
            if not env.agents:
                observations, _ = env.reset(seed=int(rng.integers(2**31)))

    return steps / _best_time(run, repeats)


def _best_time(fn: Callable[[], None], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run_benchmark(steps: int = 2000, repeats: int = 3) -> list[tuple[str, float]]:
    """(label, env-steps/s) rows; see the module docstring."""
    rows = []
    for label, fraction in (("10 obstacles (half boxes)", 0.5), ("10 cylinders", 0.0)):
        analytic = time_velocity_steps(bench_config(fraction), steps, repeats)
        reference = time_velocity_steps(
            bench_config(fraction, lidar_backend="pymunk"), max(steps // 4, 100), repeats
        )
        rows.append((f"velocity actions, {label}, analytic lidar", analytic))
        rows.append((f"velocity actions, {label}, pymunk ray-by-ray reference", reference))
        rows.append((f"  speed-up over the reference ({label})", analytic / reference))
    scenario = ScenarioConfig(n_obstacles=(10, 10))
    planning = time_planning_steps(EnvConfig(scenario=scenario), max(steps // 4, 100), repeats)
    rows.append(("goal-mode robot + scripted person (both plan every step)", planning))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="fa-marl bench",
        description="Environment and planner throughput (env-steps/s, one process), with "
        "a pymunk ray-by-ray lidar reference measured in the same run.",
    )
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs; the best counts")
    args = parser.parse_args(argv)
    if args.steps < 10 or args.repeats < 1:
        parser.error("--steps must be >= 10 and --repeats >= 1")
    print(
        f"fa-marl bench on {platform.processor() or platform.machine()}, python "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    for label, value in run_benchmark(args.steps, args.repeats):
        unit = "x" if "speed-up" in label else "env-steps/s"
        print(f"{label:<78} {value:>9.1f} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
