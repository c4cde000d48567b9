"""Run a robot policy (and a person policy) on every episode of a suite, in processes.

Each episode is a pure function of (policies and their arguments, env config and overrides,
episode spec): a fresh env and fresh policies per episode (``fa_marl.evaluation.episodes``).
Results come back in suite order, so they are identical for any number of workers.

A policy (robot or person) may be given as a registered name or ``module:Class`` (see
``fa_marl.algos.registry``), as a class or factory ``f(config, **kwargs)``, or as a ready
instance (deep-copied for every episode). With ``workers > 1`` episodes run in "spawn"
processes: factories and instances must then be picklable (module-level), and a script that
calls ``evaluate`` needs the ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import concurrent.futures
import copy
import multiprocessing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fa_marl.algos.people import DEFAULT_PERSON, PERSON_POLICIES
from fa_marl.algos.policies import ROBOT_POLICIES
from fa_marl.algos.registry import check_arguments, source_info
from fa_marl.common.provenance import disk_sources, loaded_sources
from fa_marl.common.ray_backend import check_backend, ray_map
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import FollowAheadEnv
from fa_marl.evaluation.episodes import EpisodeResult, run_episode
from fa_marl.evaluation.suite import EpisodeSpec, Suite, suite_scenario


@dataclass(frozen=True)
class Setup:
    """Who plays and under which conditions: everything an episode needs besides its spec.

    ``policy``/``person``: a registered name, ``module:Class``, a class or factory
    ``f(config, **kwargs)``, or an instance. The robot's action mode is read from the class's
    (or factory's, or instance's) ``action_mode``; a factory without one runs in
    ``base_config.robot_action``. ``env_overrides``: dotted config fields applied to every
    episode on top of the suite's (``EnvConfig.with_overrides``).
    """

    policy: Any
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    person: Any = DEFAULT_PERSON
    person_kwargs: dict[str, Any] = field(default_factory=dict)
    env_overrides: dict[str, Any] = field(default_factory=dict)
    base_config: EnvConfig = field(default_factory=EnvConfig)

    @property
    def policy_label(self) -> str:
        return _label(self.policy)

    @property
    def person_label(self) -> str:
        return _label(self.person)

    def policy_type(self) -> type:
        return _resolve(ROBOT_POLICIES, self.policy)

    def config(self) -> EnvConfig:
        """The base config with the policy's action mode and the overrides (no suite spec)."""
        mode = getattr(self.policy_type(), "action_mode", self.base_config.robot_action)
        config = self.base_config
        if config.robot_action != mode:
            config = config.replace(robot_action=mode)
        return config.with_overrides(self.env_overrides) if self.env_overrides else config

    def episode_config(self, spec: EpisodeSpec):
        """(config, scenario) of one suite episode under this setup."""
        return suite_scenario(spec, self.config(), self.env_overrides)

    def make_policy(self, config: EnvConfig):
        return _build(ROBOT_POLICIES, self.policy, config, self.policy_kwargs)

    def make_person(self, config: EnvConfig):
        return _build(PERSON_POLICIES, self.person, config, self.person_kwargs)

    def check(self) -> None:
        """Build both policies once in this process, so bad names or arguments fail here
        (``KeyError``, ``PolicyArgumentError``/``ValueError``/``TypeError``) before any worker
        starts."""
        config = self.config()
        self.make_policy(config)
        self.make_person(config)

    def describe(self) -> dict[str, Any]:
        """What identifies the policies: name, arguments, code, and their ``describe()``."""
        config = self.config()
        return {
            "policy": self.policy_label,
            "policy_kwargs": dict(self.policy_kwargs),
            "policy_source": source_info(self.policy_type()),
            "policy_description": _description(self.make_policy(config)),
            "person": self.person_label,
            "person_kwargs": dict(self.person_kwargs),
            "person_source": source_info(_resolve(PERSON_POLICIES, self.person)),
            "person_description": _description(self.make_person(config)),
            "env_overrides": dict(self.env_overrides),
        }


def _description(policy: Any) -> dict[str, Any]:
    """``policy.describe()``; a policy without one (the method is optional) gives ``{}``."""
    describe = getattr(policy, "describe", None)
    return describe() if callable(describe) else {}


def _label(obj: Any) -> str:
    if isinstance(obj, str):
        return obj
    cls = obj if isinstance(obj, type) else type(obj)
    if not isinstance(obj, type) and callable(obj) and not hasattr(obj, "act"):
        cls = obj  # a factory function
    name = getattr(cls, "name", None)
    return name if isinstance(name, str) else f"{cls.__module__}:{cls.__qualname__}"


