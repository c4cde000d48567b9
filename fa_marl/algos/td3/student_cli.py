"""``fa-marl train robust-student``: DAgger-distil a privileged TD3 actor into a robot-view
student (``fa_marl.algos.td3.student``), in a resumable run folder.

Exit status: 0 done, 1 a failed run (an unreadable teacher or round file, a run folder
holding another config, a NaN loss), 2 bad arguments.
"""

from __future__ import annotations

import sys

from fa_marl.cli_args import command_line, layer_sizes, positive_int

#: command-line options -> StudentConfig fields (None: keep the default)
OPTIONS = {
    "teacher": "teacher",
    "rounds": "rounds",
    "seed": "seed",
    "history": "history",
    "hidden": "hidden_sizes",
    "workers": "workers",
    "suite_seed": "suite_seed",
    "suite": "suite",
}


def cmd_train_student(args) -> int:
    from fa_marl.algos.td3.student import StudentConfig, train_student
    from fa_marl.common.manifest import CheckpointError, ManifestError
    from fa_marl.config import ConfigError
    from fa_marl.training import RunFolderError

    changes = {f: getattr(args, o) for o, f in OPTIONS.items() if getattr(args, o) is not None}
    if args.people:
        changes["people"] = tuple(p.strip() for p in args.people.split(",") if p.strip())
    try:
        cfg = StudentConfig(**changes)
    except ConfigError as err:
        print(f"fa-marl train robust-student: error: {err}", file=sys.stderr)
        return 2
    print(f"$ {command_line()}", flush=True)
    try:
        result = train_student(
            cfg, args.out, restart=args.restart, progress=False if args.no_progress else None
        )
    except (CheckpointError, ManifestError, RunFolderError, FloatingPointError) as err:
        print(f"fa-marl train robust-student: error: {err}", file=sys.stderr)
        return 1
    print(f"students of every round in {result['run_dir']}/checkpoints (step_NNNNNNNNN.pt)")
    return 0


def add_train_student(learners) -> None:
    """Add ``robust-student`` to the ``train`` group's learners."""
    p = learners.add_parser(
        "robust-student",
        help="distil a privileged TD3 actor into a robot-view student (DAgger)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--teacher",
        default=None,
        help="the teacher: a TD3 actor trained with --actor-sees-person (goal mode; default "
        "the shipped fa_marl/checkpoints/td3_privileged_v1.pt, td3-robust's teacher)",
    )
    p.add_argument("--rounds", type=positive_int, default=None, help="DAgger rounds (default 10)")
    p.add_argument("--seed", type=int, default=None, help="seed (default 0)")
    p.add_argument(
        "--history",
        type=positive_int,
        default=None,
        help="decisions the student sees, oldest first (default 6: 3 s)",
    )
    p.add_argument(
        "--hidden", type=layer_sizes, default=None, help="hidden sizes (default 256,256)"
    )
    p.add_argument(
        "--people",
        default=None,
        help="comma-separated person policies walking each round (default scripted,adversary)",
    )
    p.add_argument(
        "--suite-seed",
        type=int,
        default=None,
        help="round r of seed s runs v1 re-drawn with SUITE_SEED + 100 s + r (default 5000)",
    )
    p.add_argument("--suite", default=None, help="the suite re-drawn for every round (default v1)")
    p.add_argument(
        "--workers", type=positive_int, default=None, help="episode processes (default 2)"
    )
    p.add_argument("--out", required=True, help="run folder (created; resumed if it exists)")
    p.add_argument("--restart", action="store_true", help="start over in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_train_student)
