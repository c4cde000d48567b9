"""Real env steps TD3 needed to first reach a smoke-suite return: the World Model's step
target compares its total real steps with this.

    python experiments/world_model/steps_to_return.py RETURN EVAL_CSV [EVAL_CSV ...]

For each TD3 run's ``eval.csv`` (columns ``frames``, ``return``: the deterministic actor on
``smoke`` every ``eval_interval`` steps) prints the first ``frames`` at which the return is
at least RETURN, then the same for the runs' mean curve (the runs evaluated at the same
points up to a few steps; their mean is taken row by row over the rows all runs have).
"""

from __future__ import annotations

import csv
import sys


def curve(path: str) -> list[tuple[int, float]]:
    with open(path) as f:
        return [(int(r["frames"]), float(r["return"])) for r in csv.DictReader(f)]


def first_reaching(points: list[tuple[int, float]], target: float) -> int | None:
    return next((frames for frames, value in points if value >= target), None)


if __name__ == "__main__":
    target, paths = float(sys.argv[1]), sys.argv[2:]
    curves = [curve(p) for p in paths]
    for path, points in zip(paths, curves, strict=True):
        print(f"{path}: first return >= {target:g} at {first_reaching(points, target)} frames")
    rows = min(len(c) for c in curves)
    mean = [
        (max(c[i][0] for c in curves), sum(c[i][1] for c in curves) / len(curves))
        for i in range(rows)
    ]
    print(f"mean of {len(curves)} runs: first >= {target:g} at {first_reaching(mean, target)}")
