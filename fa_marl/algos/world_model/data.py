"""Real rollouts for V and M: collection (in worker processes) and the episode file.

An episode is robot_0's observations o_0..o_T, actions a_0..a_{T-1}, rewards r_0..r_{T-1}
and whether it ended by termination (a collision or a lost person) rather than by the time
limit or the route's end. Each episode's scenario and behaviour noise come from its own seed,
so a collection is the same whatever the number of workers.

``Episodes.save`` writes one ``.npz`` atomically; ``Episodes.load`` checks it (format, shapes,
finite values) and names what is wrong.
"""

from __future__ import annotations

import multiprocessing
import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.common.files import atomic_write_with
from fa_marl.common.ray_backend import RayExecutor, check_backend

FORMAT = "fa_marl.world_model.episodes/1"


class EpisodeFileError(RuntimeError):
    """An episode file that cannot be read or does not hold episodes; names the problem."""


@dataclass
class Episodes:
    """A list of episodes (numpy arrays, float32 observations)."""

    observations: list[np.ndarray]  #: [T+1, O] each
    actions: list[np.ndarray]  #: [T, A]
    rewards: list[np.ndarray]  #: [T]
    terminated: list[bool]
    behaviours: list[str]
    seeds: list[int]

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def steps(self) -> int:
        """Real env steps in the collection."""
        return int(sum(len(a) for a in self.actions))

    def returns(self) -> np.ndarray:
        return np.array([float(r.sum()) for r in self.rewards])

    def subset(self, index: Sequence[int]) -> Episodes:
        return Episodes(
            [self.observations[i] for i in index],
            [self.actions[i] for i in index],
            [self.rewards[i] for i in index],
            [self.terminated[i] for i in index],
            [self.behaviours[i] for i in index],
            [self.seeds[i] for i in index],
        )

    def split(self, validation_fraction: float, seed: int) -> tuple[Episodes, Episodes]:
        """(train, validation) by whole episodes, drawn with ``seed``; at least one each."""
        n = len(self)
        if n < 2:
            raise ValueError(f"need at least 2 episodes to split, got {n}")
        order = np.random.default_rng(seed).permutation(n)
        k = min(n - 1, max(1, round(n * validation_fraction)))
        return self.subset(sorted(order[k:])), self.subset(sorted(order[:k]))

    def save(self, path: str | os.PathLike) -> None:
        lengths = np.array([len(a) for a in self.actions], dtype=np.int64)

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez_compressed(
                    fh,
                    format=np.array(FORMAT),
                    lengths=lengths,
                    observations=np.concatenate(self.observations).astype(np.float32),
                    actions=np.concatenate(self.actions).astype(np.float32),
                    rewards=np.concatenate(self.rewards).astype(np.float32),
                    terminated=np.array(self.terminated, dtype=bool),
                    behaviours=np.array(self.behaviours),
                    seeds=np.array(self.seeds, dtype=np.int64),
                )

        atomic_write_with(path, write)

    @classmethod
    def load(cls, path: str | os.PathLike, observation_size: int | None = None) -> Episodes:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError) as err:
            raise EpisodeFileError(f"episode file {path} cannot be read: {err}") from None
        if str(arrays.get("format", "")) != FORMAT:
            raise EpisodeFileError(f"{path} is not a World Model episode file ({FORMAT})")
        lengths = arrays["lengths"]
        n, steps = len(lengths), int(lengths.sum())
        obs, act, rew = arrays["observations"], arrays["actions"], arrays["rewards"]
        problems = []
        if len(obs) != steps + n:
            problems.append(f"{len(obs)} observations for {steps} steps in {n} episodes")
        if len(act) != steps or len(rew) != steps:
            problems.append(f"{len(act)} actions and {len(rew)} rewards for {steps} steps")
        if observation_size is not None and obs.ndim == 2 and obs.shape[1] != observation_size:
            problems.append(
                f"observations have {obs.shape[1]} values, the env gives {observation_size}"
            )
        for name, a in (("observations", obs), ("actions", act), ("rewards", rew)):
            if not np.isfinite(a).all():
                problems.append(f"{name} hold NaN or infinite values")
        if problems:
            raise EpisodeFileError(f"episode file {path} is corrupt: {'; '.join(problems)}")
        o_cuts = np.cumsum(lengths + 1)[:-1]
        a_cuts = np.cumsum(lengths)[:-1]
        return cls(
            list(np.split(obs, o_cuts)),
            list(np.split(act, a_cuts)),
            list(np.split(rew, a_cuts)),
            [bool(t) for t in arrays["terminated"]],
            [str(b) for b in arrays["behaviours"]],
            [int(s) for s in arrays["seeds"]],
        )


def concatenate(parts: Sequence[Episodes]) -> Episodes:
    """The episodes of ``parts``, in order, as one ``Episodes``."""
    return Episodes(*(sum((getattr(p, f.name) for p in parts), []) for f in fields(Episodes)))


def episode_seed(seed: int, round_index: int, index: int) -> int:
    """The scenario seed of one collected episode (a pure function: resume needs it)."""
    return 2_000_003 * (seed + 1) + 100_003 * round_index + index


# -- collection --------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One episode to run: its scenario seed, how the robot acts, and noise."""

    seed: int
    behaviour: str
    action_noise: float = 0.0
    hold_steps: int = 10
    random_box: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    """``(low, high)`` of the random goals, action units (None: the whole [-1, 1])."""


_WORKER: dict[str, Any] = {}


