"""The time of one navigation-planner decision (``DWAPlanner.plan``) on recorded inputs.

    python experiments/scale/planner_decision_time.py --steps 500 --rounds 3

Records every ``plan`` call (goal, obstacles, velocity, goal velocity) of ``--steps`` steps of
``fa-marl bench``'s planning workload (goal-mode robot and scripted person, both planning,
10 obstacles), then replays them ``--rounds`` times and prints microseconds per call per
round. Run it on two commits to compare planners on the same inputs.
"""

from __future__ import annotations

import argparse
import time

from fa_marl.benchmark import time_planning_steps
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import planner as planner_module


def record(steps: int) -> list[tuple]:
    """The (planner, goal, obstacles, velocity, goal velocity) of every call in the workload."""
    calls = []
    plan = planner_module.DWAPlanner.plan

    def recording(self, goal, obstacles, velocity, goal_velocity=None):
        calls.append((self, goal.copy(), obstacles, tuple(velocity), goal_velocity))
        return plan(self, goal, obstacles, velocity, goal_velocity)

    planner_module.DWAPlanner.plan = recording
    try:
        time_planning_steps(EnvConfig(scenario=ScenarioConfig(n_obstacles=(10, 10))), steps, 1)
    finally:
        planner_module.DWAPlanner.plan = plan
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=500, help="workload steps (default 500)")
    parser.add_argument("--rounds", type=int, default=3, help="replays (default 3)")
    args = parser.parse_args()
    calls = record(args.steps)
    print(f"{len(calls)} calls recorded")
    for r in range(args.rounds):
        start = time.perf_counter()
        for planner, goal, obstacles, velocity, goal_velocity in calls:
            planner.plan(goal, obstacles, velocity, goal_velocity)
        per_call = (time.perf_counter() - start) / len(calls) * 1e6
        print(f"round {r + 1}: {per_call:.1f} us per decision")


if __name__ == "__main__":
    main()
