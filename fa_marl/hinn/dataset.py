"""The HINN dataset: scripted people walking among obstacles beside a robot driven by a mix of
policies, recorded as (person features, future person poses) pairs.

Layout of a dataset directory ``OUT``::

    OUT/collect.json          the collection settings (seed, shard size, env config, code
                              version); a resumed run must match them
    OUT/shards/shard_00000.npz  completed shards (``shard_episodes`` episodes each), written
                              to a temp file and renamed into place, so a shard is either
                              complete or absent
    OUT/dataset-<token>/      the merged dataset: a memory-mapped ``TensorDict`` with
                              sub-TensorDicts ``train``, ``val``, ``test`` (split by episode)
    OUT/metadata.json         written last and atomically; names the live ``dataset-<token>``
                              directory. Without it the dataset is incomplete.

Episode ``e`` is a pure function of ``(seed, e)``: its route type is ``ROUTE_TYPES[e % 5]``
(all five equally often), its obstacle layout, person speed, robot start and robot driver are
drawn from ``SeedSequence([seed, e])``. Shard ``k`` holds episodes ``k*E .. k*E+E-1``. The
final dataset is the shortest prefix of shards with at least the requested number of samples,
so an interrupted-then-resumed collection equals an uninterrupted one exactly.

Episodes never end on collisions or on losing the person (the person's data continues); they
end when the person reaches the route's end or after ``max_steps``. Samples within 2 s
(the longest horizon) of an episode's end have no full future and are dropped.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import shutil
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.common.files import atomic_write_bytes, atomic_write_json, file_sha256, to_jsonable
from fa_marl.common.provenance import code_version
from fa_marl.common.ray_backend import RayExecutor, check_backend
from fa_marl.config import ROUTE_TYPES, ConfigError, EnvConfig
from fa_marl.hinn.features import (
    NEAR_OBSTACLE_DISTANCE,
    TARGET_NAMES,
    FeatureSpec,
    person_clearance,
    person_features,
    target_array,
)

FORMAT = "fa_marl.hinn.dataset/1"
DRIVERS = ("heuristic", "noisy_heuristic", "random_goals")
SPLITS = ("train", "val", "test")
#: per-sample fields of the dataset, with their trailing shape ("F" features, "H" horizons)
FIELDS = {
    "features": ("F",),
    "target": ("H", 4),
    "v": (),
    "w": (),
    "route_type": (),
    "near_obstacle": (),
    "clearance": (),
    "episode": (),
    "step": (),
    "driver": (),
}


class DatasetError(RuntimeError):
    """A missing, incomplete, corrupt or mismatched HINN dataset; the message says which."""


@dataclass(frozen=True)
class CollectSettings:
    """Everything that decides a dataset's content (the sample count aside)."""

    seed: int = 0
    shard_episodes: int = 8  #: episodes per shard (the unit of resumption)
    max_steps: int = 450  #: per-episode time limit (a 15 m route takes ~300 steps at 0.5 m/s)
    driver_weights: tuple[float, ...] = (0.3, 0.4, 0.3)  #: P(heuristic, noisy, random goals)
    obstacle_ranges: tuple[tuple[int, int], ...] = ((0, 4), (4, 10), (8, 12))
    moving_choices: tuple[int, ...] = (0, 0, 1, 2)  #: moving cylinders, drawn uniformly
    person_speed: tuple[float, float] = (0.4, 0.6)  #: cruise speed range, m/s
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    features: FeatureSpec = field(default_factory=FeatureSpec)

    def __post_init__(self) -> None:
        if self.shard_episodes < 1:
            raise ConfigError(f"shard_episodes must be >= 1, got {self.shard_episodes}")
        if len(self.driver_weights) != len(DRIVERS) or min(self.driver_weights) < 0:
            raise ConfigError(f"driver_weights must be {len(DRIVERS)} values >= 0")
        if not (0 < self.val_fraction < 1 and 0 < self.test_fraction < 1):
            raise ConfigError("val_fraction and test_fraction must lie in (0, 1)")
        if self.val_fraction + self.test_fraction >= 1:
            raise ConfigError("val_fraction + test_fraction must be < 1")

    def to_dict(self) -> dict[str, Any]:
        d = to_jsonable(dataclasses.asdict(self))
        d["features"] = self.features.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CollectSettings:
        d = dict(d)
        d["features"] = FeatureSpec.from_dict(d["features"])
        d["driver_weights"] = tuple(d["driver_weights"])
        d["obstacle_ranges"] = tuple(tuple(r) for r in d["obstacle_ranges"])
        d["moving_choices"] = tuple(d["moving_choices"])
        d["person_speed"] = tuple(d["person_speed"])
        return cls(**d)

    def base_config(self) -> EnvConfig:
        """The env config shared by all episodes (scenario fields vary per episode)."""
        return EnvConfig(
            robot_action="goal",
            max_steps=self.max_steps,
            terminate_on_person_collision=False,
            terminate_on_obstacle_collision=False,
            terminate_on_lost=False,
        )


