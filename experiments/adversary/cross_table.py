"""The cross table: robots x people on one suite, from ``fa-marl eval`` run folders.

    for robot in heuristic hinn td3 world-model td3-robust; do
      for person in scripted adversary adversary-r2; do
        fa-marl eval --policy $robot --person $person --suite v1 --no-plots \
          --out runs/cross/$robot-$person
      done
    done
    python experiments/adversary/cross_table.py runs/cross \
        > experiments/adversary/results/cross_v1.md

Each cell: front-zone fraction [95% CI], mean return ± 95% CI half-width, robot-obstacle and
robot-person collision rates (per episode), from each run folder's ``summary.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from fa_marl.evaluation.run_folder import load_run


def main(root: str) -> None:
    runs = {}
    for folder in sorted(Path(root).iterdir()):
        if folder.is_dir():
            summary = load_run(folder)["summary"]
            runs[(summary["policy"], summary["person"])] = summary
    robots = list(dict.fromkeys(robot for robot, _ in runs))
    people = sorted(dict.fromkeys(person for _, person in runs), key=lambda p: p != "scripted")
    suites = {s["suite_name"] for s in runs.values()}
    print(
        f"suite {', '.join(sorted(suites))}; cells: front zone [95% CI] / return ± CI / "
        "obstacle coll. / person coll.\n"
    )
    print("| robot | " + " | ".join(f"person: {p}" for p in people) + " |")
    print("|---|" + "---|" * len(people))
    for robot in robots:
        cells = []
        for person in people:
            s = runs.get((robot, person))
            if s is None:
                cells.append("")
                continue
            o = s["overall"]
            cells.append(
                f"{o['front_zone_frac']:.2f} [{o['front_zone_frac_ci95_low']:.2f}, "
                f"{o['front_zone_frac_ci95_high']:.2f}] / {o['return_mean']:.0f} ± "
                f"{o['return_mean_ci95']:.0f} / {o['obstacle_collision_rate']:.2f} / "
                f"{o['person_collision_rate']:.2f}"
            )
        print(f"| {robot} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/cross")
