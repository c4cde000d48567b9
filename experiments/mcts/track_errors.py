"""Track models side by side on held-out tracks: mean position error (m) per route type at
1-5 s, beside constant velocity's.

    python experiments/mcts/track_errors.py --tracks runs/tracks-test --collect 600 --seed 8 \\
        fa_marl/checkpoints/track_v1.pt runs/track_v2/track_v2.pt

``--collect N`` first collects N episodes into ``--tracks`` (resumable) with ``--seed`` and
``--person`` walking (the scripted person by default); the shipped models' training
collections (seed 7 scripted, seed 8 ``adversary``) are refused so that no model has seen
the tracks it is scored on. Every second step whose future reaches the models' horizon is
scored, through each model's own inference path (``TrackPredictor.predict`` on the track up
to that step; a model that reads the robot's poses gets those of the track's robot).
"""

from __future__ import annotations

import argparse

import numpy as np

from fa_marl.algos.mcts.track import track_targets
from fa_marl.algos.mcts.track_train import (
    collect_tracks,
    load_track_model,
    load_tracks,
)
from fa_marl.config import ROUTE_TYPES
from fa_marl.hinn.dataset import CollectSettings

SECONDS = (1.0, 2.0, 3.0, 4.0, 5.0)
TRAINING_COLLECTIONS = {(7, "scripted"), (8, "adversary")}
"""(seed, person) of the shipped track models' training tracks."""


def forecast_errors(predictor, tracks: list[dict], dt: float) -> dict[str, np.ndarray]:
    """Position errors (samples, J), m, of the model and of constant velocity over every
    scored step of the tracks, and each sample's route type (samples,)."""
    spec = predictor.spec
    horizon = spec.stride(dt) * len(spec.horizons)
    model, cv, routes = [], [], []
    for t in tracks:
        steps = np.arange(0, len(t["poses"]) - horizon, 2)
        targets = track_targets(t["poses"], spec, dt, steps)
        for target, now in zip(targets, steps):
            robot = t["robot_poses"][: now + 1] if "robot_poses" in t else None
            poses = predictor.predict(t["poses"][: now + 1], t["velocity"][now], dt, robot)
            model.append(np.hypot(*(poses[:, :2] - target[:, :2]).T))
            ahead = t["velocity"][now, 0] * spec.horizons
            cv.append(np.hypot(target[:, 0] - ahead, target[:, 1]))
            routes.append(t["route_type"])
    return {"model": np.array(model), "cv": np.array(cv), "routes": np.array(routes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+", help="track model checkpoints")
    parser.add_argument("--tracks", required=True, help="folder of held-out tracks")
    parser.add_argument("--collect", type=int, default=0, help="collect this many first")
    parser.add_argument("--seed", type=int, default=8, help="collection seed")
    parser.add_argument("--person", default="scripted", help="the person walking the tracks")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.collect:
        if (args.seed, args.person) in TRAINING_COLLECTIONS:
            parser.error(
                f"--seed {args.seed} with --person {args.person} collected the shipped models' "
                "training tracks"
            )
        collect_tracks(
            args.tracks, args.collect, seed=args.seed, workers=args.workers, person=args.person
        )
    tracks = load_tracks(args.tracks)
    dt = CollectSettings(seed=args.seed).base_config().dt
    columns, cv = {}, None
    for path in args.checkpoints:
        predictor = load_track_model(path)
        errors = forecast_errors(predictor, tracks, dt)
        horizons = predictor.spec.horizons
        at = [int(np.argmin(np.abs(horizons - s))) for s in SECONDS]
        columns[path], cv = errors["model"][:, at], errors["cv"][:, at]
        routes = errors["routes"]
    columns["constant velocity"] = cv  # the same for every model of the same TrackSpec
    print(f"{len(tracks)} held-out tracks in {args.tracks}, {len(routes)} scored steps")
    print("| model | route | " + " | ".join(f"{s:.0f} s" for s in SECONDS) + " |")
    print("|---|---|" + "---:|" * len(SECONDS))
    for name, error in columns.items():
        for route in ("all", *ROUTE_TYPES):
            rows = error if route == "all" else error[routes == ROUTE_TYPES.index(route)]
            cells = " | ".join(f"{e:.3f}" for e in rows.mean(0))
            print(f"| {name} | {route} | {cells} |")


if __name__ == "__main__":
    main()
