"""Score the actors a TD3 run kept (``--keep-evaluated``) on tuning suites, to choose the one
to ship by front zone and obstacle contacts rather than by the mean return alone.

    python experiments/td3/choose.py RUN_DIR [RUN_DIR ...] --suite v1@seed8000 \
        [--suite v1@seed9000] [--person scripted --person adversary] [--min-frames 10000] \
        [--workers 2] [--out FILE.json]

Every ``checkpoints/step_NNNNNNNNN.pt`` of each run (from ``--min-frames`` on; the
untrained start is skipped by default) is evaluated on every ``--suite`` (re-drawn suites
only: v1 itself is refused, it is the final score). Prints one row per checkpoint: front
zone, return and the collision / lost rates over all the suites' episodes together, and
writes them to ``--out`` (JSON) if given. With ``--person`` (repeatable; default the
scripted person alone) every suite is walked by each person in turn: the row's figures are
over all those episodes, and ``by_person`` keeps each person's front zone and return.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fa_marl.algos.td3.policy import policy_for_mode
from fa_marl.common.files import atomic_write_json
from fa_marl.common.manifest import read_manifest
from fa_marl.config import ConfigError
from fa_marl.evaluation.metrics import aggregate
from fa_marl.evaluation.runner import evaluate
from fa_marl.evaluation.suite import check_training_suite, get_suite

KEYS = (
    "front_zone_frac",
    "return_mean",
    "obstacle_collision_rate",
    "person_collision_rate",
    "lost_rate",
)


def kept_checkpoints(run_dir: Path, min_frames: int) -> list[Path]:
    """The run's kept actors from ``min_frames`` on, in training order."""
    paths = sorted((run_dir / "checkpoints").glob("step_*.pt"))
    if not paths:
        raise SystemExit(f"{run_dir}: no checkpoints/step_*.pt (train with --keep-evaluated)")
    kept = [p for p in paths if int(p.stem.split("_")[1]) >= min_frames]
    if not kept:
        raise SystemExit(f"{run_dir}: no kept actor at {min_frames} frames or later")
    return kept


def score(path: Path, suites: list[str], people: list[str], workers: int) -> dict:
    """``KEYS`` over the episodes of all ``suites`` and ``people`` for the actor at ``path``,
    and each person's front zone and return (``by_person``)."""
    mode = read_manifest(path.with_suffix(".json"))["train_config"]["mode"]
    metrics, by_person = [], {}
    for person in people:
        walked = []
        for suite in suites:
            results = evaluate(
                policy_for_mode(mode),
                get_suite(suite),
                workers=workers,
                progress=False,
                policy_kwargs={"checkpoint": str(path)},
                person=person,
            )
            walked += [r.metrics for r in results]
        summary = aggregate(walked)
        by_person[person] = {k: summary[k] for k in ("front_zone_frac", "return_mean")}
        metrics += walked
    summary = aggregate(metrics)
    return {
        "checkpoint": str(path),
        "episodes": len(metrics),
        **{k: summary[k] for k in KEYS},
        "by_person": by_person,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--suite", action="append", required=True, dest="suites")
    parser.add_argument("--person", action="append", dest="people", metavar="PERSON")
    parser.add_argument("--min-frames", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    for suite in args.suites:
        try:
            check_training_suite(suite)  # never v1 itself
        except ConfigError as err:
            parser.error(f"--suite {suite}: {err}")
    people = args.people or ["scripted"]
    rows = []
    zones = [f"zone:{p}"[:14] for p in people] if len(people) > 1 else []
    print(f"{'checkpoint':60s} {'n':>4s} " + " ".join(f"{k[:14]:>14s}" for k in [*KEYS, *zones]))
    for run_dir in args.run_dirs:
        for path in kept_checkpoints(run_dir, args.min_frames):
            row = score(path, args.suites, people, args.workers)
            rows.append(row)
            figures = [row[k] for k in KEYS]
            if len(people) > 1:
                figures += [row["by_person"][p]["front_zone_frac"] for p in people]
            print(
                f"{str(path)[-60:]:60s} {row['episodes']:4d} "
                + " ".join(f"{x:14.3f}" for x in figures),
                flush=True,
            )
            if args.out:
                atomic_write_json(args.out, {"suites": args.suites, "people": people, "rows": rows})
    if args.out:
        print(f"written {args.out}")


if __name__ == "__main__":
    main()