# -- robot drivers ----------------------------------------------------------------------
class RobotDriver:
    """The robot's goal (person frame, m) each step: one of ``DRIVERS``, drawn per episode.

    heuristic: a fixed offset ahead (1.0-2.2 m) and beside (+-0.5 m) the person;
    noisy_heuristic: 1.5 m ahead plus Ornstein-Uhlenbeck noise (1 m stationary std, 2 s
    correlation time); random_goals: uniform points in [-3.5, 3.5]^2, each held 1-4 s.
    """

    def __init__(self, kind: str, rng: np.random.Generator, config: EnvConfig) -> None:
        self.kind, self.rng, self.config = kind, rng, config
        self.offset = np.array([rng.uniform(1.0, 2.2), rng.uniform(-0.5, 0.5)])
        if kind == "noisy_heuristic":
            self.offset = np.array([config.best_distance, 0.0])
        self.noise = rng.normal(0.0, 1.0, 2)
        self.hold = 0

    def goal(self) -> np.ndarray:
        dt = self.config.dt
        if self.kind == "heuristic":
            return self.offset
        if self.kind == "noisy_heuristic":
            theta, sigma = 0.5, 1.0
            step = self.rng.normal(0.0, 1.0, 2) * sigma * math.sqrt(2 * theta * dt)
            self.noise = self.noise - theta * self.noise * dt + step
            return self.offset + self.noise
        if self.hold <= 0:
            self.offset = self.rng.uniform(-3.5, 3.5, 2)
            self.hold = int(self.rng.uniform(1.0, 4.0) / dt)
        self.hold -= 1
        return self.offset

    def action(self) -> np.ndarray:
        return np.clip(self.goal() / self.config.goal_range, -1.0, 1.0)


# -- episodes and shards ----------------------------------------------------------------
def episode_config(settings: CollectSettings, episode: int):
    """(env config, scenario, driver kind, rng) of one episode: a pure function of
    ``(settings.seed, episode)``."""
    from fa_marl.envs.scenario import generate_scenario

    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, episode]))
    base = settings.base_config()
    route_type = ROUTE_TYPES[episode % len(ROUTE_TYPES)]
    lo, hi = settings.obstacle_ranges[rng.integers(len(settings.obstacle_ranges))]
    scenario_cfg = dataclasses.replace(
        base.scenario,
        route_type=route_type,
        n_obstacles=(int(lo), int(hi)),
        n_moving_obstacles=int(rng.choice(settings.moving_choices)),
        person_speed=float(rng.uniform(*settings.person_speed)),
    )
    config = base.replace(scenario=scenario_cfg)
    weights = np.asarray(settings.driver_weights, float)
    driver = DRIVERS[rng.choice(len(DRIVERS), p=weights / weights.sum())]
    for _ in range(20):
        try:
            scenario = generate_scenario(config, int(rng.integers(2**31)))
            break
        except ConfigError:
            continue
    else:  # pragma: no cover - the default ranges always fit
        raise ConfigError(f"episode {episode}: no scenario fits after 20 tries")
    return config, scenario, driver, rng


