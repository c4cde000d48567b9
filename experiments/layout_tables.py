"""The observation and action layouts of the default env as markdown (the README's tables).

    python experiments/layout_tables.py            # print them
    python experiments/layout_tables.py --write    # replace them in README.md

``tests/test_docs.py`` fails when the README's tables differ from this output.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fa_marl.envs import FollowAheadEnv

README = Path(__file__).resolve().parents[1] / "README.md"
START, END = "<!-- layout-tables:start -->", "<!-- layout-tables:end -->"


def layout_markdown() -> str:
    env = FollowAheadEnv()
    cfg, r, p = env.config, env.config.robot, env.config.person
    lines = [
        f"### robot_0 observation ({env.robot_layout.size} float32 values)",
        "",
        env.robot_layout.describe(),
        "",
        "The first 47 values are LBGP's relative state.",
        "",
        f"### human_0 observation ({env.human_layout.size} float32 values)",
        "",
        env.human_layout.describe(),
        "",
        "### Actions (both agents: `Box(-1, 1, (2,))`, finite values outside are clipped)",
        "",
        "| agent | mode | a[0] | a[1] |",
        "|---|---|---|---|",
        f"| robot_0 | `velocity` | linear speed: a * {r.max_speed:g} m/s forward, "
        f"a * {r.max_reverse_speed:g} m/s backward | turn rate: a * {r.max_turn_rate:g} rad/s |",
        f"| robot_0 | `goal` | goal x = a * {cfg.goal_range:g} m in the person's frame | "
        f"goal y = a * {cfg.goal_range:g} m in the person's frame |",
        f"| human_0 | velocities | linear speed: a * {p.max_speed:g} m/s (no walking "
        f"backwards) | turn rate: a * {p.max_turn_rate:g} rad/s |",
    ]
    return "\n".join(lines)


def readme_block(text: str) -> str:
    """The part of the README between the layout-table markers."""
    return text.split(START, 1)[1].split(END, 1)[0].strip("\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="replace the tables in README.md")
    args = parser.parse_args()
    tables = layout_markdown()
    if not args.write:
        print(tables)
        return
    text = README.read_text()
    head, rest = text.split(START, 1)
    tail = rest.split(END, 1)[1]
    README.write_text(f"{head}{START}\n{tables}\n{END}{tail}")
    print(f"updated {README}")


if __name__ == "__main__":
    main()
