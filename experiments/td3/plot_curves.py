"""Learning curves: smoke front-zone fraction and return vs real env steps, over seeds.

    python experiments/td3/plot_curves.py OUT.png RUN_DIR [RUN_DIR ...] [--title T]

Reads each run's ``eval.csv`` (one row per evaluation of the deterministic policy on the
smoke suite), draws the mean over runs with the min-max band and each run thin, and the
heuristic's level on the same suite (evaluated here) as a dashed line. Writes the curve
data beside the figure (``OUT.json``: mean, min, max and each run's curve, on the first run's
evaluation points).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fa_marl.evaluation.runner import evaluate  # noqa: E402
from fa_marl.evaluation.suite import get_suite  # noqa: E402

KEYS = ("front_zone_frac", "return")


def read_curve(run_dir: Path) -> dict[str, np.ndarray]:
    with (run_dir / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("frames", *KEYS)}


def on_common_frames(curves: list[dict[str, np.ndarray]]):
    """(frames, {key: values (runs, frames)}): the first run's evaluation points within the
    range every run covers, the others interpolated there (runs with held actions evaluate
    at slightly different real steps)."""
    common = min(c["frames"][-1] for c in curves)
    frames = curves[0]["frames"][curves[0]["frames"] <= common]
    return frames, {
        k: np.stack([np.interp(frames, c["frames"], c[k]) for c in curves]) for k in KEYS
    }


def heuristic_levels() -> dict[str, float]:
    """The heuristic's mean front zone and return on the smoke suite (evaluated now)."""
    heuristic = [r.metrics for r in evaluate("heuristic", get_suite("smoke"), progress=False)]
    return {k: float(np.mean([m[k] for m in heuristic])) for k in KEYS}


def save(fig, out: Path, data: dict, dpi: int) -> None:
    """Write the figure to ``out`` and its curve data beside it (``out`` with ``.json``)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    print(f"wrote {out} and {out.with_suffix('.json')}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--title", default="TD3")
    args = parser.parse_args()

    curves = [read_curve(r) for r in args.runs]
    frames, by_key = on_common_frames(curves)
    levels = heuristic_levels()

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    data = {"frames": frames.tolist(), "runs": [str(r) for r in args.runs], "heuristic": levels}
    for ax, key, label in (
        (axes[0], "front_zone_frac", "front-zone fraction (smoke)"),
        (axes[1], "return", "episode return (smoke, mean of 10)"),
    ):
        values = by_key[key]
        for v in values:
            ax.plot(frames, v, color="tab:blue", alpha=0.25, lw=0.8)
        ax.plot(
            frames,
            values.mean(0),
            color="tab:blue",
            lw=2,
            label=f"TD3, mean of {len(curves)} seeds",
        )
        ax.fill_between(
            frames,
            values.min(0),
            values.max(0),
            color="tab:blue",
            alpha=0.15,
            label="min-max over seeds",
        )
        ax.axhline(levels[key], color="tab:orange", ls="--", label="heuristic")
        ax.set_xlabel("real environment steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        data[key] = {
            "mean": values.mean(0).tolist(),
            "min": values.min(0).tolist(),
            "max": values.max(0).tolist(),
            "per_run": values.tolist(),
        }
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(args.title)
    fig.tight_layout()
    save(fig, args.out, data, dpi=120)


if __name__ == "__main__":
    main()
