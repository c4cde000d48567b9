"""Collecting the person's tracks and training the track model (``fa_marl.algos.mcts.track``).

Tracks come from the HINN dataset's episodes (``fa_marl.hinn.dataset.episode_config``: all
five route types equally often, 0-12 obstacles, moving obstacles, person speeds 0.4-0.6
m/s, the robot driven by a heuristic, noisy-heuristic or random-goal driver), never v1's
seeds. Episode ``e`` is a pure function of ``(seed, e)``.

Layout of a track folder ``OUT``::

    OUT/episodes_000000-000039.npz   episodes 0 to 39 (``chunk`` per file): per episode the
                          person's tracked world poses (T, 3), measured (v, w) (T, 2), the
                          robot's world poses (T, 3; chunks written before 2026-12-24 lack
                          them) and route type, written atomically; a resumed collection
                          skips the files that exist
    OUT/track_model.pt    the trained model (``save_track_model``), beside its manifest
"""

from __future__ import annotations

import io
import json
import math
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fa_marl.algos.mcts.track import (
    CHECKPOINT_FORMAT,
    TrackNet,
    TrackPredictor,
    TrackSpec,
    pose_error,
    track_features,
    track_loss,
    track_targets,
)
from fa_marl.algos.people import DEFAULT_PERSON
from fa_marl.common.files import atomic_torch_save, atomic_write_bytes, atomic_write_json
from fa_marl.common.manifest import (
    CheckpointError,
    manifest_path,
    read_manifest,
    read_torch_checkpoint,
    verify_checkpoint,
)
from fa_marl.config import ROUTE_TYPES
from fa_marl.envs.world import PERSON, ROBOT

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "checkpoints" / "track_v1.pt"


def run_track_episode(
    seed: int, episode: int, person: str = DEFAULT_PERSON
) -> dict[str, np.ndarray]:
    """One episode's person track: world poses (T, 3), measured (v, w) (T, 2), route type,
    and the robot's world poses at the same steps (T, 3). ``person``: the person policy
    walking human_0 (a name of ``PERSON_POLICIES``, e.g. ``adversary``; reset with the
    episode's seed)."""
    from fa_marl.algos.people import PERSON_POLICIES
    from fa_marl.envs import FollowAheadEnv
    from fa_marl.hinn.dataset import CollectSettings, RobotDriver, episode_config

    config, scenario, driver_kind, rng = episode_config(CollectSettings(seed=seed), episode)
    env = FollowAheadEnv(config)
    human = PERSON_POLICIES.make(person, config)
    human.reset(seed=episode_seed(seed, episode))
    driver = RobotDriver(driver_kind, rng, config)
    obs, _ = env.reset(options={"scenario": scenario})
    poses, velocity, robot = [], [], []
    while True:
        now = env.world.poses()
        poses.append(now[PERSON].copy())
        robot.append(now[ROBOT].copy())
        velocity.append(np.array(env.world.velocity[PERSON], dtype=float))
        if not env.agents:
            break
        action = human.act(obs["human_0"], env if getattr(human, "privileged", False) else None)
        obs, *_ = env.step({"robot_0": driver.action(), "human_0": action})
    return {
        "poses": np.array(poses),
        "velocity": np.array(velocity),
        "robot_poses": np.array(robot),
        "route_type": ROUTE_TYPES.index(scenario.route_type),
    }


def episode_seed(seed: int, episode: int) -> int:
    """The person policy's reset seed for episode ``episode`` of collection ``seed``."""
    return seed * 1_000_003 + episode


def _collect_chunk(seed: int, first: int, count: int, path: str, person: str) -> int:
    episodes = [run_track_episode(seed, e, person) for e in range(first, first + count)]
    arrays: dict[str, Any] = {"route_type": np.array([e["route_type"] for e in episodes])}
    for i, e in enumerate(episodes):
        arrays[f"poses_{i}"], arrays[f"velocity_{i}"] = e["poses"], e["velocity"]
        arrays[f"robot_poses_{i}"] = e["robot_poses"]
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())
    return sum(len(e["poses"]) for e in episodes)


