"""Real env steps each learner needed to first reach a smoke-suite return: the World Model's
step target compares its steps with TD3's.

    python experiments/world_model/steps_to_return.py RETURN CURVE [CURVE ...] [--plot OUT]

A CURVE is one of
- a TD3 run's ``eval.csv`` (columns ``frames``, ``return``: the deterministic actor on smoke
  every ``eval_interval`` steps);
- a World Model run's ``evaluations.csv`` (columns ``env_steps``, ``return``: C's mean on
  smoke, with ``--eval-every``, inside the search; ``env_steps`` counts V's and M's data and
  C's fitness episodes);
- a curves JSON written by ``experiments/td3/plot_curves.py`` (its ``return`` mean, min and
  max over seeds, and each seed's curve where it has ``per_run``, on ``frames``).

For each curve prints the first steps at which the return is at least RETURN. A JSON's
``max`` curve first reaches RETURN where its best seed does (at the JSON's evaluation points).
``--plot`` draws the World Model curves over TD3's mean and min-max band, with RETURN and the
heuristic's smoke return as lines.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

Curve = list[tuple[float, float]]  # (real env steps, smoke return)


def read_csv_curve(path: Path) -> Curve:
    """A TD3 ``eval.csv`` or a World Model ``evaluations.csv`` as (steps, return) points."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no rows")
    steps_key = next((k for k in ("frames", "env_steps") if k in rows[0]), None)
    if steps_key is None or "return" not in rows[0]:
        raise SystemExit(f"{path}: needs columns frames or env_steps, and return")
    return [(float(r[steps_key]), float(r["return"])) for r in rows]


def read_json_curves(path: Path) -> dict[str, Curve]:
    """A plot_curves JSON's return curves: mean, min, max and per seed where stored."""
    data = json.loads(path.read_text())
    frames, returns = data["frames"], data["return"]
    curves = {k: list(zip(frames, returns[k], strict=True)) for k in ("mean", "min", "max")}
    for run, values in zip(data["runs"], returns.get("per_run", []), strict=False):
        curves[run] = list(zip(frames, values, strict=True))
    return curves


def run_label(path: str) -> str:
    """A World Model curve's legend: its run folder, or the copied file's run prefix."""
    path = Path(path)
    run = path.parent.name if path.stem == "evaluations" else path.stem.removesuffix("_evaluations")
    return f"World Model {run}"


def first_reaching(points: Curve, target: float) -> int | None:
    """The first steps whose return is at least ``target``; None if it never is."""
    return next((int(steps) for steps, value in points if value >= target), None)


def plot(out: Path, target: float, csv_curves: dict[str, Curve], json_paths: list[Path]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for path in json_paths:
        data = json.loads(path.read_text())
        ret = data["return"]
        label = f"TD3 ({len(data['runs'])} seeds)"
        ax.plot(data["frames"], ret["mean"], color="tab:blue", lw=2, label=f"{label}: mean")
        ax.fill_between(
            data["frames"], ret["min"], ret["max"], color="tab:blue", alpha=0.15, label="min-max"
        )
        ax.axhline(data["heuristic"]["return"], color="tab:orange", ls="--", label="heuristic")
    colours = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
    for (name, points), colour in zip(csv_curves.items(), colours * len(csv_curves)):
        ax.plot(*zip(*points, strict=True), marker="o", ms=3, color=colour, label=run_label(name))
    ax.axhline(target, color="grey", ls=":", label=f"target {target:g}")
    ax.set_xlabel("real environment steps")
    ax.set_ylabel("episode return (smoke, mean of 10)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("target", type=float, help="smoke return to reach")
    parser.add_argument("curves", type=Path, nargs="+", help="eval.csv, evaluations.csv, JSON")
    parser.add_argument("--plot", type=Path, help="write a figure of the curves here")
    args = parser.parse_args()

    def report(label: str, points: Curve) -> None:
        print(f"{label}: first return >= {args.target:g} at {first_reaching(points, args.target)}")

    csv_curves: dict[str, Curve] = {}
    json_paths = [p for p in args.curves if p.suffix == ".json"]
    for path in args.curves:
        if path.suffix == ".json":
            for name, points in read_json_curves(path).items():
                report(f"{path} ({name})", points)
        else:
            csv_curves[str(path)] = read_csv_curve(path)
            report(str(path), csv_curves[str(path)])
    if args.plot:
        plot(args.plot, args.target, csv_curves, json_paths)


if __name__ == "__main__":
    main()