def _resolve(registry, obj: Any) -> type:
    if isinstance(obj, str):
        return registry.resolve(obj)
    if isinstance(obj, type):
        return obj
    return type(obj) if hasattr(obj, "act") else obj


def _build(registry, obj: Any, config: EnvConfig, kwargs: dict[str, Any]):
    if isinstance(obj, str):
        return registry.make(obj, config, **kwargs)
    if hasattr(obj, "act") and not isinstance(obj, type):
        return copy.deepcopy(obj)  # an instance: a fresh copy per episode
    if isinstance(obj, type):
        check_arguments(obj, kwargs, _label(obj))
    return obj(config, **kwargs)


def _episode_job(job: tuple[Setup, EpisodeSpec]) -> EpisodeResult:
    """One episode (top level so that "spawn" can pickle it)."""
    setup, spec = job
    config, scenario = setup.episode_config(spec)
    env = FollowAheadEnv(config)
    try:
        policy, person = setup.make_policy(config), setup.make_person(config)
        return run_episode(env, policy, scenario, spec, person)
    finally:
        env.close()


def _pool_job(job) -> tuple[EpisodeResult, dict[str, str]]:
    return _episode_job(job), loaded_sources()


def evaluate(
    setup: Setup | Any,
    suite: Suite,
    workers: int = 1,
    progress: bool = True,
    backend: str = "local",
    ray_address: str | None = None,
    **setup_fields: Any,
) -> list[EpisodeResult]:
    """Evaluate on every episode of ``suite``, in suite order.

    ``setup`` is a ``Setup``, or a robot policy (name, class, factory or instance) with the
    other ``Setup`` fields as keywords (``policy_kwargs``, ``person``, ``env_overrides``, ...).
    ``workers`` > 1 runs episodes in that many "spawn" processes; results do not depend on it.
    ``backend="ray"`` runs them as Ray tasks instead (``fa_marl.common.ray_backend``: a local
    Ray with ``workers`` CPUs, or the cluster at ``ray_address`` / ``RAY_ADDRESS``), with the
    same results; a worker that dies has its episodes retried.
    Bad names or arguments raise before any work starts. If fa_marl's source files change
    while the evaluation runs so that worker processes ran different code, ``RuntimeError``
    is raised; a change after the code was loaded only warns (``RuntimeWarning``).
    """
    from tqdm import tqdm

    if not isinstance(setup, Setup):
        setup = Setup(setup, **setup_fields)
    elif setup_fields:
        raise TypeError("evaluate: pass either a Setup or its fields, not both")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    check_backend(backend)
    setup.check()
    jobs = [(setup, spec) for spec in suite.episodes]
    bar = tqdm(
        total=len(jobs),
        desc=f"{setup.policy_label} on {suite.name}",
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
    )
    results: list[EpisodeResult] = []
    sources: dict[str, str] = {}  # the code the episodes ran: file path -> SHA-256
    conflicts: set[str] = set()
    try:
        if backend == "ray":
            for result, worker_sources in ray_map(
                _pool_job, jobs, workers, ray_address, on_result=lambda _: bar.update()
            ):
                results.append(result)
                _merge_sources(sources, worker_sources, conflicts)
        elif workers == 1:
            for job in jobs:
                results.append(_episode_job(job))
                bar.update()
        else:
            context = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
                futures = [pool.submit(_pool_job, job) for job in jobs]
                for future in concurrent.futures.as_completed(futures):
                    result, worker_sources = future.result()
                    results.append(result)
                    _merge_sources(sources, worker_sources, conflicts)
                    bar.update()
    finally:
        bar.close()
    if conflicts:
        raise RuntimeError(
            "fa_marl source files changed while the evaluation ran, so its worker processes "
            f"ran different code ({', '.join(sorted(Path(c).name for c in conflicts))}); "
            "run it again"
        )
    if workers == 1 and backend == "local":
        sources = loaded_sources()
    changed = [p for p, digest in disk_sources(list(sources)).items() if sources[p] != digest]
    if changed:
        warnings.warn(
            "fa_marl source files changed on disk since the evaluation's code was loaded "
            f"({', '.join(sorted(Path(c).name for c in changed))}); the code version "
            "recorded for this run may not be the code that ran",
            RuntimeWarning,
            stacklevel=2,
        )
    results.sort(key=lambda r: r.index)
    return results


def _merge_sources(merged: dict[str, str], sources: dict[str, str], conflicts: set[str]) -> None:
    for name, digest in sources.items():
        if merged.setdefault(name, digest) != digest:
            conflicts.add(name)
