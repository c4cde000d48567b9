"""``fa-marl train td3``: train (or resume) TD3 in a run folder.

``register(subparsers)`` adds a ``train`` command group (shared: a learner that registers
later adds its own ``train NAME`` to the same group) with ``td3`` in it. Exit status: 0 done,
1 a failed run (a NaN loss, a run folder holding another config), 2 bad arguments.
``python -m fa_marl.algos.td3.cli --mode goal ...`` runs it alone.
"""

from __future__ import annotations

import argparse
import sys
import time

from fa_marl.algos.td3.student_cli import add_train_student
from fa_marl.cli_args import command_line, goal_box, layer_sizes


def cmd_train_td3(args) -> int:
    from fa_marl.algos.td3.train import train
    from fa_marl.common.manifest import CheckpointError, ManifestError
    from fa_marl.common.ray_backend import BackendError
    from fa_marl.config import ConfigError, parse_override
    from fa_marl.training import NonFiniteLossError, RunFolderError

    changes = {
        "mode": args.mode,
        "frames": args.frames,
        "seed": args.seed,
        "eval_interval": args.eval_interval,
        "eval_suite": args.eval_suite,
        "collector_process": args.collector_process,
        "matmul_dtype": args.matmul_dtype,
        "init_random_frames": args.init_random_frames,
        "hidden_sizes": args.hidden,
        "batch_size": args.batch_size,
        "num_envs": args.num_envs,
        "adversary_envs": args.adversary_envs,
        "adversary_fraction": args.adversary_fraction,
        "adversary_checkpoint": args.adversary_checkpoint,
        "init_actor": args.init_actor,
        "init_agent": args.init_agent,
        "actor_lr": args.actor_lr,
        "actor_warmup_frames": args.actor_warmup_frames,
        "policy_noise": args.policy_noise,
        "noise_clip": args.noise_clip,
        "exploration_std": args.exploration_std,
        "action_repeat": args.action_repeat,
        "goal_box": args.goal_box,
        "termination_reward": args.termination_reward,
        "obstacle_collision_reward": args.obstacle_collision_reward,
        "obstacle_proximity_cost": args.obstacle_proximity_cost,
        "obstacle_proximity_margin": args.obstacle_proximity_margin,
        "keep_evaluated": args.keep_evaluated or None,
        "critic_sees_person": args.critic_sees_person or args.actor_sees_person or None,
        "actor_sees_person": args.actor_sees_person or None,
        "ray_collectors": args.ray_collectors,
    }
    if args.learner == "td3" and (args.mode or args.base_config.mode) == "goal":
        for key, value in GOAL_RECIPE.items():  # what the user did not set
            changes[key] = value if changes[key] is None else changes[key]
    if args.adversary_fraction and args.adversary_envs is None:
        changes["adversary_envs"] = 0  # one env: the fraction, not robust-robot's 8 envs
    try:
        if args.env:
            env = dict(parse_override(pair) for pair in args.env)
            if "robot_action" in env:
                raise ConfigError("--env robot_action: the action mode is --mode's")
            base = args.base_config
            changes["train_overrides"] = {**base.train_overrides, **env}
            kept = {k: v for k, v in env.items() if not k.startswith("scenario.")}
            changes["eval_overrides"] = {**base.eval_overrides, **kept}
        cfg = args.base_config.replace(**{k: v for k, v in changes.items() if v is not None})
    except ConfigError as err:
        print(f"fa-marl train {args.learner}: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        state = train(
            cfg,
            args.out,
            command=command_line(("train", args.learner)),
            progress=False if args.no_progress else None,
            restart=args.restart,
            max_segments=args.max_segments,
            ray_address=args.ray_address,
        )
    except (
        NonFiniteLossError,
        RunFolderError,
        CheckpointError,
        ManifestError,
        BackendError,
    ) as err:
        print(f"fa-marl train {args.learner}: error: {err}", file=sys.stderr)
        return 1
    print(
        f"{state['frames']} of {cfg.frames} frames, {state['updates']} updates "
        f"({state['wall_time_s']:.0f} s in total, {time.perf_counter() - start:.0f} s "
        f"this call); best on {cfg.eval_suite}: {args.out}/checkpoints/best.pt"
    )
    return 0


#: ``fa-marl train td3 --mode goal`` defaults: the shipped ``td3``'s recipe (decide every
#: 0.5 s, goals in a box around the front point; ``experiments/td3/README.md``). Velocity
#: mode keeps ``TD3Config``'s (every step). ``--action-repeat 1 --goal-box=-5,5,-5,5`` is the
#: plain setting.
GOAL_RECIPE = {"action_repeat": 5, "goal_box": (-1.0, 4.0, -2.5, 2.5), "frames": 150_000}

