"""Evaluate a training run's best (or a chosen kept) policy on v1 and ship it with its
manifest (TD3, its DAgger students and the World Model: the policy class is chosen by the
manifest's ``method`` and ``mode``; an adversary person is scored by the heuristic robot
walking v1 with it).

    python experiments/td3/ship.py RUN_DIR fa_marl/checkpoints/td3_goal_v1.pt [--workers 2]
    python experiments/td3/ship.py RUN_DIR fa_marl/checkpoints/world_model_v1.pt
    python experiments/td3/ship.py RUN_DIR fa_marl/checkpoints/adversary_v2.pt

Copies ``RUN_DIR/checkpoints/best.pt`` (the policy that scored best on the smoke suite during
training; v1 was never looked at), or the kept ``--checkpoint step_NNNNNNNNN.pt`` chosen on
tuning suites (``choose.py``), to the destination, evaluates it on the frozen v1 suite,
and writes the manifest beside it: the training record of its manifest (command, seed,
frames, wall time, code version, layout) plus the v1 summary (``aggregate``) and the
per-episode metrics in ``experiments/<learner>/results/<name>_v1_episodes.json``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import shutil
import time
from pathlib import Path

from fa_marl.common.files import atomic_write_json
from fa_marl.common.manifest import read_manifest, write_manifest
from fa_marl.evaluation.metrics import aggregate
from fa_marl.evaluation.runner import evaluate
from fa_marl.evaluation.suite import get_suite

EXPERIMENTS = Path(__file__).resolve().parents[1]
#: manifest method -> (module with ``policy_for_mode``, results folder)
LEARNERS = {
    "td3": ("fa_marl.algos.td3.policy", EXPERIMENTS / "td3" / "results"),
    "td3-student": ("fa_marl.algos.td3.student", EXPERIMENTS / "adversary" / "results"),
    "world-model": ("fa_marl.algos.world_model.policy", EXPERIMENTS / "world_model" / "results"),
    "adversary": (None, EXPERIMENTS / "adversary" / "results"),
}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("dest", type=Path)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--suite", default="v1")
    parser.add_argument(
        "--checkpoint",
        default="best.pt",
        help="which file of RUN_DIR/checkpoints to ship: best.pt (default) or a kept "
        "step_NNNNNNNNN.pt (--keep-evaluated) chosen on tuning suites (choose.py)",
    )
    args = parser.parse_args()
    if args.checkpoint != "best.pt" and not re.fullmatch(r"step_\d{9}\.pt", args.checkpoint):
        parser.error(f"--checkpoint: best.pt or a kept step_NNNNNNNNN.pt, got {args.checkpoint!r}")

    src = args.run_dir / "checkpoints" / args.checkpoint
    record = read_manifest(src.with_suffix(".json"))
    module, results_dir = LEARNERS[record["method"]]
    tmp = args.dest.with_suffix(".tmp.pt")
    shutil.copyfile(src, tmp)
    fields = {k: v for k, v in record.items() if k not in ("checkpoint", "sha256", "size_bytes")}
    during = record.get("evaluation", {})  # the run's own suite: smoke or a re-drawn v1
    fields["evaluation"] = {f"{during.get('suite', 'smoke')}_during_training": during}
    write_manifest(tmp, **fields, published_from=str(src))  # manifest for the temporary copy

    start = time.perf_counter()
    if module is None:  # a person: the heuristic robot walks the suite with it
        who = {"person": "adversary", "person_kwargs": {"checkpoint": str(tmp)}}
        who["policy"] = "heuristic"
    else:
        policy_for_mode = importlib.import_module(module).policy_for_mode
        who = {
            "policy": policy_for_mode(record["train_config"].get("mode", "goal")),
            "policy_kwargs": {"checkpoint": str(tmp)},
        }
    results = evaluate(
        who.pop("policy"), get_suite(args.suite), workers=args.workers, progress=False, **who
    )
    wall = time.perf_counter() - start
    summary = aggregate([r.metrics for r in results])
    episodes = [{"index": r.index, **r.metrics} for r in results]
    results_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(results_dir / f"{args.dest.stem}_{args.suite}_episodes.json", episodes)

    shutil.move(tmp, args.dest)
    tmp.with_suffix(".json").unlink()
    fields["evaluation"][args.suite] = {**summary, "eval_wall_time_s": round(wall, 1)}
    manifest = write_manifest(args.dest, **fields, published_from=str(src))
    keys = (
        "front_zone_frac",
        "return_mean",
        "obstacle_collision_rate",
        "person_collision_rate",
        "lost_rate",
        "success_rate",
    )
    print(
        json.dumps(
            {
                "dest": str(args.dest),
                "env_steps": manifest["env_steps"],
                "wall_time_s": manifest["wall_time_s"],
                **{k: round(summary[k], 4) for k in keys},
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
