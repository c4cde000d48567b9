"""Collect the person's tracks and train the track model (``fa_marl.algos.mcts.track``).

    python experiments/mcts/train_track_model.py --tracks runs/tracks --episodes 3000 \\
        --out fa_marl/checkpoints/track_v1.pt
    # the same tracks plus 1500 of the adversarial person's, in a folder of their own
    python experiments/mcts/train_track_model.py --tracks runs/tracks --episodes 3000 \\
        --person-tracks runs/tracks-adversary --person adversary --person-episodes 1500 \\
        --out runs/tracks/track_mixed.pt
    # a model that also reads the robot's poses (tracks collected since they are recorded)
    python experiments/mcts/train_track_model.py --tracks runs/tracks-r --robot-history ...

The collection is resumable (chunks already in ``--tracks`` are kept); the checkpoint and its
manifest (with the validation errors per horizon and route type beside constant
velocity's) are written atomically. ``--report`` also writes the training report as JSON.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from fa_marl.algos.mcts.track import TrackSpec
from fa_marl.algos.mcts.track_train import (
    collect_tracks,
    load_tracks,
    save_track_model,
    train_track_model,
)
from fa_marl.common.files import atomic_write_json
from fa_marl.common.manifest import write_manifest
from fa_marl.hinn.dataset import CollectSettings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tracks", default="runs/tracks", help="track folder (resumable)")
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=7, help="collection seed (not v1's)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument(
        "--mirror",
        action="store_true",
        help="a mirror-symmetric model (its forecast of a reflected walk is the reflected "
        "forecast; trained on every sample as on its reflection)",
    )
    parser.add_argument(
        "--robot-history",
        action="store_true",
        help="the features also read the robot's own poses over the window (for a person "
        "that reacts to the robot; needs tracks collected with the robot's poses)",
    )
    parser.add_argument(
        "--person-tracks",
        default=None,
        help="a second track folder, walked by --person, whose tracks join the training set",
    )
    parser.add_argument("--person", default="adversary", help="person policy of --person-tracks")
    parser.add_argument("--person-episodes", type=int, default=0)
    parser.add_argument(
        "--person-seed", type=int, default=8, help="collection seed of --person-tracks"
    )
    parser.add_argument("--out", default="runs/tracks/track_model.pt")
    parser.add_argument("--report", default=None, help="write the training report here")
    args = parser.parse_args()
    start = time.time()
    collect_tracks(args.tracks, args.episodes, seed=args.seed, workers=args.workers)
    tracks = load_tracks(args.tracks)[: args.episodes]
    collection = {"seed": args.seed, "episodes": len(tracks), "folder": args.tracks}
    if args.person_tracks and args.person_episodes > 0:
        collect_tracks(
            args.person_tracks,
            args.person_episodes,
            seed=args.person_seed,
            workers=args.workers,
            person=args.person,
        )
        extra = load_tracks(args.person_tracks)[: args.person_episodes]
        tracks += extra
        collection["person_tracks"] = {
            "person": args.person,
            "seed": args.person_seed,
            "episodes": len(extra),
            "folder": args.person_tracks,
        }
    config = CollectSettings(seed=args.seed).base_config()
    net, report = train_track_model(
        tracks,
        config.dt,
        TrackSpec(robot_history=args.robot_history),
        epochs=args.epochs,
        seed=args.train_seed,
        mirror=args.mirror,
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_track_model(net, out)
    summary = {k: v for k, v in report.items() if k != "curve"}
    write_manifest(
        out,
        method="track_model",
        command="python " + shlex.join(sys.argv),
        seed=args.train_seed,
        env_config=config.to_dict(),
        env_steps=sum(len(t["poses"]) for t in tracks),
        wall_time_s=time.time() - start,
        evaluation=summary,
        collection=collection,
    )
    if args.report:
        atomic_write_json(args.report, report)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
