"""The scale targets' five figures, each timed in turn with the performance anchors, so that
a slow spell of this machine shows as a slow spell and not as slow code.

    python experiments/scale/normalized.py --rounds 5 \
        --json experiments/scale/results/normalized.json

Each round times, for every target workload, the three anchor workloads
(``fa_marl.evaluation.anchors``) and then the workload (``fa-marl bench``'s own timing
functions, one timed run each). The machine's speed in that round is the anchors' geometric
mean of measured / anchor; the workload's figure divided by it is what the anchors' machine,
on which the targets were set, would have measured. Per figure: the median over rounds of the
raw figure, of the speed, and of the normalised figure (with its range over rounds).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

from fa_marl.benchmark import bench_config, machine_info, time_planning_steps, time_velocity_steps
from fa_marl.common.files import atomic_write_json
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.evaluation.anchors import anchor_rates, anchor_runs, machine_speed
from fa_marl.evaluation.scale_bench import time_batched_planning, time_batched_velocity

#: figure name -> (target env-steps/s, its workload: () -> env-steps/s, one timed run);
#: the same calls and sizes as ``fa-marl bench --only single --only planning --only batched``
WORKLOADS: dict[str, tuple[float, Callable[[], float]]] = {
    "single_velocity_steps_per_s": (8000, lambda: time_velocity_steps(bench_config(), 2000, 1)),
    "single_planning_steps_per_s": (
        1500,
        lambda: time_planning_steps(
            EnvConfig(scenario=ScenarioConfig(n_obstacles=(10, 10))), 500, 1
        ),
    ),
    "batched_velocity_steps_per_s_n64": (25000, lambda: time_batched_velocity(64, 8000, 1)),
    "batched_velocity_steps_per_s_n256": (40000, lambda: time_batched_velocity(256, 8000, 1)),
    "batched_velocity_steps_per_s_n1024": (40000, lambda: time_batched_velocity(1024, 8000, 1)),
    "batched_planning_steps_per_s_n64": (6000, lambda: time_batched_planning(64, 1)),
}
"""The best-N target (40,000) is read off N = 256 and 1024 (the bench's best N has been 64
or 256; at N = 64 the 25,000 target applies)."""


def measure(rounds: int) -> dict[str, dict[str, list[float]]]:
    """Per figure, its raw rate, the machine's speed and the normalised rate in each round."""
    runs = anchor_runs()
    anchor_rates(runs, 1)  # warm-up: imports, first calls
    for _, workload in WORKLOADS.values():
        workload()
    out = {name: {"raw": [], "speed": [], "normalised": []} for name in WORKLOADS}
    for r in range(rounds):
        for name, (_, workload) in WORKLOADS.items():
            speed = machine_speed(anchor_rates(runs, 1))
            rate = workload()
            out[name]["raw"].append(rate)
            out[name]["speed"].append(speed)
            out[name]["normalised"].append(rate / speed)
        print(f"round {r + 1}/{rounds} done", file=sys.stderr, flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds (default 5)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    results = measure(args.rounds)
    print(
        "| figure | raw (median) | machine speed (median) | normalised (median, range) "
        "| target | met |"
    )
    print("|---|---:|---:|---:|---:|:---:|")
    summary = {}
    for name, series in results.items():
        target = WORKLOADS[name][0]
        raw, speed = statistics.median(series["raw"]), statistics.median(series["speed"])
        norm = statistics.median(series["normalised"])
        low, high = min(series["normalised"]), max(series["normalised"])
        met = "yes" if norm >= target else "**no**"
        print(
            f"| `{name}` | {raw:,.0f} | {speed:.2f}x | {norm:,.0f} ({low:,.0f}-{high:,.0f}) "
            f"| {target:,} | {met} |"
        )
        summary[name] = {"target": target, **series}
    if args.json:
        atomic_write_json(args.json, {"figures": summary, "machine": machine_info()})


if __name__ == "__main__":
    main()
