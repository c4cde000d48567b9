"""How well MCTS's robot model predicts the navigation stack, and which turn gain fits it.

On episodes of a suite re-drawn with ``--seed`` (never v1's seeds), every ``--every`` steps
of a heuristic episode the live env is copied and rolled forward ``--horizon`` steps with
goal actions drawn from MCTS's goal set (held for the horizon) and the scripted person; the
robot model is run on the same goals with the person's TRUE rolled-out poses, and its
position error against the real robot is reported at 0.5, 1 and 2 s for each turn gain.

    python experiments/mcts/calibrate_robot_model.py --episodes 10 --seed 2000
"""

from __future__ import annotations

import argparse
import copy

import numpy as np

from fa_marl.algos.mcts.config import MCTSConfig
from fa_marl.algos.mcts.models import RobotModel, Rollout, robot_obstacles
from fa_marl.algos.policies import heuristic_action
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.evaluation.suite import get_suite, suite_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--every", type=int, default=25)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--gains", type=float, nargs="+", default=[0.5, 0.8, 1.2])
    parser.add_argument("--leads", type=float, nargs="+", default=[0.0, 1.0, 1.5, 2.0])
    args = parser.parse_args()

    settings = MCTSConfig()
    goals = np.array(settings.goals() + [settings.default_goal])
    suite = get_suite("v1").reseeded(args.seed)
    rng = np.random.default_rng(args.seed)
    errors = {
        (g, lead): [] for g in args.gains for lead in args.leads
    }  # per model: (samples, horizon) position errors, m
    for spec in list(suite.episodes)[:: max(1, len(suite) // args.episodes)][: args.episodes]:
        config, scenario = suite_scenario(spec, None, {"robot_action": "goal"})
        env = FollowAheadEnv(config)
        human = ScriptedHuman(config)
        obs, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
        heuristic = heuristic_action(config, config.best_distance)
        while env.agents:
            if env.steps % args.every == 0:
                a = int(rng.integers(len(goals)))
                truth = roll_held_goal(env, goals[a] / config.goal_range, args.horizon)
                if truth is not None:
                    robot_true, person_true = truth
                    state = np.concatenate((env.world.poses()[0], env.world.command[0]))
                    for gain, lead in errors:
                        rollout = Rollout(
                            config,
                            state,
                            person_true,
                            robot_obstacles(env),
                            goals,
                            args.horizon,
                            RobotModel(config, gain, lead),
                        )
                        _, states = rollout.simulate(np.full((1, args.horizon), a))
                        err = np.hypot(*(states[0, :, :2] - robot_true[:, :2]).T)
                        errors[gain, lead].append(err)
            obs, *_ = env.step({ROBOT_AGENT: heuristic, HUMAN_AGENT: human(obs[HUMAN_AGENT])})
    n = len(next(iter(errors.values())))
    print(f"robot model position error, m (mean over {n} rollouts)")
    print("| turn gain | lead time s | 0.5 s | 1.0 s | 2.0 s |")
    print("|---:|---:|---:|---:|---:|")
    for (gain, lead), rows in errors.items():
        e = np.mean(rows, axis=0)
        last = min(19, args.horizon - 1)
        print(f"| {gain:g} | {lead:g} | {e[4]:.3f} | {e[9]:.3f} | {e[last]:.3f} |")


def roll_held_goal(env, action, horizon):
    """The robot's and person's true poses (horizon, 3) and (horizon + 1, 3) under a held
    goal action, from a copy of the env; None if the episode ends first."""
    sim = copy.deepcopy(env)
    human = ScriptedHuman(sim.config)
    human_obs = sim.observe(HUMAN_AGENT)
    robot, person = [], [sim.world.poses()[1].copy()]
    for _ in range(horizon):
        if not sim.agents:
            return None
        observations, *_ = sim.step({ROBOT_AGENT: action, HUMAN_AGENT: human(human_obs)})
        human_obs = observations[HUMAN_AGENT]
        robot.append(sim.world.poses()[0].copy())
        person.append(sim.world.poses()[1].copy())
    return np.array(robot), np.array(person)


if __name__ == "__main__":
    main()
