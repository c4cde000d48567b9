"""Where a batched env step goes: the time of each stage, per step, for the two workloads
of ``fa-marl bench --only batched`` (random velocity actions; goal-mode robots and scripted
people both planning every step).

    python experiments/scale/stage_times.py --n 1024 --workload velocity
    python experiments/scale/stage_times.py --n 64 --workload planning

Each stage function is wrapped with a timer (stages nest: ``plan_many`` includes its
clearance test, rollouts and cost-to-go maps), so the shares are of the whole step's
wall time; the wrappers add a few microseconds per call.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import fa_marl.envs.batched as batched
import fa_marl.envs.batched_planner as planner
import fa_marl.envs.scripted_human as scripted_human
from fa_marl.algos.policies import heuristic_action
from fa_marl.benchmark import bench_config

ENV_STAGES = ("_advance_physics", "_scan", "_record_history", "_advance_progress", "_info")
PLANNER_STAGES = ("plan_many", "plan_rollouts", "dwa_choice", "CostToGoBatch")


def timed(totals: dict[str, float], name: str, fn):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] = totals.get(name, 0.0) + time.perf_counter() - start

    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=64, help="batched envs (default 64)")
    parser.add_argument("--workload", choices=("velocity", "planning"), default="planning")
    parser.add_argument("--steps", type=int, default=30, help="timed steps (default 30)")
    args = parser.parse_args()

    totals: dict[str, float] = {}
    for name in PLANNER_STAGES:
        wrapped = timed(totals, name, getattr(planner, name))
        setattr(planner, name, wrapped)
        for module in (batched, scripted_human):  # the names they imported
            if hasattr(module, name):
                setattr(module, name, wrapped)
    planning = args.workload == "planning"
    config = bench_config(robot_action="goal") if planning else bench_config()
    env = batched.BatchedFollowAheadEnv(config, args.n)
    for name in ENV_STAGES:
        setattr(env, name, timed(totals, name, getattr(env, name)))
    person = scripted_human.ScriptedHuman(config)
    goal = np.tile(heuristic_action(config, config.best_distance), (args.n, 1))
    rng = np.random.default_rng(0)
    observations, _ = env.reset(seed=0)

    def step() -> None:
        nonlocal observations
        if planning:
            observations = env.step(goal, person.act_batch(observations["human_0"]))[0]
        else:
            env.step(*rng.uniform(-1, 1, (2, args.n, 2)))

    for _ in range(5):  # warm-up
        step()
    totals.clear()
    start = time.perf_counter()
    for _ in range(args.steps):
        step()
    wall = time.perf_counter() - start
    print(f"{args.workload}, N = {args.n}: {args.steps * args.n / wall:,.0f} env-steps/s")
    for name, seconds in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"  {name:20s} {1e3 * seconds / args.steps:7.2f} ms/step  {seconds / wall:4.0%}")


if __name__ == "__main__":
    main()
