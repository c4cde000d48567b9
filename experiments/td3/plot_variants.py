"""TD3 variants side by side: smoke front-zone fraction and return vs real env steps.

    python experiments/td3/plot_variants.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]

Runs sharing a label are one variant (several seeds: the mean is drawn thick, each run
thin). Each run's ``eval.csv`` (and ``train_episodes.csv``) is copied to
``experiments/td3/results/runs/<run name>/`` so the figure can be redrawn without the run
folders; the heuristic's smoke level (evaluated here) is drawn dashed. Writes the curve data
beside the figure (``OUT.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fa_marl.evaluation.runner import evaluate  # noqa: E402
from fa_marl.evaluation.suite import get_suite  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
KEYS = ("front_zone_frac", "return")


def read_curve(run_dir: Path) -> dict[str, np.ndarray]:
    with (run_dir / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("frames", *KEYS)}


def keep_csvs(run_dir: Path) -> None:
    dest = RESULTS / "runs" / run_dir.name
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("eval.csv", "train_episodes.csv", "config.json"):
        if (run_dir / name).exists():
            shutil.copyfile(run_dir / name, dest / name)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    args = parser.parse_args()

    variants: dict[str, list[Path]] = {}
    for item in args.runs:
        label, _, path = item.partition("=")
        variants.setdefault(label, []).append(Path(path))
    heuristic = [r.metrics for r in evaluate("heuristic", get_suite("smoke"), progress=False)]
    levels = {k: float(np.mean([m[k] for m in heuristic])) for k in KEYS}

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    data = {"heuristic": levels, "variants": {}}
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for colour, (label, dirs) in zip(colours, variants.items()):
        curves = [read_curve(d) for d in dirs]
        for d in dirs:
            keep_csvs(d)
        common = min(c["frames"][-1] for c in curves)
        frames = curves[0]["frames"][curves[0]["frames"] <= common]
        record = {"runs": [str(d) for d in dirs], "frames": frames.tolist()}
        for ax, key in zip(axes, KEYS):
            values = np.stack([np.interp(frames, c["frames"], c[key]) for c in curves])
            for c in curves:
                ax.plot(c["frames"], c[key], color=colour, alpha=0.3, lw=0.8)
            ax.plot(frames, values.mean(0), color=colour, lw=2, label=f"{label} ({len(dirs)})")
            record[key] = values.mean(0).tolist()
        data["variants"][label] = record
    for ax, key, name in zip(
        axes, KEYS, ("front-zone fraction (smoke)", "episode return (smoke, mean of 10)")
    ):
        ax.axhline(levels[key], color="black", ls="--", lw=1, label="heuristic")
        ax.set_xlabel("real environment steps")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("TD3 goal mode, variants (mean over seeds thick, each seed thin)")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    args.out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