def collect_tracks(
    out: str | Path,
    episodes: int,
    seed: int = 7,
    chunk: int = 40,
    workers: int = 2,
    progress: bool = True,
    person: str = DEFAULT_PERSON,
) -> int:
    """Collect ``episodes`` tracks into ``out`` (resumable: existing chunks are kept), with
    ``person`` walking human_0 (recorded in ``out/collection.json``; a folder collected with
    another seed or person is refused). Returns the environment steps simulated in this
    call."""
    from tqdm.auto import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_collection(out, {"seed": seed, "person": person})
    jobs = []
    for first in range(0, episodes, chunk):
        last = min(first + chunk, episodes) - 1
        path = out / f"episodes_{first:06d}-{last:06d}.npz"
        jobs.append((seed, first, last - first + 1, str(path), person))
    todo = [job for job in jobs if not Path(job[3]).exists()]
    steps = 0
    done = len(jobs) - len(todo)
    with (
        tqdm(
            total=len(jobs), initial=done, desc="tracks", unit="chunk", disable=not progress
        ) as bar,
        ProcessPoolExecutor(max(1, workers), mp_context=get_context("spawn")) as pool,
    ):
        for job in [pool.submit(_collect_chunk, *job) for job in todo]:
            steps += job.result()
            bar.update()
    return steps


def _check_collection(out: Path, settings: dict[str, Any]) -> None:
    """Write ``out/collection.json`` for a new folder; refuse one collected otherwise (a
    folder from before ``collection.json`` holds the scripted person's tracks)."""
    path = out / "collection.json"
    if path.exists():
        stored = json.loads(path.read_text())
        if stored != settings:
            raise ValueError(
                f"track folder {out} was collected with {stored}, not {settings}: use "
                "another folder"
            )
        return
    if settings["person"] != DEFAULT_PERSON and any(out.glob("episodes_*.npz")):
        raise ValueError(
            f"track folder {out} holds chunks of an earlier collection without "
            f"collection.json (the scripted person's), not {settings}: use another folder"
        )
    atomic_write_json(path, settings)


def load_tracks(folder: str | Path) -> list[dict[str, Any]]:
    """Every episode of a track folder, in episode order (files of overlapping episode ranges,
    from collections with different chunk sizes, are refused)."""
    tracks, end = [], 0
    for path in sorted(Path(folder).glob("episodes_*.npz")):
        first, last = (int(n) for n in path.stem.split("_")[1].split("-"))
        if first != end:
            raise ValueError(
                f"track folder {folder}: {path.name} starts at episode {first}, expected {end} "
                "(a gap, or files of two collections with different chunk sizes)"
            )
        end = last + 1
        try:
            with np.load(path) as data:
                for i, route in enumerate(data["route_type"]):
                    track = {
                        "poses": data[f"poses_{i}"],
                        "velocity": data[f"velocity_{i}"],
                        "route_type": int(route),
                    }
                    if f"robot_poses_{i}" in data:
                        track["robot_poses"] = data[f"robot_poses_{i}"]
                    tracks.append(track)
        except (OSError, ValueError, KeyError) as err:
            raise ValueError(
                f"track chunk {path} is corrupt ({type(err).__name__}: {err}): delete it and "
                "collect again (the other chunks are kept)"
            ) from None
    if not tracks:
        raise FileNotFoundError(f"no track chunks in {folder}: run collect_tracks first")
    return tracks


def training_samples(tracks: list[dict], spec: TrackSpec, dt: float, every: int = 2):
    """Features (N, F), targets (N, J, 4) and route types (N,) of every ``every``-th step
    whose future reaches the longest horizon. A ``spec.robot_history`` model needs every
    track's ``robot_poses``."""
    horizon = spec.stride(dt) * len(spec.horizons)
    if spec.robot_history and any("robot_poses" not in t for t in tracks):
        raise ValueError(
            f"{sum('robot_poses' not in t for t in tracks)} of {len(tracks)} tracks have no "
            "robot poses (collected before they were recorded), which a robot_history model "
            "reads: collect them again into a new folder"
        )
    xs, ys, routes = [], [], []
    for t in tracks:
        index = np.arange(0, len(t["poses"]) - horizon, every)
        if not len(index):
            continue
        robot = t.get("robot_poses")
        xs.append(track_features(t["poses"], index, t["velocity"][index], spec, dt, robot))
        ys.append(track_targets(t["poses"], spec, dt, index))
        routes.append(np.full(len(index), t["route_type"]))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(routes)


