"""Tune MCTS on a suite re-drawn with another seed (never on v1's own seeds).

Each candidate is a policy name plus ``--policy-arg``-style settings; every candidate runs on
the same episodes (every ``--stride``-th of v1 re-drawn with ``--seed``) and one markdown row
per candidate is printed and appended to ``--out`` (a JSON lines file), so a long sweep can be
read while it runs and resumed (candidates already in ``--out`` are not run again; their
stored rows are printed). Each row also holds the per-episode front-zone fractions, and the
printed table gives every candidate's paired per-episode difference from the first candidate
run on the same suite, or from ``--against CANDIDATE`` (mean and 95% CI; stored, or one of
the candidates, which then runs first), far tighter than the difference of two means.

    python experiments/mcts/tune.py --seed 1000 --stride 3 \\
        --candidate heuristic --candidate mcts --candidate 'mcts gamma=0.9'
    python experiments/mcts/tune.py --seed 500 --stride 5 --person adversary \\
        --candidate heuristic --candidate mcts-oracle
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fa_marl.cli import _pairs
from fa_marl.evaluation.metrics import mean_ci95
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import get_suite
from fa_marl.evaluation.summary import summarize


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--stride", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--candidate", action="append", required=True)
    parser.add_argument("--out", default="runs/mcts-tune/results.jsonl")
    parser.add_argument(
        "--person",
        default="scripted",
        help="the person policy walking human_0 in every episode (default: scripted); rows "
        "against another person are stored under their own key",
    )
    parser.add_argument(
        "--against",
        default=None,
        help="the candidate (as given to --candidate) the paired differences are taken "
        "against (default: the first one run on this suite)",
    )
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("--seed 0 is v1 itself: tune on another seed")
    full = get_suite("v1").reseeded(args.seed)
    suite = full.every(args.stride)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = [json.loads(line) for line in out.open()] if out.exists() else []
    where = f" @{suite.name}" if args.person == "scripted" else f" vs {args.person} @{suite.name}"
    rows = [
        row
        for row in rows
        if row["candidate"].endswith(f" @{suite.name}") and person_of(row) == args.person
    ]
    done = {row["candidate"]: row for row in rows}
    reference = rows[0].get("front_zone_by_episode") if rows else None
    if args.against is not None:
        against = done.get(f"{args.against}{where}")
        if against is not None:
            reference = against["front_zone_by_episode"]
        elif args.against in args.candidate:  # not run yet: run it first, then pair with it
            reference = None
            args.candidate = [args.against, *(c for c in args.candidate if c != args.against)]
        else:
            parser.error(
                f"--against {args.against!r}: no such candidate in {out} on this suite, "
                "nor among --candidate"
            )
    vs = "first" if args.against is None else args.against
    print(f"| candidate | n | front zone | paired diff. vs {vs} | zigzag | return | person coll "
          "| obstacle coll |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for candidate in args.candidate:
        key = f"{candidate}{where}"
        if key in done:
            print_row(candidate, done[key], reference)
            continue
        name, *pairs = candidate.split()
        setup = Setup(name, _pairs(pairs, "candidate"), person=args.person)
        results = evaluate(setup, suite, args.workers, False)
        summary = summarize(results, name, suite)
        o, z = summary["overall"], summary["by_route"]["zigzag"]
        row = {
            "candidate": key,
            "episodes": len(results),
            "front_zone_frac": o["front_zone_frac"],
            "zigzag_front_zone_frac": z["front_zone_frac"],
            "return_mean": o["return_mean"],
            "person_collision_rate": o["person_collision_rate"],
            "obstacle_collision_rate": o["obstacle_collision_rate"],
            "front_zone_by_route": {
                k: v["front_zone_frac"] for k, v in summary["by_route"].items()
            },
            "front_zone_by_placement": {
                k: v["front_zone_frac"] for k, v in summary["by_placement"].items()
            },
            "front_zone_by_density": {
                k: v["front_zone_frac"] for k, v in summary["by_density"].items()
            },
            "front_zone_by_episode": [r.metrics["front_zone_frac"] for r in results],
        }
        if reference is None:
            reference = row["front_zone_by_episode"]
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print_row(candidate, row, reference)


def person_of(row: dict) -> str:
    """The person policy of a stored row: its key is ``CANDIDATE vs PERSON @SUITE``, or
    ``CANDIDATE @SUITE`` for the scripted person."""
    head = row["candidate"].rsplit(" @", 1)[0]
    return head.rsplit(" vs ", 1)[1] if " vs " in head else "scripted"


def print_row(candidate: str, row: dict, reference: list[float]) -> None:
    """One markdown row: the candidate's figures and its paired difference from reference
    (n/a for rows stored before the per-episode figures were)."""
    paired = "n/a"
    if row.get("front_zone_by_episode") is not None and reference is not None:
        diff = [a - b for a, b in zip(row["front_zone_by_episode"], reference, strict=True)]
        mean, half = mean_ci95(diff)
        paired = f"{mean:+.3f} [{mean - half:+.3f}, {mean + half:+.3f}]"
    print(
        f"| {candidate} | {row['episodes']} | {row['front_zone_frac']:.3f} | {paired} | "
        f"{row['zigzag_front_zone_frac']:.3f} | {row['return_mean']:.1f} | "
        f"{row['person_collision_rate']:.3f} | {row['obstacle_collision_rate']:.3f} |",
        flush=True,
    )


if __name__ == "__main__":
    main()
