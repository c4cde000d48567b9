"""A fingerprint of whole episodes of the single env: a SHA-256 over every observation,
reward, termination, truncation and info value, bit for bit, of seeded episodes in both
robot action modes, with and without moving obstacles; with ``--batched N``, the same for
the batched env (N envs, finished ones reset as they end).

Run it before and after a change to the simulator that should not change a trajectory (a
compiled kernel, a reordered loop); equal digests mean equal episodes on this machine:

    python experiments/scale/episode_digest.py --episodes 6

The old code can be run from a git worktree (``git worktree add /tmp/old REV``, then, from a
directory outside the repository, ``PYTHONPATH=/tmp/old python
/tmp/old/experiments/scale/episode_digest.py``).
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from fa_marl.algos.policies import heuristic_action
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.envs.batched import BatchedFollowAheadEnv

#: (label, config): the settings whose episodes are fingerprinted
SETTINGS = (
    ("velocity", EnvConfig()),
    ("goal", EnvConfig(robot_action="goal")),
    (
        "velocity, 3 moving obstacles",
        EnvConfig(scenario=ScenarioConfig(n_moving_obstacles=3)),
    ),
    (
        "goal, 3 moving obstacles",
        EnvConfig(robot_action="goal", scenario=ScenarioConfig(n_moving_obstacles=3)),
    ),
)


def digest(config: EnvConfig, episodes: int, seed: int) -> tuple[str, int]:
    """(hex digest, env steps) of ``episodes`` episodes from ``reset(seed=seed)`` on: the
    person scripted, the robot acting at random (velocity) or near the heuristic's goal."""
    env = FollowAheadEnv(config)
    person = ScriptedHuman(config)
    rng = np.random.default_rng(seed)
    goal = heuristic_action(config, config.best_distance)
    h = hashlib.sha256()
    steps = 0
    observations, infos = env.reset(seed=seed)
    for _ in range(episodes):
        while env.agents:
            if config.robot_action == "goal":
                robot = np.clip(goal + rng.normal(0.0, 0.2, 2), -1.0, 1.0)
            else:
                robot = rng.uniform(-1.0, 1.0, 2)
            actions = {ROBOT_AGENT: robot, HUMAN_AGENT: person(observations[HUMAN_AGENT])}
            observations, rewards, terminations, truncations, infos = env.step(actions)
            steps += 1
            for agent in (ROBOT_AGENT, HUMAN_AGENT):
                h.update(observations[agent].tobytes())
                h.update(np.float64(rewards[agent]).tobytes())
                h.update(bytes((terminations[agent], truncations[agent])))
                h.update(np.array(list(infos[agent].values()), float).tobytes())
        observations, infos = env.reset()
    return h.hexdigest(), steps


def batched_digest(config: EnvConfig, n_envs: int, calls: int, seed: int) -> tuple[str, int]:
    """(hex digest, env steps) of ``calls`` steps of the batched env with ``n_envs`` envs
    seeded ``seed``, ``seed + 1``, ...; the actions drawn as in ``digest``, finished envs
    reset after each call."""
    env = BatchedFollowAheadEnv(config, n_envs)
    person = ScriptedHuman(config)
    rng = np.random.default_rng(seed)
    goal = heuristic_action(config, config.best_distance)
    h = hashlib.sha256()
    observations, _ = env.reset(seed=seed)
    for _ in range(calls):
        if config.robot_action == "goal":
            robot = np.clip(goal + rng.normal(0.0, 0.2, (n_envs, 2)), -1.0, 1.0)
        else:
            robot = rng.uniform(-1.0, 1.0, (n_envs, 2))
        observations, rewards, terminated, truncated, infos = env.step(
            robot, person.act_batch(observations[HUMAN_AGENT])
        )
        for agent in (ROBOT_AGENT, HUMAN_AGENT):
            h.update(observations[agent].tobytes())
            h.update(rewards[agent].tobytes())
        h.update(np.stack((terminated, truncated)).tobytes())
        h.update(np.stack(list(infos.values())).tobytes())
        if env.done.any():
            observations, _ = env.reset(mask=env.done)
    return h.hexdigest(), calls * n_envs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=6, help="per setting (default 6)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--batched", type=int, default=0, metavar="N", help="also the batched env with N envs"
    )
    parser.add_argument(
        "--calls", type=int, default=400, help="batched env steps per setting (default 400)"
    )
    args = parser.parse_args()
    for label, config in SETTINGS:
        hex_digest, steps = digest(config, args.episodes, args.seed)
        print(f"{label:30s} {steps:6d} steps  {hex_digest}")
    if args.batched:
        for label, config in SETTINGS:
            hex_digest, steps = batched_digest(config, args.batched, args.calls, args.seed)
            print(f"batched, {label:21s} {steps:6d} steps  {hex_digest}")


if __name__ == "__main__":
    main()
