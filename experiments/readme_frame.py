"""Write docs/frame.png, the README's rendered frame: 40 steps of the goal-mode heuristic
robot and the scripted person on a seeded scenario with obstacles.

    python experiments/readme_frame.py [--seed 6] [--steps 40] [--out docs/frame.png]
"""

import argparse

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.video import heuristic_act_fn, save_frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--out", default="docs/frame.png")
    args = parser.parse_args()
    config = EnvConfig(robot_action="goal", scenario=ScenarioConfig(n_obstacles=(9, 9)))
    env = FollowAheadEnv(config, render_mode="rgb_array")
    act = heuristic_act_fn(config)
    observations, _ = env.reset(seed=args.seed)
    for _ in range(args.steps):
        observations, *_ = env.step(act(observations, env))
        if not env.agents:
            break
    save_frame(env, args.out)
    print(f"wrote {args.out} after {env.steps} steps")


if __name__ == "__main__":
    main()
