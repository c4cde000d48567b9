"""Print the README's scale table from a ``fa-marl bench --json`` file.

    fa-marl bench --only batched --only single --only planning --only collection \
        --only backends --json experiments/scale/results/bench.json
    python experiments/scale/table.py experiments/scale/results/bench.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROWS = (
    ("single_velocity_steps_per_s", "single env, velocity actions (`single` group)", 8000),
    ("reference_single_velocity_steps_per_s", "single env, velocity actions (same run)", None),
    ("batched_velocity_steps_per_s_n1", "batched, velocity, N = 1", None),
    ("batched_velocity_steps_per_s_n16", "batched, velocity, N = 16", None),
    ("batched_velocity_steps_per_s_n64", "batched, velocity, N = 64", 25000),
    ("batched_velocity_steps_per_s_n256", "batched, velocity, N = 256", None),
    ("batched_velocity_steps_per_s_n1024", "batched, velocity, N = 1024", None),
    ("batched_velocity_steps_per_s_best", "batched, velocity, best N", 40000),
    ("single_planning_steps_per_s", "single env, both planning (`planning` group)", 1500),
    ("reference_single_planning_steps_per_s", "single env, both planning (same run)", None),
    ("batched_planning_steps_per_s_n16", "batched, both planning, N = 16", None),
    ("batched_planning_steps_per_s_n64", "batched, both planning, N = 64", 6000),
    ("batched_planning_steps_per_s_n256", "batched, both planning, N = 256", None),
    ("collector_single_goal_frames_per_s", "TorchRL Collector + TD3 actor, single env, goal", None),
    ("collector_batched16_goal_frames_per_s", "same, 16 batched envs, goal", None),
    ("collector_single_velocity_frames_per_s", "same, single env, velocity", None),
    ("collector_batched16_velocity_frames_per_s", "same, 16 batched envs, velocity", None),
    ("suite_wall_s_local_1", "`smoke` suite wall time, 1 local worker", None),
    ("suite_wall_s_local_2", "`smoke` suite wall time, 2 local workers", None),
    ("suite_wall_s_ray_2", "`smoke` suite wall time, Ray, 2 CPUs (start-up included)", None),
)


def main(path: str) -> None:
    data = json.loads(Path(path).read_text())
    figures, units = data["figures"], data["units"]
    machine = data["machine"]
    code = machine["fa_marl"]
    commit = code.get("git_commit", "?")[:10] if isinstance(code, dict) else code
    print(
        f"{machine['cpu']}, {machine['cpu_count']} CPUs, python {machine['python']}, "
        f"numpy {machine['numpy']}, pymunk {machine['pymunk']}, commit {commit}\n"
    )
    print("| configuration | figure | target | met |")
    print("|---|---:|---:|:---:|")
    for name, label, target in ROWS:
        if name not in figures:
            continue
        value = figures[name]
        unit = units[name].replace("env-steps/s", "steps/s")
        shown = f"{value:,.0f} {unit}" if value >= 100 else f"{value:.1f} {unit}"
        met = "" if target is None else ("yes" if value >= target else "**no**")
        print(f"| {label} | {shown} | {'' if target is None else f'{target:,}'} | {met} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "experiments/scale/results/bench.json")