#: ``fa-marl train robust-robot``: TD3 on 16 batched envs, the person adversarial in 8
ROBUST = {
    "num_envs": 16,
    "adversary_envs": 8,
    "frames": 48_000,
    "frames_per_batch": 160,
    "eval_interval": 4_800,
    "eval_people": ("scripted", "adversary"),
}


def add_train_td3(train_subparsers, name: str = "td3") -> argparse.ArgumentParser:
    from fa_marl.algos.td3.config import MATMUL_DTYPES, TD3Config

    d = TD3Config(**ROBUST) if name == "robust-robot" else TD3Config()
    about = (
        "TD3 against a mix of people: in 8 of 16 batched training envs the adversarial "
        "person (--adversary-checkpoint, default the shipped one) walks, the scripted one "
        "in the others; evaluate the result with --policy td3-robust --policy-arg "
        "checkpoint=OUT/checkpoints/best.pt. "
        if name == "robust-robot"
        else ""
    )
    p = train_subparsers.add_parser(
        name,
        help="train TD3 against scripted and adversarial people (td3-robust), resumable"
        if name == "robust-robot"
        else "train TD3 (TorchRL) in goal or velocity mode, resumable",
        description=about
        + "Train TD3 (TorchRL's TD3Loss, Collector, replay buffer) on the randomised "
        "scenario distribution (all route types and placements, 0-12 obstacles, a moving one). "
        "Every --eval-interval frames the deterministic policy is evaluated on the smoke suite "
        "(per-episode returns and front-zone fraction against real env steps in eval.csv) and "
        "the run folder gets a checkpoint; running the same command again resumes from it. The "
        "best policy on smoke lands in OUT/checkpoints/best.pt with its manifest (evaluate it "
        "with --policy td3 --policy-arg checkpoint=OUT/checkpoints/best.pt).",
    )
    p.add_argument(
        "--mode",
        choices=("goal", "velocity"),
        default=d.mode,
        help=f"robot action mode (default {d.mode})",
    )
    p.add_argument(
        "--frames",
        type=int,
        default=None,
        help=f"real env steps to train for (default {d.frames}"
        + (f"; goal mode {GOAL_RECIPE['frames']})" if name == "td3" else ")"),
    )
    p.add_argument("--seed", type=int, default=None, help=f"seed (default {d.seed})")
    p.add_argument("--out", required=True, help="run folder (created; resumed if it exists)")
    p.add_argument(
        "--eval-interval",
        type=int,
        default=None,
        help=f"frames between smoke evaluations and checkpoints (default {d.eval_interval})",
    )
    p.add_argument(
        "--eval-suite",
        default=None,
        help=f"the suite of those evaluations, which picks best.pt: smoke or a re-drawn suite "
        f"such as v1@seed1000, never v1 (default {d.eval_suite})",
    )
    p.add_argument(
        "--collector-process",
        action="store_true",
        default=None,
        help="step the env in a worker process while the learner updates (TorchRL's "
        "MultiAsyncCollector; the policy lags one batch; needs a free core)",
    )
    p.add_argument(
        "--matmul-dtype",
        choices=MATMUL_DTYPES,
        default=None,
        help="precision of the update's matrix products (default float32; bfloat16: about "
        "0.65x the update time on CPUs with AVX512-BF16, emulated and slower without; the "
        "weights, losses and Adam stay float32)",
    )
    p.add_argument(
        "--init-random-frames",
        type=int,
        default=None,
        help=f"random-action steps before learning (default {d.init_random_frames})",
    )
    p.add_argument(
        "--hidden",
        type=layer_sizes,
        default=None,
        help="hidden layer sizes, e.g. 256,256 (default 256,256)",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help=f"transitions per update (default {d.batch_size})",
    )
    p.add_argument(
        "--adversary-envs",
        type=int,
        default=None,
        help=f"of the --num-envs envs, how many have the adversarial person (default "
        f"{d.adversary_envs})",
    )
    p.add_argument(
        "--adversary-checkpoint",
        default=None,
        help="the adversarial person's checkpoint (default: the shipped adversary)",
    )
    p.add_argument(
        "--init-actor",
        default=None,
        metavar="PATH",
        help="start the actor from this TD3 policy file, e.g. the shipped "
        f"fa_marl/checkpoints/td3_goal_v2.pt (default {d.init_actor})",
    )
    p.add_argument(
        "--init-agent",
        default=None,
        metavar="DIR",
        help="start actor, critics and their optimizers from the last checkpoint of this TD3 "
        "run folder (same mode, sizes, goal box, action repeat; default none)",
    )
    p.add_argument(
        "--actor-lr",
        type=float,
        default=None,
        help=f"Adam step size of the actor (default {d.actor_lr:g}; lower it to fine-tune a "
        "started actor)",
    )
    p.add_argument(
        "--actor-warmup-frames",
        type=int,
        default=None,
        help="frames after the random ones in which only the critics learn "
        f"(default {d.actor_warmup_frames})",
    )
    p.add_argument(
        "--num-envs",
        type=int,
        default=None,
        help=f"training envs stepped together in one process (default {d.num_envs})",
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
    p.add_argument(
        "--goal-box",
        type=goal_box,
        default=None,
        metavar="AHEAD_MIN,AHEAD_MAX,LEFT_MIN,LEFT_MAX",
        help="goal mode: the goals the actor chooses from, m in the person's frame (default "
        + ("-1,4,-2.5,2.5, centred on the front point" if name == "td3" else "the env's whole box")
        + "; -5,5,-5,5: the env's whole box)",
    )
    p.add_argument(
        "--adversary-fraction",
        type=float,
        default=None,
        help="with --num-envs 1: the share of training episodes the adversarial person walks "
        f"(default {d.adversary_fraction:g})",
    )
    p.add_argument(
        "--action-repeat",
        type=int,
        default=None,
        help="env steps each action is held for: TD3 decides every N steps (0.1 s each) "
        f"(default {d.action_repeat}"
        + (f"; goal mode {GOAL_RECIPE['action_repeat']}" if name == "td3" else "")
        + "); --frames and the other frame counts stay real env steps",
    )
    for flag, about in (
        ("policy-noise", "std of the target-policy smoothing noise, action units"),
        ("noise-clip", "clip of the target-policy smoothing noise, action units"),
        ("exploration-std", "std of the exploration noise while collecting, action units"),
        (
            "termination-reward",
            "added in training to the reward of a step that ends the episode by a collision "
            "or losing the person (e.g. -100)",
        ),
        (
            "obstacle-collision-reward",
            "added in training to the reward of a step on which the robot touches an obstacle",
        ),
        (
            "obstacle-proximity-cost",
            "subtracted in training from the reward of a decision ending within "
            "--obstacle-proximity-margin of an obstacle, linearly up to the full cost at contact",
        ),
        ("obstacle-proximity-margin", "clearance (m) where --obstacle-proximity-cost starts"),
    ):
        default = getattr(d, flag.replace("-", "_"))
        p.add_argument(f"--{flag}", type=float, default=None, help=f"{about} (default {default:g})")
    p.add_argument(
        "--ray-collectors",
        type=int,
        default=None,
        help="collect on this many remote Ray collectors (TorchRL's RayCollector, one CPU "
        f"each; needs the ray extra) instead of in process (default {d.ray_collectors})",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="the Ray cluster of --ray-collectors (default: RAY_ADDRESS, else a local Ray)",
    )
    p.add_argument(
        "--critic-sees-person",
        action="store_true",
        help="asymmetric actor-critic: the critics also read human_0's observation (its "
        "route guidance, lidar, the robot's pose, its velocity); the actor, the policy that "
        "is shipped, reads the robot's only (one env)",
    )
    p.add_argument(
        "--actor-sees-person",
        action="store_true",
        help="a diagnostic: the actor reads human_0's observation too (implies "
        "--critic-sees-person); its policy is privileged (fa_marl.algos.td3.policy:"
        "TD3PrivilegedPolicy), not a robot's",
    )
    p.add_argument(
        "--keep-evaluated",
        action="store_true",
        help="keep the actor of every evaluation as checkpoints/step_NNNNNNNNN.pt, not only "
        "the best one (choose afterwards on another suite)",
    )
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env config override for the training episodes and the evaluations during "
        "training (repeatable; dotted names), e.g. --env history_dt=0.3 for 2.7 s pose "
        "histories; scenario.* fields change the training scenarios only (the evaluations "
        "keep the suite's); a policy trained so is evaluated with the same --env",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_td3, base_config=d)
    return p


def register(subparsers) -> None:
    """Add ``train td3`` to the ``fa-marl`` parser (creating the ``train`` group if no other
    learner did yet)."""
    train_parser = subparsers.choices.get("train")
    if train_parser is None:
        train_parser = subparsers.add_parser(
            "train",
            help="train a learner (train td3 ...)",
            description="Train a learner in a resumable run folder.",
        )
        train_parser.set_defaults(func=lambda args: (train_parser.print_help(), 2)[1])
        train_parser.learners = train_parser.add_subparsers(dest="learner", metavar="LEARNER")
    for name in ("td3", "robust-robot"):
        if name not in train_parser.learners.choices:  # registering twice changes nothing
            add_train_td3(train_parser.learners, name)
    if "robust-student" not in train_parser.learners.choices:
        add_train_student(train_parser.learners)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fa-marl")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["train", "td3", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
