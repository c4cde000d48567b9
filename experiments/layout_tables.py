"""Print the observation and action layouts of the default env as markdown (for the README).

python experiments/layout_tables.py
"""

from fa_marl.envs import FollowAheadEnv


def main() -> None:
    env = FollowAheadEnv()
    cfg = env.config
    print(f"### robot_0 observation ({env.robot_layout.size} float32 values)\n")
    print(env.robot_layout.describe())
    print(f"\n### human_0 observation ({env.human_layout.size} float32 values)\n")
    print(env.human_layout.describe())
    print("\n### Actions (both agents: `Box(-1, 1, (2,))`, finite values outside are clipped)\n")
    print("| agent | mode | a[0] | a[1] |")
    print("|---|---|---|---|")
    r, p = cfg.robot, cfg.person
    print(
        f"| robot_0 | `velocity` | linear speed: a * {r.max_speed:g} m/s forward, "
        f"a * {r.max_reverse_speed:g} m/s backward | turn rate: a * {r.max_turn_rate:g} rad/s |"
    )
    print(
        f"| robot_0 | `goal` | goal x = a * {cfg.goal_range:g} m in the person's frame | "
        f"goal y = a * {cfg.goal_range:g} m in the person's frame |"
    )
    print(
        f"| human_0 | velocities | linear speed: a * {p.max_speed:g} m/s (no walking "
        f"backwards) | turn rate: a * {p.max_turn_rate:g} rad/s |"
    )


if __name__ == "__main__":
    main()
