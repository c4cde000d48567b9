"""Adversary training runs side by side: the robot's smoke front-zone fraction against the
person, and the person's route completion, vs person frames.

    python experiments/adversary/plot_runs.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]

Reads each run's ``eval.csv`` (one row per evaluation of the deterministic person on the
smoke suite against the run's robot) and writes the figure and its data (``OUT.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FIELDS = ("frames", "front_zone_frac", "completion")


def read_run(run_dir: Path) -> dict[str, list[float]]:
    with (run_dir / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in FIELDS}


def labelled(text: str) -> tuple[str, Path]:
    label, sep, path = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected LABEL=RUN_DIR, got {text!r}")
    return label, Path(path)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("runs", type=labelled, nargs="+")
    args = parser.parse_args()
    curves = {label: read_run(path) for label, path in args.runs}
    fig, (zone, done) = plt.subplots(1, 2, figsize=(10, 3.6), sharex=True)
    for label, c in curves.items():
        frames = [f / 1000 for f in c["frames"]]
        zone.plot(frames, c["front_zone_frac"], marker=".", label=label)
        done.plot(frames, c["completion"], marker=".", label=label)
    zone.set(xlabel="person frames (k)", ylabel="robot front-zone fraction on smoke")
    done.set(xlabel="person frames (k)", ylabel="person route completion on smoke")
    zone.legend(fontsize=8)
    zone.grid(alpha=0.3)
    done.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    args.out.with_suffix(".json").write_text(json.dumps(curves, indent=1))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