def run_episode(settings: CollectSettings, episode: int) -> dict[str, np.ndarray]:
    """Simulate one episode; its samples as arrays keyed like ``FIELDS``."""
    from fa_marl.envs import FollowAheadEnv, ScriptedHuman

    config, scenario, driver_kind, rng = episode_config(settings, episode)
    env = FollowAheadEnv(config)
    human = ScriptedHuman(config)
    driver = RobotDriver(driver_kind, rng, config)
    obs, _ = env.reset(options={"scenario": scenario})
    spec = settings.features
    feats, traj, clear = [], [], []
    while True:
        feats.append(person_features(env, spec))
        traj.append(env.world.poses()[1].copy())
        clear.append(person_clearance(env))
        if not env.agents:
            break
        obs, *_ = env.step({"robot_0": driver.action(), "human_0": human(obs["human_0"])})
    target = target_array(np.array(traj), spec.horizons, config.dt)
    n = len(target)
    features = np.array(feats[:n], dtype=np.float32).reshape(n, spec.n_features)
    clearance = np.array(clear[:n], dtype=np.float32)
    return {
        "features": features,
        "target": target,
        "v": features[:, 0].copy(),
        "w": features[:, 1].copy(),
        "route_type": np.full(n, ROUTE_TYPES.index(scenario.route_type), np.int64),
        "near_obstacle": clearance < NEAR_OBSTACLE_DISTANCE,
        "clearance": clearance,
        "episode": np.full(n, episode, np.int64),
        "step": np.arange(n, dtype=np.int64),
        "driver": np.full(n, DRIVERS.index(driver_kind), np.int64),
    }


def shard_path(shards_dir: Path, index: int) -> Path:
    return Path(shards_dir) / f"shard_{index:05d}.npz"


def collect_shard(settings_dict: dict, index: int, shards_dir: str) -> tuple[int, int]:
    """Run shard ``index``'s episodes and write the shard atomically; (index, samples)."""
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="fa_marl.envs.planner")
    t0 = time.process_time()
    settings = CollectSettings.from_dict(settings_dict)
    first = index * settings.shard_episodes
    parts = [run_episode(settings, e) for e in range(first, first + settings.shard_episodes)]
    arrays = {key: np.concatenate([p[key] for p in parts]) for key in FIELDS}
    buffer = io.BytesIO()
    np.savez(buffer, _cpu_s=np.float64(time.process_time() - t0), **arrays)
    atomic_write_bytes(shard_path(Path(shards_dir), index), buffer.getvalue())
    return index, len(arrays["episode"])


def read_shard(path: Path, settings: CollectSettings) -> dict[str, np.ndarray]:
    """A shard's arrays; a damaged or foreign file raises DatasetError."""
    try:
        with np.load(path) as data:
            arrays = {key: data[key] for key in FIELDS}
    except Exception as err:  # noqa: BLE001 - any failure means the shard is unusable
        raise DatasetError(f"shard {path} is corrupt: {err}") from None
    _check_arrays(arrays, settings.features, str(path))
    return arrays


def _check_arrays(arrays: dict, spec: FeatureSpec, where: str) -> int:
    n = len(arrays["episode"])
    sizes = {"F": spec.n_features, "H": len(spec.horizons)}
    for key, shape in FIELDS.items():
        if key not in arrays:
            raise DatasetError(f"{where} is corrupt: field {key!r} is missing")
        want = (n, *(sizes.get(s, s) for s in shape))
        got = tuple(arrays[key].shape)
        if got != want:
            raise DatasetError(f"{where} is corrupt: field {key!r} has shape {got}, want {want}")
    return n


