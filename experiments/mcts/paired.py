"""Paired per-episode differences between run folders on the same suite (mean and 95% CI).

Each policy played the same 150 scenarios of v1, so the episode-by-episode difference has a
far tighter interval than the two unpaired means:

    python experiments/mcts/paired.py runs/compare-v1/heuristic runs/compare-v1/mcts ...
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from fa_marl.evaluation.metrics import mean_ci95


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("baseline", help="run folder of the reference policy")
    parser.add_argument("runs", nargs="+", help="run folders compared with it")
    parser.add_argument("--metric", default="front_zone_frac")
    parser.add_argument("--route", default=None, help="only episodes of this route type")
    args = parser.parse_args()
    base = _episodes(args.baseline, args.metric, args.route)
    print(f"paired difference in {args.metric} vs {Path(args.baseline).name}"
          + (f", {args.route} routes" if args.route else ""))  # fmt: skip
    print("| run | n | mean difference | 95% CI |")
    print("|---|---:|---:|---:|")
    for run in args.runs:
        other = _episodes(run, args.metric, args.route)
        if other.keys() != base.keys():
            raise SystemExit(f"{run} holds other episodes than {args.baseline}")
        mean, half = mean_ci95([other[k] - base[k] for k in sorted(base)])
        print(f"| {Path(run).name} | {len(base)} | {mean:+.3f} | "
              f"[{mean - half:+.3f}, {mean + half:+.3f}] |")  # fmt: skip


def _episodes(folder: str, metric: str, route: str | None) -> dict[tuple, float]:
    """{(index, scenario digest): metric} of a run folder's episodes.csv."""
    with open(Path(folder) / "episodes.csv") as f:
        rows = [r for r in csv.DictReader(f) if route is None or r["route"] == route]
    return {(r["index"], r["scenario_digest"]): float(r[metric]) for r in rows}


if __name__ == "__main__":
    main()
