"""The study's two World Model figures, done right, from a run folder's tables.

    python experiments/world_model/plot.py RUN_DIR OUT_DIR

- ``m_loss.png``: M's training and validation loss per epoch, each round in its own colour
  (the study's Fig. 3 plotted a decreasing "cumulative reward" instead);
- ``cmaes.png``: C's CMA-ES progress per generation (all rounds in a row): the dream's mean
  and best candidate return (each candidate's mean over its dream rollouts) and, at the
  generations where candidates were also run in the real env, their real mean and best
  per-episode return, with the heuristic's real return on the same scenarios as a line (the
  study's Fig. 4 plotted the negated fitness). For a run whose C was trained in the real env
  (``--controller-in real``) the candidates' real mean and best per-episode return of every
  generation, beside the heuristic on each generation's own scenarios (run here: the seeds
  are a function of the run's seed, round and generation, ``train.fitness_seeds``);
- ``dream_vs_real.png``: dream against real return of the candidates run in both, per round,
  with the Spearman correlation.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read(path: Path) -> list[dict[str, float]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    out = []
    for row in rows:
        parsed = {}
        for k, v in row.items():
            try:
                parsed[k] = float(v)
            except (TypeError, ValueError):
                parsed[k] = v
        out.append(parsed)
    return out


def plot_m_loss(rows, out: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    offset = 0
    for r in sorted({int(x["round"]) for x in rows}):
        part = [x for x in rows if int(x["round"]) == r]
        epochs = offset + np.arange(len(part))
        colour = f"C{r}"
        ax.plot(epochs, [x["train_loss"] for x in part], color=colour, lw=1, alpha=0.6)
        ax.plot(epochs, [x["val_loss"] for x in part], color=colour, lw=2, label=f"round {r}")
        offset += len(part)
    ax.set_xlabel("epoch (rounds in a row)")
    ax.set_ylabel("M loss per step (NLL/dim + reward MSE + end BCE)")
    ax.set_title("M (MDN-RNN): training (thin) and validation (thick) loss")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def plot_cmaes(rows, out: Path, heuristic: list[float] | None = None) -> None:
    """``heuristic``: per generation, the heuristic's mean return on that generation's
    scenarios (real-env runs)."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    x = np.arange(len(rows))
    where = rows[0]["where"]
    ax.plot(x, [r["mean_return"] for r in rows], color="C0", lw=1, label=f"{where}: mean candidate")
    ax.plot(
        x,
        [r["best_return"] for r in rows],
        color="C0",
        lw=1,
        ls=":",
        label=f"{where}: best candidate",
    )
    if heuristic is not None:
        ax.plot(
            x, heuristic, "k--", marker=".", lw=1, label="heuristic (each generation's scenarios)"
        )
    real = [(i, r) for i, r in enumerate(rows) if r.get("real_mean_return") not in (None, "")]
    if real:
        xi = [i for i, _ in real]
        ax.plot(
            xi,
            [r["real_mean_return"] for _, r in real],
            "o-",
            color="C3",
            label="real: mean candidate",
        )
        ax.plot(
            xi,
            [r["real_best_return"] for _, r in real],
            "^--",
            color="C3",
            label="real: best candidate",
        )
        ax.axhline(
            real[0][1]["heuristic_return"],
            color="k",
            ls="--",
            lw=1,
            label="heuristic (real, same scenarios)",
        )
    for g, r in enumerate(rows):
        if g and r["round"] != rows[g - 1]["round"]:
            ax.axvline(g - 0.5, color="grey", lw=0.5)
    ax.set_xlabel("CMA-ES generation (rounds in a row, grey lines between)")
    ax.set_ylabel("per-episode return")
    ax.set_title("C: CMA-ES progress (real returns are per-episode, not fitness)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def plot_dream_vs_real(rows, cmaes_rows, out: Path) -> None:
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for r in sorted({int(x["round"]) for x in rows}):
        last_g = max(int(x["generation"]) for x in rows if int(x["round"]) == r)
        part = [x for x in rows if int(x["round"]) == r and int(x["generation"]) == last_g]
        rho = next(
            c["spearman"]
            for c in cmaes_rows
            if int(c["round"]) == r and int(c["generation"]) == last_g
        )
        ax.scatter(
            [p["dream_return"] for p in part],
            [p["real_return"] for p in part],
            color=f"C{r}",
            label=f"round {r}, gen {last_g}: Spearman {rho:.2f}",
        )
    ax.set_xlabel("dream return (mean over rollouts)")
    ax.set_ylabel("real return (mean over scenarios)")
    ax.set_title("Candidates of the last generation: dream vs real")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def heuristic_per_generation(run_dir: Path, rows, workers: int) -> list[float]:
    """The heuristic's mean return on each generation's real scenarios (C = 0 is the
    heuristic's goal only for boxed runs; this is the plain heuristic either way)."""
    from fa_marl.algos.world_model.config import WorldModelConfig
    from fa_marl.algos.world_model.data import Job, run_jobs
    from fa_marl.algos.world_model.train import fitness_seeds

    cfg = WorldModelConfig.from_run(run_dir)
    seeds = [fitness_seeds(cfg, int(r["round"]), int(r["generation"])) for r in rows]
    jobs = [Job(s, "noisy-heuristic", 0.0) for gen in seeds for s in gen]
    results = run_jobs(cfg.env_config(), jobs, workers=workers)
    returns = np.array([r["rewards"].sum() for r in results]).reshape(len(rows), -1)
    return returns.mean(1).tolist()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--workers", type=int, default=2, help="for the heuristic's episodes")
    args = parser.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plot_m_loss(read(args.run_dir / "mdn_epochs.csv"), args.out_dir / "m_loss.png")
    cmaes_rows = read(args.run_dir / "cmaes.csv")
    heuristic = None
    if cmaes_rows[0]["where"] == "real":
        heuristic = heuristic_per_generation(args.run_dir, cmaes_rows, args.workers)
    plot_cmaes(cmaes_rows, args.out_dir / "cmaes.png", heuristic)
    written = ["m_loss.png", "cmaes.png"]
    if (args.run_dir / "candidates.csv").exists():  # dream-trained runs only
        plot_dream_vs_real(
            read(args.run_dir / "candidates.csv"), cmaes_rows, args.out_dir / "dream_vs_real.png"
        )
        written.append("dream_vs_real.png")
    print(f"wrote {', '.join(written)} in {args.out_dir}")


if __name__ == "__main__":
    main()
