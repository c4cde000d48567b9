"""Front-zone fraction per route type for several run folders, side by side, 95% CIs.

    python experiments/mcts/plot_routes.py \\
        runs/compare-v1/{heuristic,hinn,mcts-cv,mcts-hinn,mcts,mcts-reactive,mcts-oracle} \\
        --out docs/mcts_by_route.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", help="run folders (each with summary.json)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    summaries = [json.loads((Path(r) / "summary.json").read_text()) for r in args.runs]
    groups = ["overall"] + list(summaries[0]["by_route"])
    width = 0.8 / len(summaries)
    fig = Figure(figsize=(10, 3.8))
    ax = fig.subplots()
    x = np.arange(len(groups))
    for i, summary in enumerate(summaries):
        stats = [summary["overall"]] + [summary["by_route"][g] for g in groups[1:]]
        means = [s["front_zone_frac"] for s in stats]
        errors = [s.get("front_zone_frac_ci95") or 0.0 for s in stats]
        ax.bar(x + (i - (len(summaries) - 1) / 2) * width, means, width, yerr=errors, capsize=2,
               label=summary["policy"])  # fmt: skip
    ax.set_xticks(x, [g.replace("_", " ") for g in groups])
    ax.set_ylabel("front-zone fraction of steps")
    ax.set_ylim(0, 1)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncols=len(summaries), loc="upper center", bbox_to_anchor=(0.5, 1.13))
    suite = summaries[0]["suite"]
    fig.suptitle(f"{suite}: front-zone fraction, mean and 95% CI", fontsize=10, y=0.99)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
