"""Write docs/frame.png, the README's rendered frame: 90 steps of the goal-mode heuristic
robot and the scripted person on a seeded scenario with obstacles (the overlay names the
policy and the seed; the walked paths, the legend and the scale bar are drawn).

    python experiments/readme_frame.py [--seed 6] [--steps 90] [--out docs/frame.png]
"""

import argparse

from fa_marl.algos.policies import make_policy
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.envs.video import save_frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument("--steps", type=int, default=90)
    parser.add_argument("--out", default="docs/frame.png")
    args = parser.parse_args()
    config = EnvConfig(robot_action="goal", scenario=ScenarioConfig(n_obstacles=(9, 9)))
    env = FollowAheadEnv(
        config, render_mode="rgb_array", render_options={"policy": "heuristic", "seed": args.seed}
    )
    policy = make_policy("heuristic", config)
    human = ScriptedHuman(config)
    policy.reset(seed=args.seed)
    observations, _ = env.reset(seed=args.seed)
    env.render()  # the renderer collects the walked paths and the return from every frame
    for _ in range(args.steps):
        actions = {
            ROBOT_AGENT: policy.act(observations[ROBOT_AGENT]),
            HUMAN_AGENT: human(observations[HUMAN_AGENT]),
        }
        observations, *_ = env.step(actions)
        if not env.agents:
            break
        env.render()
    save_frame(env, args.out)
    print(f"wrote {args.out} after {env.steps} steps")


if __name__ == "__main__":
    main()
