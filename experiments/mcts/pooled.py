"""Pool a candidate's paired per-episode differences from another over several tuning suites.

``tune.py`` pairs two candidates on one suite; a choice made on several suites needs the
differences of all their episodes together. Every file given is a ``tune.py`` JSON lines
file; on each suite (the part of a row's key after `` @``) that holds rows of both
``--candidate`` and ``--against`` (scripted person only), the episodes' front-zone
fractions are paired, and one markdown row per suite and one for all of them pooled is
printed (mean and 95% Student-t interval over the episodes).

    python experiments/mcts/pooled.py --candidate "mcts robot_model=mlp n_simulations=512" \\
        --against "mcts robot_model=mlp" \\
        experiments/mcts/results/tune_s1000_every3_robot_mlp.jsonl \\
        experiments/mcts/results/tune_s3000_every2.jsonl

With ``--by route`` (or ``density``, ``placement``) it also prints the pooled differences
per group of episodes, each episode's group read from its suite (the row key's
``v1@seedS/everyN`` rebuilt as ``get_suite("v1").reseeded(S).every(N)``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fa_marl.evaluation.metrics import mean_ci95
from fa_marl.evaluation.suite import Suite, get_suite

GROUPS = {"route": "route_type", "density": "density", "placement": "start_placement"}


def paired_by_suite(paths: list[Path], candidate: str, against: str) -> dict[str, np.ndarray]:
    """``{suite: candidate's front zone - against's, per episode}`` for every suite of the
    files that holds both rows. Errors: a suite whose two rows have different episode counts
    (not run on the same episodes), two strides of one re-drawn suite (they share episodes)."""
    rows: dict[tuple[str, str], list[float]] = {}
    for path in paths:
        for line in path.open():
            row = json.loads(line)
            name, _, suite = row["candidate"].rpartition(" @")
            rows[name, suite] = row["front_zone_by_episode"]
    paired = {}
    for (name, suite), values in rows.items():
        if name != candidate or (against, suite) not in rows:
            continue
        reference = rows[against, suite]
        if len(values) != len(reference):
            raise ValueError(
                f"{suite}: {candidate!r} has {len(values)} episodes, {against!r} {len(reference)}"
            )
        paired[suite] = np.asarray(values, float) - np.asarray(reference, float)
    bases: dict[str, str] = {}
    for suite in paired:
        base = suite.split("/")[0]  # v1@seed3000/every2 and v1@seed3000/every5 share episodes
        if base in bases:
            raise ValueError(f"{bases[base]} and {suite} share episodes: pool only one of them")
        bases[base] = suite
    return paired


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--candidate", required=True)
    parser.add_argument("--against", required=True)
    parser.add_argument(
        "--by", choices=sorted(GROUPS), default=None, help="also pool per group of episodes"
    )
    args = parser.parse_args()
    try:
        paired = paired_by_suite(args.files, args.candidate, args.against)
    except ValueError as err:
        parser.error(str(err))
    if not paired:
        parser.error(f"no suite in the files holds both {args.candidate!r} and {args.against!r}")
    print(f"| suite | n | {args.candidate} - {args.against} | 95% CI |")
    print("|---|---:|---:|---|")
    for suite, diff in [*paired.items(), ("pooled", np.concatenate(list(paired.values())))]:
        print_row(suite, diff)
    if args.by is not None:
        try:
            groups = by_group(paired, args.by)
        except ValueError as err:
            parser.error(str(err))
        print(f"\n| {args.by} | n | {args.candidate} - {args.against} | 95% CI |")
        print("|---|---:|---:|---|")
        for group, diff in groups.items():
            print_row(group, diff)


def print_row(label: str, diff: np.ndarray) -> None:
    """One markdown row: the label, the episode count, the mean difference and its 95% CI."""
    mean, half = mean_ci95(diff)
    print(f"| {label} | {diff.size} | {mean:+.3f} | [{mean - half:+.3f}, {mean + half:+.3f}] |")


def suite_of(key: str) -> Suite:
    """The suite a ``tune.py`` row key names: ``NAME@seedS/everyN`` (a ``ValueError`` for
    any other form or an unknown suite; ``get_suite`` reads ``NAME@seedS``)."""
    head, sep, stride = key.partition("/every")
    if "@seed" not in head or not (sep and stride.isdigit()):
        raise ValueError(f"{key!r} is not a suite key of the form NAME@seedS/everyN")
    try:
        suite = get_suite(head)
    except KeyError as err:
        raise ValueError(err.args[0]) from None
    return suite.every(int(stride))


def by_group(paired: dict[str, np.ndarray], by: str) -> dict[str, np.ndarray]:
    """``{group: the differences of its episodes over every suite}``, groups sorted, for
    ``by`` one of ``GROUPS``. Error: a suite whose row length is not its episode count."""
    groups: dict[str, list[float]] = {}
    for key, diff in paired.items():
        episodes = suite_of(key).episodes
        if len(episodes) != diff.size:
            raise ValueError(f"{key} has {len(episodes)} episodes, its rows {diff.size}")
        for spec, value in zip(episodes, diff, strict=True):
            groups.setdefault(getattr(spec, GROUPS[by]), []).append(float(value))
    return {group: np.asarray(groups[group]) for group in sorted(groups)}


if __name__ == "__main__":
    main()
