"""DAgger rounds of ``fa-marl train robust-student`` runs: the front zone of each round's
driver (round 0 the teacher, round r the student fit after round r - 1) per person.

    python experiments/adversary/plot_dagger.py OUT.png "LABEL=RUN_DIR" ...
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def scalar(run: Path, name: str) -> list[tuple[int, float]]:
    with open(run / "csv" / "scalars" / f"{name}.csv") as f:
        return [(int(float(r[0])), float(r[1])) for r in csv.reader(f)]


def main(out: str, runs: list[str]) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, person in zip(axes, ("scripted", "adversary")):
        for spec, style in zip(runs, ("o-", "s-", "^-", "d-")):
            label, _, path = spec.partition("=")
            points = scalar(Path(path), f"front_zone_{person}")
            ax.plot([r for r, _ in points], [v for _, v in points], style, label=label, ms=4)
        ax.axvline(0.5, color="grey", lw=0.8, ls=":")
        ax.set_title(f"person: {person}")
        ax.set_xlabel("round (0: the teacher drives; r: the student of round r - 1)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("front-zone fraction (its round's 150 episodes)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