# -- collection -------------------------------------------------------------------------
def collect(
    out: str | os.PathLike,
    samples: int,
    workers: int = 1,
    settings: CollectSettings | None = None,
    max_new_shards: int | None = None,
    overwrite: bool = False,
    progress: bool = True,
    command: str | None = None,
    backend: str = "local",
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Collect (or resume collecting) a dataset of at least ``samples`` samples into ``out``.

    Args:
        out: the dataset directory (created).
        samples: the minimum number of samples; whole shards are kept.
        workers: processes (spawn); 1 runs in this process.
        settings: the content settings (default ``CollectSettings()``); a resumed run must
            use the same ones (else DatasetError).
        max_new_shards: stop after writing this many new shards without merging (to
            simulate an interruption; the next call resumes).
        overwrite: delete a previous collection in ``out`` first.
        command: the command line, recorded in the metadata.
        backend: ``"local"`` (processes here) or ``"ray"`` (shards as Ray tasks, ``workers``
            at a time, on a local Ray or the cluster at ``ray_address`` / ``RAY_ADDRESS``;
            a shard whose worker dies is redone). Shards, and so the dataset, are the same.

    Returns a summary dict: ``complete`` (False if stopped by ``max_new_shards``), counts,
    ``new_shards``, ``wall_s``.
    """
    t0 = time.perf_counter()
    settings = settings or CollectSettings()
    check_backend(backend)
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    out = Path(out)
    if overwrite:
        remove_dataset(out)
    out.mkdir(parents=True, exist_ok=True)
    shards_dir = out / "shards"
    shards_dir.mkdir(exist_ok=True)
    _lock_settings(out, settings)
    meta = _read_metadata(out)
    if meta is not None and meta.get("request", {}).get("samples") == samples:
        return {"complete": True, "already_complete": True, **meta["counts"], "wall_s": 0.0}

    for tmp in shards_dir.glob(".*.tmp"):  # a crash mid-write leaves these; never read them
        tmp.unlink(missing_ok=True)
    counts: dict[int, int] = {}
    for path in sorted(shards_dir.glob("shard_*.npz")):
        index = int(path.stem.split("_")[1])
        try:
            counts[index] = len(read_shard(path, settings)["episode"])
        except DatasetError:
            path.unlink()  # redo it
    new_shards = 0
    bar = _progress_bar(samples, progress)
    bar.update(min(_prefix_total(counts, samples)[1], samples))

    def expected_total(running: set[int]) -> float:
        """The gap-free prefix's total once the running shards finish (estimated)."""
        per_shard = np.mean(list(counts.values())) if counts else 250 * settings.shard_episodes
        total, i = 0.0, 0
        while total < samples:
            if i in counts:
                total += counts[i]
            elif i in running:
                total += per_shard
            else:
                break
            i += 1
        return total

    def next_index(running: set[int]) -> int:
        i = 0
        while i in counts or i in running:
            i += 1
        return i

    def record(index: int, n: int) -> None:
        nonlocal new_shards
        before = _prefix_total(counts, samples)[1]
        counts[index] = n
        new_shards += 1
        bar.update(max(0, min(_prefix_total(counts, samples)[1], samples) - min(before, samples)))

    stopped = False
    settings_dict = settings.to_dict()
    if workers <= 1 and backend == "local":
        while _prefix_total(counts, samples)[1] < samples:
            if max_new_shards is not None and new_shards >= max_new_shards:
                stopped = True
                break
            record(*collect_shard(settings_dict, next_index(set()), str(shards_dir)))
    else:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        if backend == "ray":
            executor = RayExecutor(workers, ray_address)
        else:
            executor = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
        with executor as pool:
            running: dict[Any, int] = {}
            try:
                while True:
                    while len(running) < workers and expected_total(set(running.values())) < (
                        samples
                    ):
                        if max_new_shards is not None and new_shards + len(running) >= (
                            max_new_shards
                        ):
                            break
                        i = next_index(set(running.values()))
                        running[pool.submit(collect_shard, settings_dict, i, str(shards_dir))] = i
                    if not running:
                        break
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in done:
                        running.pop(fut)
                        record(*fut.result())
                stopped = _prefix_total(counts, samples)[1] < samples
            except BaseException:
                for fut in running:
                    fut.cancel()
                raise
    bar.close()
    if stopped:
        k, total = _prefix_total(counts, samples)
        return {
            "complete": False,
            "new_shards": new_shards,
            "shards": len(counts),
            "total": total,
            "wall_s": time.perf_counter() - t0,
        }
    summary = _merge(out, settings, counts, samples, time.perf_counter() - t0, command)
    summary.update(complete=True, new_shards=new_shards, wall_s=time.perf_counter() - t0)
    return summary


def _prefix_total(counts: dict[int, int], samples: int) -> tuple[int, int]:
    """(K, total): the shortest run of shards 0..K-1 holding >= samples, or the longest
    gap-free prefix when there are not enough yet."""
    total, k = 0, 0
    while k in counts and total < samples:
        total += counts[k]
        k += 1
    return k, total


def _progress_bar(total: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="sample", desc="collect", disable=not enabled)


def _lock_settings(out: Path, settings: CollectSettings) -> None:
    lock = out / "collect.json"
    mine = {"format": FORMAT, "settings": settings.to_dict()}
    if lock.exists():
        try:
            theirs = json.loads(lock.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise DatasetError(
                f"{lock} is corrupt ({err}); use --overwrite to start over"
            ) from None
        if theirs.get("format") != FORMAT or theirs.get("settings") != mine["settings"]:
            raise DatasetError(
                f"{out} holds a collection with different settings "
                f"({theirs.get('settings')}); use another --out or --overwrite"
            )
        then = theirs.get("code_version", {}).get("sim_source_sha256")
        now = code_version()["sim_source_sha256"]
        if then != now:
            raise DatasetError(
                f"the simulator or feature code changed since the collection in {out} started "
                f"(source hash {then} -> {now}): its shards would not match new ones; use "
                "--overwrite to start over"
            )
        return
    mine["env_config"] = to_jsonable(settings.base_config().to_dict())
    mine["code_version"] = code_version()
    atomic_write_json(lock, mine)


def split_episodes(episodes: np.ndarray, settings: CollectSettings) -> dict[str, list[int]]:
    """Assign whole episodes to train/val/test with a seeded permutation."""
    episodes = np.unique(episodes)
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 7919]))
    order = rng.permutation(episodes)
    n = len(order)
    n_val = max(1, round(settings.val_fraction * n)) if n >= 3 else 0
    n_test = max(1, round(settings.test_fraction * n)) if n >= 3 else 0
    return {
        "val": sorted(order[:n_val].tolist()),
        "test": sorted(order[n_val : n_val + n_test].tolist()),
        "train": sorted(order[n_val + n_test :].tolist()),
    }


