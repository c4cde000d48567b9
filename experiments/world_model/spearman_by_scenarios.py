"""The trainer's dream/real Spearman of each measured generation, over the first N of its
real scenarios and over all of them, beside the real returns' own ceiling for each.

    python experiments/world_model/spearman_by_scenarios.py RUN_DIR [--first 24]
        [--reference OTHER_RUN_DIR] [--out TABLE.md]

Reads ``RUN_DIR/candidates.csv`` (each candidate's dream return) and
``RUN_DIR/candidate_episodes.csv`` (its real return per scenario, written since 2026-12-25).
``--reference``: a run whose real runs used the first N scenarios (the correlation
scenarios of N are a prefix of those of more); its candidates' real means must equal these
over the first N if the two runs made the same candidates (printed as the largest
difference).
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from fa_marl.algos.world_model.cmaes import real_ceiling, spearman


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def generations(run: Path) -> dict[tuple[int, int], dict]:
    """Per (round, generation): the candidates' dream returns and real returns
    [candidates, scenarios] in scenario order."""
    out: dict[tuple[int, int], dict] = {}
    dream = defaultdict(dict)
    for row in read_rows(run / "candidates.csv"):
        dream[(int(row["round"]), int(row["generation"]))][int(row["candidate"])] = float(
            row["dream_return"]
        )
    real = defaultdict(lambda: defaultdict(list))
    for row in read_rows(run / "candidate_episodes.csv"):
        key = (int(row["round"]), int(row["generation"]))
        real[key][int(row["candidate"])].append(float(row["real_return"]))
    for key, by_candidate in dream.items():
        order = sorted(by_candidate)
        counts = {len(real[key][i]) for i in order}
        if counts != {max(counts)} or not max(counts):
            # a generation measured before the per-scenario table existed (a resumed run)
            print(
                f"round {key[0]} generation {key[1]}: no per-scenario rows for every "
                "candidate, left out",
                file=sys.stderr,
            )
            continue
        out[key] = {
            "dream": np.array([by_candidate[i] for i in order]),
            "real": np.array([real[key][i] for i in order]),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--first", type=int, default=24, help="the smaller scenario count")
    parser.add_argument("--reference", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    reference = None
    if args.reference is not None:
        reference = defaultdict(dict)
        for row in read_rows(args.reference / "candidates.csv"):
            key = (int(row["round"]), int(row["generation"]))
            reference[key][int(row["candidate"])] = float(row["real_return"])
    n = args.first
    lines = [
        f"| round | generation | Spearman, first {n} | ceiling, first {n} | Spearman, all | "
        "ceiling, all | scenarios |"
        + (" reference's real means, largest gap |" if reference else ""),
        "|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if reference else ""),
    ]
    for (r, g), data in sorted(generations(args.run_dir).items()):
        real = data["real"]
        few = real[:, :n]
        lines.append(
            f"| {r} | {g} | {spearman(data['dream'], few.mean(1)):+.2f} | "
            f"{real_ceiling(few):.2f} | {spearman(data['dream'], real.mean(1)):+.2f} | "
            f"{real_ceiling(real):.2f} | {real.shape[1]} |"
        )
        if reference is not None and (r, g) in reference:
            theirs = np.array([reference[(r, g)][i] for i in sorted(reference[(r, g)])])
            gap = float(np.abs(theirs - few.mean(1)).max())
            lines[-1] += f" {gap:.2e} |"
        elif reference is not None:
            lines[-1] += " - |"
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
