"""TD3 variants side by side: smoke front-zone fraction and return vs real env steps.

    python experiments/td3/plot_variants.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]
    python experiments/td3/plot_variants.py OUT.png ... --mode velocity   (the title's mode)

Runs sharing a label are one variant (several seeds: the mean is drawn thick, each run
thin). Each run's ``eval.csv`` (and ``train_episodes.csv``) is copied to
``experiments/td3/results/runs/<run name>/`` so the figure can be redrawn without the run
folders; the heuristic's smoke level (evaluated here) is drawn dashed. Writes the curve data
beside the figure (``OUT.json``).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plot_curves import KEYS, heuristic_levels, on_common_frames, read_curve, save  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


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
    parser.add_argument("--mode", default="goal", help="the action mode named in the title")
    args = parser.parse_args()

    variants: dict[str, list[Path]] = {}
    for item in args.runs:
        label, _, path = item.partition("=")
        variants.setdefault(label, []).append(Path(path))
    levels = heuristic_levels()

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    data = {"heuristic": levels, "variants": {}}
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for colour, (label, dirs) in zip(colours, variants.items()):
        curves = [read_curve(d) for d in dirs]
        for d in dirs:
            keep_csvs(d)
        frames, by_key = on_common_frames(curves)
        record = {"runs": [str(d) for d in dirs], "frames": frames.tolist()}
        for ax, key in zip(axes, KEYS):
            values = by_key[key]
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
    fig.suptitle(f"TD3 {args.mode} mode, variants (mean over seeds thick, each seed thin)")
    fig.tight_layout()
    save(fig, args.out, data, dpi=110)


if __name__ == "__main__":
    main()