def _merge(out: Path, settings, counts: dict, samples: int, collect_wall_s: float, command):
    import torch
    from tensordict import TensorDict

    k, total = _prefix_total(counts, samples)
    parts = [read_shard(shard_path(out / "shards", i), settings) for i in range(k)]
    arrays = {key: np.concatenate([p[key] for p in parts]) for key in FIELDS}
    splits = split_episodes(arrays["episode"], settings)
    tds = {}
    for name in SPLITS:
        mask = np.isin(arrays["episode"], splits[name])
        fields = {key: torch.from_numpy(np.ascontiguousarray(a[mask])) for key, a in arrays.items()}
        tds[name] = TensorDict(fields, batch_size=[int(mask.sum())])
    token = f"dataset-{k:05d}-{time.time_ns()}"
    TensorDict(tds, batch_size=[]).memmap_(prefix=str(out / token), num_threads=0)
    files = {
        str(f.relative_to(out / token)): {"bytes": f.stat().st_size, "sha256": file_sha256(f)}
        for f in sorted((out / token).rglob("*.memmap"))
    }
    per_route = {
        name: {r: int((tds[name]["route_type"] == i).sum()) for i, r in enumerate(ROUTE_TYPES)}
        for name in SPLITS
    }
    cpu_s = 0.0
    for i in range(k):
        with np.load(shard_path(out / "shards", i)) as data:
            cpu_s += float(data["_cpu_s"]) if "_cpu_s" in data else float("nan")
    counts_out = {
        "total": total,
        **{name: int(tds[name].batch_size[0]) for name in SPLITS},
        "episodes": int(k * settings.shard_episodes),
        "shards": k,
        "near_obstacle_fraction": float(arrays["near_obstacle"].mean()),
    }
    meta = {
        "format": FORMAT,
        "complete": True,
        "dataset_dir": token,
        "request": {"samples": samples, "command": command},
        "settings": settings.to_dict(),
        "env_config": to_jsonable(settings.base_config().to_dict()),
        "code_version": code_version(),
        "feature_names": settings.features.names,
        "target_names": list(TARGET_NAMES),
        "horizons_s": list(settings.features.horizons),
        "route_types": list(ROUTE_TYPES),
        "drivers": list(DRIVERS),
        "near_obstacle_distance_m": NEAR_OBSTACLE_DISTANCE,
        "counts": counts_out,
        "per_route_counts": per_route,
        "split_episodes": splits,
        "files": files,
        "collect_wall_s": round(collect_wall_s, 1),  # of the run that merged (resumes: last)
        "shard_cpu_s_total": round(cpu_s, 1),  # CPU time of all kept shards' simulations
        "created_unix": time.time(),
    }
    atomic_write_json(out / "metadata.json", meta)
    for old in out.glob("dataset-*"):  # the previous merge, now unreferenced
        if old.name != token:
            shutil.rmtree(old, ignore_errors=True)
    return dict(counts_out)


