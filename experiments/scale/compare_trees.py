"""The single env's two bench workloads (or, with ``--batched``, the batched env's) on two
source trees, in turn, each timing in a fresh process: what a change to the simulator gains,
paired against the machine's drifting speed.

    git worktree add /tmp/old REV
    python experiments/scale/compare_trees.py /tmp/old --rounds 3 [--batched]

Per round: the old tree, then this one (``fa_marl`` imported from each, run from a directory
outside both so that neither shadows the other), each timing ``fa-marl bench``'s velocity
workload (``single_velocity_steps_per_s``: 2,000 steps, best of 3) and its planning workload
(``planning``: 500 steps of whole episodes, best of 3). Prints both rates and their ratio
per round, and the median ratio. ``--batched``: ``fa-marl bench --only batched``'s velocity
workload at N = 64 and N = 256 (8,000 env-steps, best of 3) and its planning workload at
N = 64 (``batched_*`` figures).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]

SNIPPET = """
import json, fa_marl
from fa_marl.benchmark import bench_config, time_planning_steps, time_velocity_steps
from fa_marl.config import EnvConfig, ScenarioConfig
velocity = time_velocity_steps(bench_config(), 2000, 3)
planning = time_planning_steps(EnvConfig(scenario=ScenarioConfig(n_obstacles=(10, 10))), 500, 3)
print(json.dumps({"from": fa_marl.__file__, "velocity": velocity, "planning": planning}))
"""
BATCHED_SNIPPET = """
import json, fa_marl
from fa_marl.evaluation.scale_bench import time_batched_planning, time_batched_velocity
rates = {f"velocity N={n}": time_batched_velocity(n, 8000, 3) for n in (64, 256)}
rates["planning N=64"] = time_batched_planning(64, 3)
print(json.dumps({"from": fa_marl.__file__, **rates}))
"""


def time_tree(tree: Path, snippet: str = SNIPPET) -> dict:
    """The snippet's rates (env-steps/s) with ``fa_marl`` imported from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    with tempfile.TemporaryDirectory() as outside:
        done = subprocess.run(
            [sys.executable, "-c", snippet],
            cwd=outside,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not Path(result["from"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"fa_marl came from {result['from']}, not from {tree}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("old", type=Path, help="the other source tree (e.g. a git worktree)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    parser.add_argument(
        "--batched", action="store_true", help="the batched env's workloads instead"
    )
    args = parser.parse_args()
    if not (args.old / "fa_marl" / "__init__.py").exists():
        parser.error(f"{args.old} holds no fa_marl package")
    snippet = BATCHED_SNIPPET if args.batched else SNIPPET
    ratios: dict[str, list[float]] = {}
    for r in range(args.rounds):
        old, new = time_tree(args.old, snippet), time_tree(HERE, snippet)
        workloads = [key for key in new if key != "from"]
        if not ratios:
            ratios = {workload: [] for workload in workloads}
            print("| round | " + " | ".join(f"{w} old / new | ratio" for w in workloads) + " |")
            print("|---:|" + "---:|---:|" * len(workloads))
        row = [f"| {r + 1}"]
        for workload in workloads:
            ratio = new[workload] / old[workload]
            ratios[workload].append(ratio)
            row.append(f"{old[workload]:,.0f} / {new[workload]:,.0f} | {ratio:.2f}x")
        print(" | ".join(row) + " |", flush=True)
    print(
        "median ratio: " + ", ".join(f"{w} {statistics.median(r):.2f}x" for w, r in ratios.items())
    )


if __name__ == "__main__":
    main()
