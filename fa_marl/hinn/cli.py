"""The HINN subcommands of ``fa-marl``: ``collect``, ``train-hinn`` and ``predict-eval``.

``register(subparsers)`` adds them to the ``fa-marl`` parser (``fa_marl.cli``); each handler
returns an exit status: 0 success, 1 a failed command (missing/corrupt dataset or checkpoint,
an interrupted collection), 2 bad arguments. ``python -m fa_marl.hinn.cli`` runs them alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from fa_marl.cli_args import add_backend_options, command_line, layer_sizes


def _error(command: str, message: str, status: int = 1) -> int:
    print(f"fa-marl {command}: error: {message}", file=sys.stderr)
    return status


# -- collect ------------------------------------------------------------------------------
def cmd_collect(args) -> int:
    from fa_marl.common.ray_backend import BackendError
    from fa_marl.hinn.dataset import CollectSettings, DatasetError, collect

    if args.samples < 1 or args.workers < 1 or args.shard_episodes < 1:
        return _error("collect", "--samples, --workers and --shard-episodes must be >= 1", 2)
    settings = CollectSettings(seed=args.seed, shard_episodes=args.shard_episodes)
    start = time.perf_counter()
    try:
        summary = collect(
            args.out,
            args.samples,
            workers=args.workers,
            settings=settings,
            max_new_shards=args.max_shards,
            overwrite=args.overwrite,
            progress=not args.no_progress,
            command=command_line(),
            backend=args.backend,
            ray_address=args.ray_address,
        )
    except (DatasetError, BackendError) as err:
        return _error("collect", str(err))
    wall = time.perf_counter() - start
    if not summary["complete"]:
        print(
            f"stopped after {summary['new_shards']} new shard(s) (--max-shards): "
            f"{summary['total']} samples so far in {args.out}; rerun without --max-shards "
            "to finish"
        )
        return 1
    if summary.get("already_complete"):
        print(f"{args.out} already holds a complete dataset of {summary['total']} samples")
        return 0
    print(
        f"{summary['total']} samples ({summary['train']} train / {summary['val']} val / "
        f"{summary['test']} test) from {summary['episodes']} episodes in {wall:.1f} s with "
        f"{args.workers} worker(s) -> {args.out}"
    )
    return 0


# -- train-hinn ---------------------------------------------------------------------------
def cmd_train(args) -> int:
    from fa_marl.hinn.dataset import DatasetError, load_dataset
    from fa_marl.hinn.manifest import write_manifest
    from fa_marl.hinn.model import ModelConfig
    from fa_marl.hinn.train import TrainConfig, train

    try:
        dataset = load_dataset(args.data)
    except DatasetError as err:
        return _error("train-hinn", str(err))
    try:
        mc = ModelConfig(
            hidden=args.hidden,
            residual=args.residual,
            heading_length=args.heading_length,
            loss=args.loss,
            exclude=tuple(args.exclude),
            features=dataset.spec,
        )
    except ValueError as err:
        return _error("train-hinn", str(err), 2)
    tc = TrainConfig(
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        weight_decay=args.weight_decay,
        patience=args.patience,
        seed=args.seed,
        max_minutes=args.max_minutes,
        threads=args.threads,
    )
    command = command_line()
    summary = train(
        dataset,
        args.out,
        model_config=mc,
        train_config=tc,
        log_dir=args.log_dir,
        command=command,
        progress=not args.no_progress,
    )
    manifest = Path(args.manifest) if args.manifest else Path(args.out).with_suffix(".json")
    write_manifest(manifest, Path(args.out), summary, dataset)
    from fa_marl.hinn.evaluate import PREDICTORS

    overall = summary["test_metrics"]["overall"]
    crit = summary["test_metrics"]["criteria"]
    print(
        f"best epoch {summary['best_epoch']} of {summary['epochs_run']} ({summary['stop_reason']})"
        f", val loss {summary['best_val_loss']:.5f}, test loss {summary['test_loss']:.5f}"
        f" ({'m' if args.loss == 'euclid' else 'm^2'}), {summary['train_wall_s']:.1f} s"
    )
    for name in PREDICTORS:
        cells = ", ".join(f"FDE@{h}={v['fde']:.3f}" for h, v in overall[name].items() if h != "n")
        print(f"  test {name:>5}: {cells} m")
    print(
        f"  HINN/CTRV FDE@{crit['horizon_s']:g}s = {crit['hinn_over_ctrv_fde_overall']:.3f}; "
        f"checkpoint {args.out}, manifest {manifest}, curves in {summary['log_dir']}"
    )
    return 0


# -- predict-eval -------------------------------------------------------------------------
def cmd_predict_eval(args) -> int:
    from fa_marl.hinn.dataset import DatasetError, load_dataset
    from fa_marl.hinn.evaluate import format_table, prediction_report, write_report
    from fa_marl.hinn.model import CheckpointError, HinnPredictor

    try:
        dataset = load_dataset(args.data)
        predictor = HinnPredictor.from_checkpoint(args.checkpoint)
    except (DatasetError, CheckpointError) as err:
        return _error("predict-eval", str(err))
    if list(predictor.horizons) != [float(h) for h in dataset.metadata["horizons_s"]]:
        return _error("predict-eval", "the checkpoint's horizons differ from the dataset's")
    report = prediction_report(dataset, predictor, args.split)
    report["checkpoint"] = str(args.checkpoint or "fa_marl/checkpoints/hinn_v1.pt")
    report["command"] = command_line()
    json_path, png_path = write_report(report, args.out)
    print(format_table(report))
    crit = report["criteria"]
    print(
        f"\nHINN/CTRV FDE@{crit['horizon_s']:g}s overall = "
        f"{crit['hinn_over_ctrv_fde_overall']:.3f} (95% CI over episodes "
        f"{crit['hinn_over_ctrv_fde_overall_ci95_episode_bootstrap'][0]:.3f}-"
        f"{crit['hinn_over_ctrv_fde_overall_ci95_episode_bootstrap'][1]:.3f}); "
        f"below CV and CTRV: {crit['hinn_below_cv_and_ctrv']}\nwrote {json_path} and {png_path}"
    )
    return 0


# -- registration -------------------------------------------------------------------------
def register(subparsers) -> None:
    """Add ``collect``, ``train-hinn`` and ``predict-eval`` to an argparse subparsers object."""
    workers = min(2, os.cpu_count() or 1)
    co = subparsers.add_parser(
        "collect",
        help="collect the HINN dataset (scripted people, a robot driven by a policy mix)",
        description="Simulate episodes with the scripted person on all five route types and "
        "random obstacle layouts, the robot driven by a mix of the heuristic, a noisy "
        "heuristic and random goals, and record per step the person's features (velocity, "
        "heading, last 5 positions, robot pose, 20-bin lidar) and its future pose at 0.5, "
        "1.0 and 2.0 s. Episodes run in parallel processes in shards that are written "
        "atomically; an interrupted run resumes where it stopped when the same command is "
        "run again. The result is a memory-mapped TensorDict split by episode into train, "
        "val and test, with metadata.json (settings, env config, seed, code version, counts).",
    )
    co.add_argument("--out", required=True, help="dataset directory (e.g. data/hinn)")
    co.add_argument(
        "--samples", type=int, default=200_000, help="minimum number of samples (default 200000)"
    )
    co.add_argument("--workers", type=int, default=workers, help=f"processes (default {workers})")
    co.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    co.add_argument(
        "--shard-episodes",
        type=int,
        default=8,
        help="episodes per shard, the unit of resumption (default 8)",
    )
    co.add_argument(
        "--max-shards",
        type=int,
        default=None,
        help="stop after this many new shards without merging (simulates an interruption)",
    )
    co.add_argument(
        "--overwrite", action="store_true", help="delete a previous collection in --out first"
    )
    add_backend_options(co)
    co.add_argument("--no-progress", action="store_true", help="no progress bar")
    co.set_defaults(func=cmd_collect)

    tr = subparsers.add_parser(
        "train-hinn",
        help="train the HINN person predictor on a collected dataset",
        description="Train the feed-forward HINN (inputs standardised on the train split; "
        "outputs (x, y, sin, cos) of the person's future pose at every horizon; loss set by "
        "--loss: euclid (default, metres: position error + --heading-length x heading "
        "(sin, cos) error, optionally on top of CTRV with --residual) or mse (m^2)) with "
        "Adam on shuffled minibatches, early stopping on the validation loss. Writes the "
        "best checkpoint atomically to --out, a manifest (command, seed, code version, test "
        "metrics) beside it, and history.json + loss_curve.png to --log-dir.",
    )
    tr.add_argument("--data", required=True, help="dataset directory from `fa-marl collect`")
    tr.add_argument(
        "--out", default="runs/hinn/hinn.pt", help="checkpoint path (default runs/hinn/hinn.pt)"
    )
    tr.add_argument(
        "--manifest", default=None, help="manifest path (default: --out with suffix .json)"
    )
    tr.add_argument(
        "--log-dir", default=None, help="history and loss curve (default: OUT_STEM_train/)"
    )
    tr.add_argument(
        "--hidden",
        type=layer_sizes,
        default=(128, 512, 128),
        help="hidden layer sizes, comma-separated (default 128,512,128 as in the study)",
    )
    tr.add_argument(
        "--residual",
        choices=("none", "ctrv"),
        default="ctrv",
        help="'ctrv' (default): the net predicts a correction to the CTRV prediction from the "
        "same (v, w); 'none': the net predicts the poses alone",
    )
    tr.add_argument(
        "--heading-length",
        type=float,
        default=1.0,
        help="m per unit of (sin, cos) heading error in the loss (default 1.0)",
    )
    tr.add_argument(
        "--loss",
        choices=("mse", "euclid"),
        default="euclid",
        help="euclid (default): unsquared Euclidean errors (m), what ADE/FDE average; mse: "
        "squared errors (m^2)",
    )
    tr.add_argument(
        "--exclude",
        nargs="*",
        default=["sin_heading", "cos_heading"],
        metavar="FEATURE",
        help="feature names the net does not see (default: sin_heading cos_heading, the "
        "world heading; pass --exclude with no names to use every feature)",
    )
    tr.add_argument("--epochs", type=int, default=200, help="maximum epochs (default 200)")
    tr.add_argument("--batch-size", type=int, default=512, help="minibatch size (default 512)")
    tr.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    tr.add_argument("--weight-decay", type=float, default=0.0, help="Adam weight decay")
    tr.add_argument(
        "--patience", type=int, default=15, help="early-stopping patience, epochs (default 15)"
    )
    tr.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    tr.add_argument(
        "--max-minutes", type=float, default=9.0, help="wall-clock cap, minutes (default 9)"
    )
    tr.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: faster than 2 for this small net on a busy 2-core box)",
    )
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train)

    pe = subparsers.add_parser(
        "predict-eval",
        help="compare HINN, CV and CTRV person predictions; write prediction.json and a plot",
        description="Score the HINN checkpoint and the constant-velocity (CV) and constant "
        "turn rate and velocity (CTRV) baselines on a dataset split: ADE and FDE (m) at "
        "every horizon, overall, per route type, and near obstacles vs in open space. "
        "Writes prediction.json and prediction.png to --out and prints a markdown table.",
    )
    pe.add_argument("--data", required=True, help="dataset directory from `fa-marl collect`")
    pe.add_argument(
        "--checkpoint",
        default=None,
        help="HINN checkpoint (default: the shipped fa_marl/checkpoints/hinn_v1.pt)",
    )
    pe.add_argument(
        "--split", choices=("train", "val", "test"), default="test", help="default test"
    )
    pe.add_argument(
        "--out", default="runs/hinn-prediction", help="output folder (default runs/hinn-prediction)"
    )
    pe.set_defaults(func=cmd_predict_eval)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fa_marl.hinn.cli")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