def remove_dataset(out: Path) -> None:
    """Delete what ``collect`` writes in ``out`` (and nothing else)."""
    out = Path(out)
    for name in ("metadata.json", "collect.json"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "shards", ignore_errors=True)
    for old in out.glob("dataset-*"):
        shutil.rmtree(old, ignore_errors=True)


# -- loading ----------------------------------------------------------------------------
@dataclass
class HinnDataset:
    """A loaded dataset: memory-mapped ``TensorDict`` splits and the metadata."""

    train: Any
    val: Any
    test: Any
    metadata: dict
    path: Path

    @property
    def spec(self) -> FeatureSpec:
        return FeatureSpec.from_dict(self.metadata["settings"]["features"])

    def split(self, name: str):
        if name not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {name!r}")
        return getattr(self, name)


def _read_metadata(out: Path) -> dict | None:
    path = out / "metadata.json"
    if not path.exists():
        return None
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DatasetError(f"dataset metadata {path} is corrupt: {err}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not meta.get("complete"):
        raise DatasetError(f"{path} is not a complete {FORMAT} dataset")
    return meta


def load_dataset(path: str | os.PathLike, verify: bool = True) -> HinnDataset:
    """Open a dataset written by ``collect``; anything missing or damaged raises DatasetError
    with what to do about it.

    Every memory-mapped file's size is checked against the metadata before it is opened
    (tensordict would silently zero-fill a truncated file) and, with ``verify``, its sha256.
    """
    from tensordict import TensorDict

    path = Path(path)
    if not path.is_dir():
        raise DatasetError(
            f"no HINN dataset at {path}: collect one with `fa-marl collect --out {path}`"
        )
    meta = _read_metadata(path)
    if meta is None:
        hint = (
            "its collection did not finish (interrupted?); rerun the same `fa-marl collect` "
            "command to resume"
            if (path / "collect.json").exists()
            else f"collect one with `fa-marl collect --out {path}`"
        )
        raise DatasetError(f"{path} is not a complete HINN dataset (no metadata.json): {hint}")
    root_dir = path / str(meta.get("dataset_dir"))
    for rel, info in meta.get("files", {}).items():
        f = root_dir / rel
        if not f.is_file():
            raise DatasetError(f"dataset {path} is corrupt: {f} is missing")
        if f.stat().st_size != info["bytes"]:
            raise DatasetError(
                f"dataset {path} is corrupt: {f} has {f.stat().st_size} bytes, expected "
                f"{info['bytes']} (truncated?)"
            )
        if verify and file_sha256(f) != info["sha256"]:
            raise DatasetError(f"dataset {path} is corrupt: {f} fails its sha256 check")
    try:
        settings = CollectSettings.from_dict(meta["settings"])
        if not meta.get("files"):
            raise ValueError("metadata lists no data files")
        root = TensorDict.load_memmap(str(root_dir))
        splits = {name: root[name] for name in SPLITS}
    except Exception as err:  # noqa: BLE001 - any failure here means a damaged dataset
        raise DatasetError(f"dataset {path} is corrupt: {type(err).__name__}: {err}") from None
    for name, td in splits.items():
        arrays = {key: td.get(key, None) for key in FIELDS}
        missing = [key for key, value in arrays.items() if value is None]
        if missing:
            raise DatasetError(f"dataset {path} is corrupt: split {name} lacks {missing}")
        n = _check_arrays(arrays, settings.features, f"dataset {path} split {name}")
        if n != meta["counts"][name]:
            raise DatasetError(
                f"dataset {path} is corrupt: split {name} has {n} samples, metadata says "
                f"{meta['counts'][name]}"
            )
    return HinnDataset(splits["train"], splits["val"], splits["test"], meta, path)
