"""Where a batched env step goes: the time of each stage, per step, for the two workloads
of ``fa-marl bench --only batched`` (random velocity actions; goal-mode robots and scripted
people both planning every step).

    python experiments/scale/stage_times.py --n 1024 --workload velocity
    python experiments/scale/stage_times.py --n 64 --workload planning

Each stage function is wrapped with a timer (stages nest: ``plan_many`` includes its
rollouts, scoring and cost-to-go maps), so the shares are of the whole step's
wall time; the wrappers add a few microseconds per call.
"""

from __future__ import annotations

import argparse
import time
from contextlib import ExitStack
from unittest import mock

import numpy as np

import fa_marl.envs.batched as batched
import fa_marl.envs.batched_planner as batched_planner
import fa_marl.envs.scripted_human as scripted_human
from fa_marl.algos.policies import heuristic_action
from fa_marl.benchmark import bench_config
from fa_marl.envs.planner import DWAPlanner

ENV_STAGES = (
    "_advance_physics",
    "_scan",
    "_record_history",
    "_advance_progress",
    "_observations",
    "_info",
)
#: module functions (patched where the batched env and the scripted person imported them too)
PLANNER_FUNCTIONS = ("plan_many", "CostToGoBatch")
#: the single planner's methods that ``plan_many`` calls (the compiled rollouts and scoring)
PLANNER_METHODS = ("rollout_parts", "choose")


def timed(totals: dict[str, float], name: str, fn):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] = totals.get(name, 0.0) + time.perf_counter() - start

    return wrapper


def stage_times(n: int, workload: str, steps: int) -> tuple[float, dict[str, float]]:
    """(env-steps/s, seconds per step of each stage) over ``steps`` steps of N envs, after 5
    warm-up steps; the timers are removed on return."""
    totals: dict[str, float] = {}
    with ExitStack() as patches:
        for name in PLANNER_FUNCTIONS:
            wrapped = timed(totals, name, getattr(batched_planner, name))
            for module in (batched_planner, batched, scripted_human):
                if hasattr(module, name):
                    patches.enter_context(mock.patch.object(module, name, wrapped))
        for name in PLANNER_METHODS:
            method = timed(totals, name, getattr(DWAPlanner, name))
            patches.enter_context(mock.patch.object(DWAPlanner, name, method))
        planning = workload == "planning"
        config = bench_config(robot_action="goal") if planning else bench_config()
        env = batched.BatchedFollowAheadEnv(config, n)
        for name in ENV_STAGES:
            setattr(env, name, timed(totals, name, getattr(env, name)))
        person = scripted_human.ScriptedHuman(config)
        goal = np.tile(heuristic_action(config, config.best_distance), (n, 1))
        rng = np.random.default_rng(0)
        observations, _ = env.reset(seed=0)

        def step() -> None:
            nonlocal observations
            if planning:
                observations = env.step(goal, person.act_batch(observations["human_0"]))[0]
            else:
                env.step(*rng.uniform(-1, 1, (2, n, 2)))

        for _ in range(5):  # warm-up
            step()
        totals.clear()
        start = time.perf_counter()
        for _ in range(steps):
            step()
        wall = time.perf_counter() - start
    return steps * n / wall, {name: seconds / steps for name, seconds in totals.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=64, help="batched envs (default 64)")
    parser.add_argument("--workload", choices=("velocity", "planning"), default="planning")
    parser.add_argument("--steps", type=int, default=30, help="timed steps (default 30)")
    args = parser.parse_args()
    rate, per_step = stage_times(args.n, args.workload, args.steps)
    wall = args.n / rate
    print(f"{args.workload}, N = {args.n}: {rate:,.0f} env-steps/s")
    for name, seconds in sorted(per_step.items(), key=lambda kv: -kv[1]):
        print(f"  {name:20s} {1e3 * seconds:7.2f} ms/step  {seconds / wall:4.0%}")


if __name__ == "__main__":
    main()
