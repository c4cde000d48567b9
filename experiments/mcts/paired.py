"""Paired per-episode differences between run folders on the same suite (mean and 95% CI).

Each policy played the same 150 scenarios of v1, so the episode-by-episode difference has a
far tighter interval than the two unpaired means:

    python experiments/mcts/paired.py runs/compare-v1/heuristic runs/compare-v1/mcts ...

``--route`` and ``--placement`` (each repeatable) keep the episodes of those route types and
start placements only.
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
    parser.add_argument(
        "--route", action="append", default=None, help="only episodes of this route type"
    )
    parser.add_argument(
        "--placement", action="append", default=None, help="only episodes of this start"
    )
    args = parser.parse_args()
    keep = {"route": args.route, "placement": args.placement}
    base = _episodes(args.baseline, args.metric, keep)
    chosen = "".join(f", {k} {'/'.join(v)}" for k, v in keep.items() if v)
    print(f"paired difference in {args.metric} vs {Path(args.baseline).name}{chosen}")
    print("| run | n | mean difference | 95% CI |")
    print("|---|---:|---:|---:|")
    for run in args.runs:
        other = _episodes(run, args.metric, keep)
        if other.keys() != base.keys():
            raise SystemExit(f"{run} holds other episodes than {args.baseline}")
        mean, half = mean_ci95([other[k] - base[k] for k in sorted(base)])
        print(f"| {Path(run).name} | {len(base)} | {mean:+.3f} | "
              f"[{mean - half:+.3f}, {mean + half:+.3f}] |")  # fmt: skip


def _episodes(folder: str, metric: str, keep: dict[str, list | None]) -> dict[tuple, float]:
    """{(index, scenario digest): metric} of a run folder's episodes.csv, those whose columns
    hold one of the ``keep`` values (a column with None: any)."""
    with open(Path(folder) / "episodes.csv") as f:
        rows = [
            r
            for r in csv.DictReader(f)
            if all(values is None or r[column] in values for column, values in keep.items())
        ]
    return {(r["index"], r["scenario_digest"]): float(r[metric]) for r in rows}


if __name__ == "__main__":
    main()
