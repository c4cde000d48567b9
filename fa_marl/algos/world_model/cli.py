"""``fa-marl train world-model``: train (or resume) the World Model in a run folder.

Exit status: 0 done (or stopped after ``--max-phases``: run again to resume), 1 a failed run
(a NaN loss, a run folder holding another config, a corrupt episode file), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time

from fa_marl.cli_args import add_backend_options, command_line, goal_box

#: command-line options -> WorldModelConfig fields (None: keep the default)
OPTIONS = {
    "mode": "mode",
    "seed": "seed",
    "rounds": "rounds",
    "generations": "generations",
    "popsize": "popsize",
    "rollouts": "rollouts",
    "controller_in": "controller_in",
    "random_episodes": "random_episodes",
    "random_hold_steps": "random_hold_steps",
    "random_in_box": "random_in_box",
    "noisy_heuristic_episodes": "noisy_heuristic_episodes",
    "controller_episodes": "controller_episodes",
    "latent_size": "latent_size",
    "rnn_hidden": "rnn_hidden",
    "rnn_open_loop_weight": "rnn_open_loop_weight",
    "rnn_head_width": "rnn_head_width",
    "rnn_scale_changes": "rnn_scale_changes",
    "rnn_wrap_heading": "rnn_wrap_heading",
    "temperature": "temperature",
    "dream_steps": "dream_steps",
    "dream_start_every": "dream_start_every",
    "dream_kinematics": "dream_kinematics",
    "correlation_episodes": "correlation_episodes",
    "dream_reward": "dream_reward",
    "workers": "real_rollout_workers",
    "goal_box": "goal_box",
    "sigma0": "sigma0",
    "eval_every": "eval_every",
}


def cmd_train_world_model(args) -> int:
    from fa_marl.algos.world_model.config import WorldModelConfig
    from fa_marl.algos.world_model.data import EpisodeFileError
    from fa_marl.algos.world_model.train import train
    from fa_marl.common.ray_backend import BackendError
    from fa_marl.config import ConfigError
    from fa_marl.training import NonFiniteLossError, RunFolderError

    changes = {field: getattr(args, opt) for opt, field in OPTIONS.items()}
    try:
        cfg = WorldModelConfig(**{k: v for k, v in changes.items() if v is not None})
    except ConfigError as err:
        print(f"fa-marl train world-model: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        state = train(
            cfg,
            args.out,
            command=command_line(("train", "world-model")),
            progress=False if args.no_progress else None,
            restart=args.restart,
            max_phases=args.max_phases,
            backend=args.backend,
            ray_address=args.ray_address,
        )
    except (NonFiniteLossError, RunFolderError, EpisodeFileError, BackendError) as err:
        print(f"fa-marl train world-model: error: {err}", file=sys.stderr)
        return 1
    steps = state["steps"]
    print(
        f"round {state['round']} of {cfg.rounds} (next phase: {state['phase']}); real env steps: "
        f"{steps['data']} data + {steps['controller']} controller (+ {steps['diagnostic']} "
        f"diagnostic); {state['wall_time_s']:.0f} s in total, {time.perf_counter() - start:.0f} "
        f"s this call; best on {cfg.eval_suite}: {args.out}/checkpoints/best.pt"
    )
    return 0


def add_train_world_model(train_subparsers) -> argparse.ArgumentParser:
    from fa_marl.algos.world_model.config import DREAM_KINEMATICS, DREAM_REWARDS, WorldModelConfig

    d = WorldModelConfig()
    p = train_subparsers.add_parser(
        "world-model",
        help="train the World Model (VAE + MDN-RNN + CMA-ES controller), resumable",
        description="Train Ha and Schmidhuber's World Model in rounds: collect real episodes "
        "(round 0: random and noisy-heuristic goals; later rounds: the current controller), "
        "train V (a VAE of the lidar scan, round 0), train M (an MDN-RNN on TorchRL's "
        "LSTMModule) on all episodes so far, then search C with CMA-ES in M's dream (or in the "
        "real env). After each round C is evaluated on the smoke suite; the best lands in "
        "OUT/checkpoints/best.pt (evaluate it with --policy world-model --policy-arg "
        "checkpoint=OUT/checkpoints/best.pt). Running the same command again resumes from the "
        "last finished phase (or CMA-ES checkpoint).",
    )
    p.add_argument("--out", required=True, help="run folder (created; resumed if it exists)")
    p.add_argument(
        "--mode",
        choices=("goal", "velocity"),
        default=None,
        help=f"robot action mode (default {d.mode})",
    )
    p.add_argument("--seed", type=int, default=None, help=f"seed (default {d.seed})")
    p.add_argument("--rounds", type=int, default=None, help=f"data/M/C rounds (default {d.rounds})")
    p.add_argument(
        "--generations",
        type=int,
        default=None,
        help=f"CMA-ES generations per round (default {d.generations})",
    )
    p.add_argument(
        "--popsize", type=int, default=None, help=f"CMA-ES population (default {d.popsize})"
    )
    p.add_argument(
        "--rollouts", type=int, default=None, help=f"rollouts per candidate (default {d.rollouts})"
    )
    p.add_argument(
        "--sigma0",
        type=float,
        default=None,
        help=f"CMA-ES initial step size (default {d.sigma0})",
    )
    p.add_argument(
        "--eval-every",
        type=int,
        default=None,
        help="also evaluate CMA-ES's mean on the smoke suite every N generations, from "
        f"generation 0, for best.pt and the smoke curve (default {d.eval_every}: only after "
        "each round)",
    )
    p.add_argument(
        "--goal-box",
        type=goal_box,
        default=None,
        help="goal mode: AHEAD_MIN,AHEAD_MAX,LEFT_MIN,LEFT_MAX (m, person's frame) that C's "
        "tanh spans, e.g. --goal-box=-1,4,-2.5,2.5: all-zero C is the front point (default: "
        "the whole +-5 m box)",
    )
    p.add_argument(
        "--controller-in",
        choices=("dream", "real"),
        default=None,
        help=f"where C's fitness is measured (default {d.controller_in})",
    )
    p.add_argument(
        "--dream-reward",
        choices=DREAM_REWARDS,
        default=None,
        help="the dream's reward: M's reward head, or the env's reward function of M's "
        f"predicted state (default {d.dream_reward})",
    )
    p.add_argument(
        "--random-episodes",
        type=int,
        default=None,
        help=f"round 0 random-goal episodes (default {d.random_episodes})",
    )
    p.add_argument(
        "--random-hold-steps",
        type=int,
        default=None,
        help=f"steps a random goal is held (default {d.random_hold_steps})",
    )
    p.add_argument(
        "--random-in-box",
        action="store_true",
        default=None,
        help="round 0's random goals drawn from C's --goal-box instead of the whole range",
    )
    p.add_argument(
        "--noisy-heuristic-episodes",
        type=int,
        default=None,
        help=f"round 0 noisy-heuristic episodes (default {d.noisy_heuristic_episodes})",
    )
    p.add_argument(
        "--controller-episodes",
        type=int,
        default=None,
        help=f"episodes per later round (default {d.controller_episodes})",
    )
    p.add_argument(
        "--latent-size", type=int, default=None, help=f"V's latent size (default {d.latent_size})"
    )
    p.add_argument(
        "--rnn-hidden", type=int, default=None, help=f"LSTM units (default {d.rnn_hidden})"
    )
    p.add_argument(
        "--rnn-open-loop-weight",
        type=float,
        default=None,
        help=f"weight of M's open-loop error over {d.rnn_open_loop_steps} steps in its loss "
        f"(default {d.rnn_open_loop_weight}: the one-step loss only)",
    )
    p.add_argument(
        "--rnn-head-width",
        type=int,
        default=None,
        help=f"hidden units in M's mixture head (default {d.rnn_head_width}: linear)",
    )
    p.add_argument(
        "--rnn-scale-changes",
        action="store_true",
        default=None,
        help="M models each latent dimension's change in units of its std on round 0",
    )
    p.add_argument(
        "--rnn-wrap-heading",
        action="store_true",
        default=None,
        help="M wraps the relative heading's change and value into [-1, 1) (an angle / pi)",
    )
    p.add_argument(
        "--dream-steps",
        type=int,
        default=None,
        help=f"steps of a dream rollout (default {d.dream_steps})",
    )
    p.add_argument(
        "--dream-start-every",
        type=int,
        default=None,
        help="dreams start from every n-th real observation (default "
        f"{d.dream_start_every}: the episodes' first ones)",
    )
    p.add_argument(
        "--dream-kinematics",
        choices=DREAM_KINEMATICS,
        default=None,
        help="the dream's geometry: off (all drawn, Ha's), velocities / drawn (histories, "
        "relative heading and previous action rebuilt, the newest poses from the drawn "
        "velocities or drawn), unicycle (also the robot's velocities from MCTS's model of "
        "the navigation stack; goal mode), learned (the same from MCTS's learned model of "
        f"the stack); default {d.dream_kinematics}",
    )
    p.add_argument(
        "--correlation-episodes",
        type=int,
        default=None,
        help="real episodes per candidate for the dream/real Spearman diagnostic "
        f"(default {d.correlation_episodes})",
    )
    p.add_argument(
        "--temperature",
        type=float,
        default=None,
        help=f"dream temperature (default {d.temperature})",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"processes for real rollouts (default {d.real_rollout_workers})",
    )
    p.add_argument(
        "--max-phases",
        type=int,
        default=None,
        help="stop after this many phases in this call (resume later)",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="start over in OUT even if it holds a run with another config",
    )
    add_backend_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_train_world_model)
    return p


def register(subparsers) -> None:
    """Add ``train world-model`` to the ``fa-marl`` parser (sharing TD3's ``train`` group)."""
    from fa_marl.algos.td3.cli import register as register_train_group

    register_train_group(subparsers)
    learners = subparsers.choices["train"].learners
    if "world-model" not in learners.choices:
        add_train_world_model(learners)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fa-marl")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["train", "world-model", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
