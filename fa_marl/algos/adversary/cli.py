"""``fa-marl train adversary``: train (or resume) the adversarial person against a fixed
robot (the heuristic by default; ``--robot td3-robust`` for a later round) in a run folder.

Exit status: 0 done (or stopped after ``--max-segments``: run again to resume), 1 a failed
run (a NaN loss, a run folder holding another config), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time

from fa_marl.cli_args import command_line, layer_sizes

#: command-line options -> AdversaryConfig fields (None: keep the default)
OPTIONS = {
    "frames": "frames",
    "seed": "seed",
    "num_envs": "num_envs",
    "frames_per_batch": "frames_per_batch",
    "minibatch_size": "minibatch_size",
    "eval_interval": "eval_interval",
    "hidden": "hidden_sizes",
    "face": "face",
    "robot": "robot",
    "robot_checkpoint": "robot_checkpoint",
}


def reward_weight(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` -> (name, float), for ``--reward``."""
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE (an AdversaryReward weight), got {text!r}"
        ) from None


def cmd_train_adversary(args) -> int:
    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.train import train
    from fa_marl.common.manifest import CheckpointError, ManifestError
    from fa_marl.config import ConfigError
    from fa_marl.training import NonFiniteLossError, RunFolderError

    changes = {field: getattr(args, opt) for opt, field in OPTIONS.items()}
    changes = {k: v for k, v in changes.items() if v is not None}
    if args.critic is not None:
        changes["centralised_critic"] = args.critic == "centralised"
    if args.reward:
        changes["reward"] = {**AdversaryConfig().reward, **dict(args.reward)}
    try:
        cfg = AdversaryConfig(**changes)
    except ConfigError as err:
        print(f"fa-marl train adversary: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        state = train(
            cfg,
            args.out,
            command=command_line(("train", "adversary")),
            progress=False if args.no_progress else None,
            restart=args.restart,
            max_segments=args.max_segments,
        )
    except ConfigError as err:  # e.g. a --robot that cannot act for N envs
        print(f"fa-marl train adversary: error: {err}", file=sys.stderr)
        return 2
    except (NonFiniteLossError, RunFolderError, CheckpointError, ManifestError) as err:
        print(f"fa-marl train adversary: error: {err}", file=sys.stderr)
        return 1
    print(
        f"{state['frames']} of {cfg.frames} frames, {state['updates']} updates "
        f"({state['wall_time_s']:.0f} s in total, {time.perf_counter() - start:.0f} s this "
        f"call); best on {cfg.eval_suite}: {args.out}/checkpoints/best.pt (evaluate it with "
        f"--person adversary --person-arg checkpoint={args.out}/checkpoints/best.pt)"
    )
    return 0


def add_train_adversary(learners) -> argparse.ArgumentParser:
    from fa_marl.algos.adversary.config import FACES, AdversaryConfig

    d = AdversaryConfig()
    p = learners.add_parser(
        "adversary",
        help="train the adversarial person (PPO, TorchRL) against a fixed robot, resumable",
        description="Train human_0 with PPO (TorchRL's ClipPPOLoss, GAE, Collector) on N "
        "batched envs against a fixed robot (--robot, the heuristic by default), rewarded for "
        "shaking the robot off while walking its route plausibly "
        "(fa_marl.algos.adversary.reward). Every --eval-interval frames the deterministic "
        "person walks the smoke suite against that robot (eval.csv) and the run folder gets "
        "a checkpoint; the same command resumes (a larger --frames extends a finished run).",
    )
    p.add_argument("--out", required=True, help="run folder (created; resumed if it exists)")
    p.add_argument("--frames", type=int, default=None, help=f"frames (default {d.frames})")
    p.add_argument("--seed", type=int, default=None, help=f"seed (default {d.seed})")
    p.add_argument(
        "--num-envs", type=int, default=None, help=f"batched envs (default {d.num_envs})"
    )
    p.add_argument(
        "--frames-per-batch",
        type=int,
        default=None,
        help=f"frames per PPO iteration (default {d.frames_per_batch})",
    )
    p.add_argument(
        "--minibatch-size",
        type=int,
        default=None,
        help=f"samples per gradient step (default {d.minibatch_size})",
    )
    p.add_argument(
        "--eval-interval",
        type=int,
        default=None,
        help=f"frames between evaluations and checkpoints (default {d.eval_interval})",
    )
    p.add_argument(
        "--hidden",
        type=layer_sizes,
        default=None,
        help=f"hidden layer sizes, e.g. 64,64 (default {','.join(map(str, d.hidden_sizes))})",
    )
    p.add_argument(
        "--face",
        choices=FACES,
        default=None,
        help="single: human_0 alone, the robot inside the env; multi: TorchRL's multi-agent "
        "layout (groups robot and human) on the batched env; pettingzoo: the same on "
        f"TorchRL's PettingZooWrapper (default {d.face})",
    )
    p.add_argument(
        "--critic",
        choices=("centralised", "local"),
        default=None,
        help="multi-agent faces: MAPPO's centralised critic (both groups' observations) or "
        "IPPO's local one (default centralised)",
    )
    p.add_argument(
        "--robot",
        default=None,
        help=f"the fixed robot policy: heuristic, td3 or td3-robust (default {d.robot})",
    )
    p.add_argument(
        "--robot-checkpoint",
        default=None,
        metavar="PATH",
        help="the robot's checkpoint (default: its shipped one)",
    )
    p.add_argument(
        "--reward",
        type=reward_weight,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an AdversaryReward weight, e.g. progress_weight=1.0 (repeatable; defaults: "
        + ", ".join(f"{k}={v:g}" for k, v in d.reward.items())
        + ")",
    )
    p.add_argument(
        "--max-segments",
        type=int,
        default=None,
        help="stop after this many evaluation intervals in this call (resume later)",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="start over in OUT even if it holds a run with another config",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_adversary)
    return p


def register(subparsers) -> None:
    """Add ``train adversary`` to the ``fa-marl`` parser (sharing TD3's ``train`` group)."""
    from fa_marl.algos.td3.cli import register as register_train_group

    register_train_group(subparsers)
    learners = subparsers.choices["train"].learners
    if "adversary" not in learners.choices:
        add_train_adversary(learners)