def train_track_model(
    tracks: list[dict],
    dt: float,
    spec: TrackSpec | None = None,
    hidden: tuple[int, ...] = (256, 256),
    epochs: int = 30,
    batch: int = 512,
    lr: float = 1e-3,
    val_fraction: float = 0.1,
    seed: int = 0,
    progress: bool = True,
    mirror: bool = False,
) -> tuple[TrackNet, dict[str, Any]]:
    """Train on the tracks split by episode; keep the epoch with the lowest validation loss.

    ``mirror``: the net is ``symmetric``: every forward pass also forecasts the sample
    reflected across the person's heading, so each sample trains it as its reflection does
    (adding the reflected samples too would only repeat them). Returns the net (eval mode)
    and a report: the per-epoch losses and the validation position error (m) at each
    horizon, per route type, beside constant velocity's."""
    from tqdm.auto import tqdm

    spec = spec or TrackSpec()
    torch.manual_seed(seed)
    order = np.random.default_rng(seed).permutation(len(tracks))
    n_val = max(1, int(round(val_fraction * len(tracks))))
    val = [tracks[i] for i in order[:n_val]]
    train = [tracks[i] for i in order[n_val:]]
    x, y, _ = training_samples(train, spec, dt)
    xv, yv, rv = training_samples(val, spec, dt)
    x, y, xv, yv = (torch.as_tensor(a) for a in (x, y, xv, yv))
    net = TrackNet(spec, hidden, symmetric=mirror)
    net.fit_normalisation(x, y)
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    best, best_state, curve = math.inf, None, []
    bar = tqdm(range(epochs), desc="track model", unit="epoch", disable=not progress)
    for epoch in bar:
        net.train()
        perm = torch.randperm(len(x))
        total = 0.0
        for start in range(0, len(x), batch):
            idx = perm[start : start + batch]
            loss = track_loss(net(x[idx]), y[idx])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * len(idx)
        net.eval()
        with torch.no_grad():
            val_loss = float(track_loss(net(xv), yv))
        curve.append({"epoch": epoch, "train_loss": total / len(x), "val_loss": val_loss})
        bar.set_postfix(val=f"{val_loss:.4f}")
        if val_loss < best:
            best = val_loss
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
    net.load_state_dict(best_state)
    net.eval()
    with torch.no_grad():
        err, cv = pose_error(net(xv), yv), pose_error(net.cv_targets(xv), yv)
    report = {
        "train_episodes": len(train),
        "val_episodes": len(val),
        "mirror": mirror,
        "train_samples": len(x),
        "val_samples": len(xv),
        "best_val_loss": best,
        "curve": curve,
        "horizons_s": spec.horizons.tolist(),
        "val_error_m": _by_route(err.numpy(), rv),
        "val_error_cv_m": _by_route(cv.numpy(), rv),
    }
    return net, report


def _by_route(error: np.ndarray, routes: np.ndarray) -> dict[str, list[float]]:
    """Mean error per horizon, over all samples and per route type."""
    error = error.astype(float)
    out = {"all": error.mean(0).round(4).tolist()}
    for i, name in enumerate(ROUTE_TYPES):
        if (routes == i).any():
            out[name] = error[routes == i].mean(0).round(4).tolist()
    return out


def save_track_model(net: TrackNet, path: str | Path) -> None:
    """The checkpoint, written atomically (its manifest is written beside it by the caller)."""
    atomic_torch_save(
        {
            "format": CHECKPOINT_FORMAT,
            "spec": net.spec.to_dict(),
            "hidden": list(net.hidden),
            "symmetric": net.symmetric,
            "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        },
        path,
    )


def load_track_model(path: str | Path | None = None) -> TrackPredictor:
    """Load a track model (default: the shipped ``fa_marl/checkpoints/track_v1.pt``); a
    missing, unreadable or foreign file raises ``CheckpointError`` naming it, one that does
    not match the manifest beside it ``ManifestError``."""
    path = Path(path) if path is not None else DEFAULT_CHECKPOINT
    if not path.is_file():
        raise CheckpointError(
            f"track model {path} not found: train one with experiments/mcts/train_track_model.py"
        )
    if manifest_path(path).is_file():
        verify_checkpoint(path, read_manifest(manifest_path(path)))
    ckpt = read_torch_checkpoint(path, "track model")
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"track model {path} is not a {CHECKPOINT_FORMAT} checkpoint")
    try:
        symmetric = ckpt.get("symmetric", False)  # absent before track_v2
        if not isinstance(symmetric, bool):
            raise ValueError(f"its 'symmetric' must be true or false, got {symmetric!r}")
        net = TrackNet(TrackSpec(**ckpt["spec"]), tuple(ckpt["hidden"]), symmetric)
        net.load_state_dict(ckpt["state_dict"], strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"track model {path} does not load: {err}") from None
    if not all(torch.isfinite(v).all() for v in net.state_dict().values()):
        raise CheckpointError(f"track model {path} is corrupt: non-finite weights")
    net.eval()
    return TrackPredictor(net)
