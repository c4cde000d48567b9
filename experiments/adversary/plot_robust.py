"""Robust-robot training runs side by side: the robot's smoke front-zone fraction against each
person (scripted, adversary) vs real env steps.

    python experiments/adversary/plot_robust.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]

Reads each run's ``eval_episodes.csv`` (one row per smoke episode of every evaluation, with
the person who walked it) and writes the figure and its data (``OUT.json``: per run and
person, the frames and the mean front zone of each evaluation).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plot_runs import labelled  # noqa: E402

PEOPLE = ("scripted", "adversary")


def read_curves(run_dir: Path) -> dict[str, dict[str, list[float]]]:
    """Per person: the evaluations' frames and mean smoke front zone, in frame order."""
    sums: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    with (run_dir / "eval_episodes.csv").open() as f:
        for row in csv.DictReader(f):
            sums[row["person"]][int(row["frames"])].append(float(row["front_zone_frac"]))
    missing = [p for p in PEOPLE if p not in sums]
    if missing:
        raise SystemExit(f"{run_dir}: no smoke episodes walked by {', '.join(missing)}")
    return {
        person: {
            "frames": sorted(by_frames),
            "front_zone_frac": [sum(v) / len(v) for _, v in sorted(by_frames.items())],
        }
        for person, by_frames in sums.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("runs", type=labelled, nargs="+", metavar="LABEL=RUN_DIR")
    args = parser.parse_args()
    data = {label: read_curves(run) for label, run in args.runs}
    fig, axes = plt.subplots(1, len(PEOPLE), figsize=(11, 4), sharey=True)
    for ax, person in zip(axes, PEOPLE, strict=True):
        for label, curves in data.items():
            curve = curves[person]
            ax.plot(curve["frames"], curve["front_zone_frac"], label=label, lw=1.2)
        ax.set_title(f"person: {person}")
        ax.set_xlabel("real env steps")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("smoke front-zone fraction (10 episodes)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    args.out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    print(f"written {args.out} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