class CountingEnv:
    """The worker's env, counting its ``reset`` calls (what the no-reset-mid-rollout
    check reads)."""

    def __init__(self, env) -> None:
        self.env = env
        self.resets = 0

    def reset(self, **kwargs):
        self.resets += 1
        return self.env.reset(**kwargs)

    def step(self, action):
        return self.env.step(action)


def _init_worker(env_config_dict: dict, payload: dict | None) -> None:
    import torch

    from fa_marl.config import EnvConfig
    from fa_marl.envs.robot_only import RobotOnlyEnv

    torch.set_num_threads(1)
    config = EnvConfig.from_dict(env_config_dict)
    _WORKER["config"] = config
    _WORKER["env"] = CountingEnv(RobotOnlyEnv(config))
    _WORKER["agent"] = None
    if payload is not None:
        from fa_marl.algos.world_model.agent import WorldModelAgent, parts_from_payload

        vae, m, shape, params = parts_from_payload(payload)
        _WORKER["agent"] = WorldModelAgent(config, vae, m, shape, params)


def run_job(job: Job, params=None) -> dict[str, Any]:
    """Run one whole episode in this worker's env (``_init_worker`` first); ``params``
    replaces the agent's controller parameters (a CMA-ES candidate). Returns the arrays and
    ``resets``, the env resets the job made (1 when the episode ran whole)."""
    from fa_marl.algos.policies import heuristic_action

    config, env, agent = _WORKER["config"], _WORKER["env"], _WORKER["agent"]
    rng = np.random.default_rng([job.seed, 17])
    resets_before = env.resets
    obs, _ = env.reset(seed=job.seed)
    if agent is not None:
        if params is not None:
            import torch

            agent.params = torch.as_tensor(np.asarray(params), dtype=torch.float32)
        agent.reset()
    observations, actions, rewards = [obs], [], []
    held = None
    terminated = truncated = False
    step = 0
    while not (terminated or truncated):
        if job.behaviour == "random":
            if step % job.hold_steps == 0:
                if job.random_box is None:
                    held = rng.uniform(-1.0, 1.0, 2)
                else:
                    held = rng.uniform(job.random_box[0], job.random_box[1])
            action = held
        elif job.behaviour == "noisy-heuristic":
            base = heuristic_action(config, config.best_distance)
            action = np.clip(base + rng.normal(0.0, job.action_noise, 2), -1.0, 1.0)
        elif job.behaviour == "controller":
            if agent is None:
                raise ValueError("the controller behaviour needs a World Model payload")
            noise = rng.normal(0.0, job.action_noise, 2) if job.action_noise > 0 else None
            action = agent.act(obs, perturb=noise)
        else:
            raise ValueError(f"unknown behaviour {job.behaviour!r}")
        action = np.asarray(action, dtype=np.float32)  # the env is sent what is recorded
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        step += 1
    return {
        "observations": np.asarray(observations, dtype=np.float32),
        "actions": np.asarray(actions, dtype=np.float32),
        "rewards": np.asarray(rewards, dtype=np.float32),
        "terminated": bool(terminated),
        "behaviour": job.behaviour,
        "seed": job.seed,
        "resets": env.resets - resets_before,
    }


def _run_job_star(args):
    return run_job(*args)


def run_jobs(
    env_config,
    jobs: Sequence[Job],
    *,
    payload: dict | None = None,
    params: Sequence[Any] | None = None,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    backend: str = "local",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """Run ``jobs`` (in order) in ``workers`` processes ("spawn"; 1: in this process), or as
    Ray tasks (``backend="ray"``: ``workers`` CPUs of a local Ray, or the cluster at
    ``ray_address``); ``params[i]`` is job i's controller parameters (or None). Results are
    in job order and depend on neither ``workers`` nor the backend."""
    check_backend(backend)
    config_dict = env_config.to_dict()
    args = [(job, None if params is None else params[i]) for i, job in enumerate(jobs)]
    if backend == "ray":
        return _run_jobs_on_ray(config_dict, args, payload, workers, ray_address, progress)
    results = []
    if workers <= 1:
        saved = dict(_WORKER)
        try:
            import torch

            threads = torch.get_num_threads()
            _init_worker(config_dict, payload)
            torch.set_num_threads(threads)
            for a in args:
                results.append(run_job(*a))
                if progress:
                    progress(1)
        finally:
            _WORKER.clear()
            _WORKER.update(saved)
        return results
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(config_dict, payload)) as pool:
        for result in pool.imap(_run_job_star, args):
            results.append(result)
            if progress:
                progress(1)
    return results


def _ray_job(config_dict: dict, payload: dict | None, key: str, job: Job, param):
    """One job in a Ray worker, which sets itself up once per ``run_jobs`` call (``key``)."""
    if _WORKER.get("key") != key:
        _init_worker(config_dict, payload)
        _WORKER["key"] = key
    return run_job(job, param)


def _run_jobs_on_ray(config_dict, args, payload, workers, address, progress):
    key = uuid.uuid4().hex
    with RayExecutor(workers, address) as pool:
        shared = pool.put(payload)  # once in the object store, not once per task
        futures = [pool.submit(_ray_job, config_dict, shared, key, *a) for a in args]
        results = []
        for future in futures:
            results.append(future.result())
            if progress:
                progress(1)
    return results


def to_episodes(results: Sequence[dict[str, Any]]) -> Episodes:
    return Episodes(
        [r["observations"] for r in results],
        [r["actions"] for r in results],
        [r["rewards"] for r in results],
        [r["terminated"] for r in results],
        [r["behaviour"] for r in results],
        [r["seed"] for r in results],
    )
