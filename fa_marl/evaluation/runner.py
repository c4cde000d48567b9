"""Run a policy on a suite, in parallel processes, and write / read a run folder.

Each episode is a pure function of (policy name and kwargs, env config, episode spec): a fresh
env and a fresh policy (``reset(seed=spec.seed)``) per episode, the person walked by
``ScriptedHuman``, the episode's own scenario. Results are returned in suite order, so they are
identical for any number of workers.

A run folder holds ``config.json`` (env config, policy, suite and its fingerprint, code
version, seeds), ``episodes.csv`` (one row per episode), ``summary.json`` (aggregates with 95%
confidence intervals: overall, by route, by density, by placement) and PNG plots.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import datetime
import hashlib
import json
import math
import multiprocessing
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.scenario import Scenario
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.evaluation.metrics import EPISODE_KEYS, EpisodeTrace, aggregate, episode_metrics
from fa_marl.evaluation.suite import EpisodeSpec, Suite, scenario_digest, suite_scenario

SUMMARY_KEYS = (
    "return_mean",
    "return_ci95",
    "reward_per_step",
    "front_zone_frac",
    "dist_err_mean",
    "bearing_err_mean_deg",
    "obstacle_collision_rate",
    "person_collision_rate",
    "lost_rate",
    "success_rate",
    "min_clearance_mean",
    "length_mean",
)
"""Keys every aggregate in ``summary.json`` holds (with more, e.g. the other ``_ci95``)."""

RUN_FILES = ("config.json", "episodes.csv", "summary.json")
END_REASONS = ("obstacle_collision", "person_collision", "lost", "route_end", "time_limit")


class RunFolderError(ValueError):
    """A run folder that is missing, incomplete or corrupt; the message names file and problem."""


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode.

    ``robot_poses`` and ``person_poses`` are world poses (T + 1, 3) from reset to the last
    step (x, y m; theta rad). ``end_reason`` is one of ``END_REASONS``.
    """

    spec: EpisodeSpec
    metrics: dict[str, float]
    trace: EpisodeTrace
    robot_poses: np.ndarray
    person_poses: np.ndarray
    end_reason: str
    scenario_digest: str

    @property
    def index(self) -> int:
        return self.spec.index


def end_reason(info: dict[str, float], terminated: bool, config: EnvConfig) -> str:
    """Why an episode ended, from its last info."""
    if terminated:
        if info["robot_obstacle_collision"]:
            return "obstacle_collision"
        if info["person_collision"]:
            return "person_collision"
        return "lost"
    return "time_limit" if info["step"] >= config.max_steps else "route_end"


def run_episode(
    env: FollowAheadEnv,
    policy: Any,
    scenario: Scenario,
    spec: EpisodeSpec,
    human: ScriptedHuman | None = None,
    on_step: Callable[[FollowAheadEnv], None] | None = None,
) -> EpisodeResult:
    """Run one episode of ``policy`` (robot_0) and ``ScriptedHuman`` (human_0) on ``scenario``.

    ``env`` must have been built with ``robot_action = policy.action_mode``; it may render.
    ``on_step(env)`` is called after the reset and after every step (e.g. to grab frames).
    """
    human = human or ScriptedHuman(env.config)
    policy.reset(seed=spec.seed)
    observations, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
    privileged = bool(getattr(policy, "privileged", False))
    columns: dict[str, list[float]] = {k: [] for k in ("reward", "d", "b", "oc", "pc", "lost", "c")}
    poses = [env.world.poses()]
    terminated = False
    info: dict[str, float] = {}
    if on_step is not None:
        on_step(env)
    while env.agents:
        robot_action = policy.act(observations[ROBOT_AGENT], env if privileged else None)
        actions = {ROBOT_AGENT: robot_action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        observations, rewards, terms, _, infos = env.step(actions)
        info = infos[ROBOT_AGENT]
        terminated = bool(terms[ROBOT_AGENT])
        columns["reward"].append(float(rewards[ROBOT_AGENT]))
        columns["d"].append(info["distance"])
        columns["b"].append(info["bearing_deg"])
        columns["oc"].append(info["robot_obstacle_collision"])
        columns["pc"].append(info["person_collision"])
        columns["lost"].append(info["lost"])
        columns["c"].append(info["robot_clearance"])
        poses.append(env.world.poses())
        if on_step is not None:
            on_step(env)
    trace = EpisodeTrace(
        reward=columns["reward"],
        distance=columns["d"],
        bearing_deg=columns["b"],
        obstacle_collision=columns["oc"],
        person_collision=columns["pc"],
        lost=columns["lost"],
        clearance=columns["c"],
        route=spec.route_type,
        density=spec.density,
        episode_id=spec.index,
    )
    pose_array = np.array(poses)
    return EpisodeResult(
        spec=spec,
        metrics=episode_metrics(trace),
        trace=trace,
        robot_poses=pose_array[:, 0],
        person_poses=pose_array[:, 1],
        end_reason=end_reason(info, terminated, env.config),
        scenario_digest=scenario_digest(scenario),
    )


def policy_config(policy_name: str, config: EnvConfig | None = None) -> EnvConfig:
    """``config`` with ``robot_action`` set to the action mode the policy speaks."""
    from fa_marl.algos.policies import policy_class

    mode = policy_class(policy_name).action_mode
    config = config or EnvConfig()
    return config if config.robot_action == mode else config.replace(robot_action=mode)


_SOURCE_CACHE: dict[str, str] = {}


def loaded_sources() -> dict[str, str]:
    """SHA-256 of the source file of every loaded ``fa_marl`` module, by file path.

    A file is hashed when this process first sees its module loaded (close to its import
    time) and remembered; comparing these maps across the worker processes of a run tells
    whether they all ran the same code.
    """
    for name, module in list(sys.modules.items()):
        if not (name == "fa_marl" or name.startswith("fa_marl.")):
            continue
        path = getattr(module, "__file__", None)
        if path and path not in _SOURCE_CACHE and path.endswith(".py") and os.path.isfile(path):
            _SOURCE_CACHE[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return dict(_SOURCE_CACHE)


def source_digest(sources: dict[str, str] | None = None) -> str:
    """One SHA-256 (hex, 16 chars) over a ``loaded_sources()`` map: the code a run used."""
    sources = loaded_sources() if sources is None else sources
    root = Path(__file__).resolve().parent.parent
    lines = []
    for path, digest in sorted(sources.items()):
        with contextlib.suppress(ValueError):
            path = Path(path).resolve().relative_to(root).as_posix()
        lines.append(f"{path} {digest}")
    text = "\n".join(lines)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _merge_sources(merged: dict[str, str], sources: dict[str, str], conflicts: set[str]) -> None:
    for name, digest in sources.items():
        if merged.setdefault(name, digest) != digest:
            conflicts.add(name)


def _disk_sources(paths) -> dict[str, str]:
    """SHA-256 of the files as they are on disk now."""
    return {
        path: hashlib.sha256(Path(path).read_bytes()).hexdigest()
        for path in paths
        if os.path.isfile(path)
    }


def _pool_job(job) -> tuple[EpisodeResult, dict[str, str]]:
    result = _episode_job(job)
    return result, loaded_sources()


def _episode_job(job: tuple[str, dict[str, Any], dict[str, Any], EpisodeSpec]) -> EpisodeResult:
    """One episode in a worker process (top level so that "spawn" can pickle it)."""
    from fa_marl.algos.policies import make_policy

    policy_name, policy_kwargs, config_dict, spec = job
    base = EnvConfig.from_dict(config_dict)
    config, scenario = suite_scenario(spec, base)
    env = FollowAheadEnv(config)
    policy = make_policy(policy_name, config, **policy_kwargs)
    try:
        return run_episode(env, policy, scenario, spec)
    finally:
        env.close()


def evaluate(
    policy_name: str,
    suite: Suite,
    workers: int = 1,
    config: EnvConfig | None = None,
    policy_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
) -> list[EpisodeResult]:
    """Evaluate a registered policy on every episode of ``suite``, in suite order.

    ``workers`` > 1 runs episodes in that many "spawn" processes; results do not depend on it.
    ``config`` is the base env config (default ``EnvConfig()``; its scenario distribution is
    overridden per episode, ``robot_action`` is set to the policy's). Unknown policy names
    raise ``KeyError`` before any work starts. If fa_marl's source files change while the
    evaluation runs so that worker processes ran different code, ``RuntimeError`` is raised;
    a change after the code was loaded only warns (``RuntimeWarning``).
    """
    from tqdm import tqdm

    from fa_marl.algos.policies import make_policy

    config = policy_config(policy_name, config)
    policy_kwargs = dict(policy_kwargs or {})
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    make_policy(policy_name, config, **policy_kwargs)  # bad kwargs fail here, not in a worker
    config_dict = config.to_dict()
    jobs = [(policy_name, policy_kwargs, config_dict, spec) for spec in suite.episodes]
    bar = tqdm(
        total=len(jobs),
        desc=f"{policy_name} on {suite.name}",
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
    )
    results: list[EpisodeResult] = []
    sources: dict[str, str] = {}  # the code the episodes ran: file path -> SHA-256
    conflicts: set[str] = set()
    try:
        if workers == 1:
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
    if workers == 1:
        sources = loaded_sources()
    changed = [p for p, digest in _disk_sources(list(sources)).items() if sources[p] != digest]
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


# -- summaries ------------------------------------------------------------------------------
def aggregate_results(metrics_list: list[dict[str, float]]) -> dict[str, float]:
    """``metrics.aggregate`` plus ``return_ci95`` (an alias of ``return_mean_ci95``)."""
    stats = aggregate(metrics_list)
    stats["return_ci95"] = stats["return_mean_ci95"]
    return stats


def _group(results: list[EpisodeResult], label) -> dict[str, dict[str, float]]:
    groups: dict[str, list[dict[str, float]]] = {}
    for r in results:
        groups.setdefault(label(r.spec), []).append(r.metrics)
    return {key: aggregate_results(groups[key]) for key in groups}


def summarize(results: list[EpisodeResult], policy_name: str, suite: Suite) -> dict[str, Any]:
    """The ``summary.json`` dict: overall and per route / density / placement aggregates.

    Groups keep the suite's canonical order (route types, densities, placements as in
    ``fa_marl.config`` and ``DENSITIES``), not alphabetical order.
    """
    if not results:
        raise ValueError("summarize: no episode results")
    from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS
    from fa_marl.evaluation.suite import DENSITIES

    def ordered(groups, order):
        return {k: groups[k] for k in order if k in groups}

    return {
        "policy": policy_name,
        "suite": suite.name,
        "suite_version": suite.version,
        "suite_fingerprint": suite.fingerprint(),
        "episodes": len(results),
        "overall": aggregate_results([r.metrics for r in results]),
        "by_route": ordered(_group(results, lambda s: s.route_type), ROUTE_TYPES),
        "by_density": ordered(_group(results, lambda s: s.density), DENSITIES),
        "by_placement": ordered(_group(results, lambda s: s.start_placement), START_PLACEMENTS),
        "end_reasons": {
            reason: sum(r.end_reason == reason for r in results) for reason in END_REASONS
        },
    }


def _json_safe(value: Any) -> Any:
    """NaN and infinities become null (strict JSON); containers recursively."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def code_version() -> dict[str, Any]:
    """fa_marl's version and, when available, the git commit of its source tree."""
    import fa_marl

    out: dict[str, Any] = {
        "fa_marl": fa_marl.__version__,
        "source_sha256": source_digest(_disk_sources(list(loaded_sources()))),
        "git_commit": None,
        "git_dirty": None,
    }
    root = Path(fa_marl.__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            status = subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=root,
                capture_output=True,
                text=True,
                timeout=10,
            )
            if status.returncode == 0:
                out["git_dirty"] = bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def episode_rows(results: list[EpisodeResult]) -> list[dict[str, Any]]:
    """One flat dict per episode: the spec, the metrics, the end reason and the steps."""
    rows = []
    for r in results:
        row: dict[str, Any] = {
            "index": r.spec.index,
            "route": r.spec.route_type,
            "placement": r.spec.start_placement,
            "density": r.spec.density,
            "n_obstacles": r.spec.n_obstacles,
            "seed": r.spec.seed,
        }
        row.update({key: r.metrics[key] for key in EPISODE_KEYS})
        row["end_reason"] = r.end_reason
        row["scenario_digest"] = r.scenario_digest
        rows.append(row)
    return rows


def write_run(
    out_dir: str | os.PathLike,
    results: list[EpisodeResult],
    policy_name: str,
    suite: Suite,
    config: EnvConfig,
    policy_kwargs: dict[str, Any] | None = None,
    extra_config: dict[str, Any] | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """Write a run folder; returns the summary.

    Files are written into a temporary sibling folder that is renamed to ``out_dir`` at the
    end, so an interrupted run never leaves a half-written folder under the final name. An
    existing non-empty ``out_dir`` is refused (``FileExistsError``).
    """
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"run folder {out} already exists and is not empty")
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = summarize(results, policy_name, suite)
    from fa_marl.algos.policies import make_policy

    run_config = {
        "policy": policy_name,
        "policy_kwargs": dict(policy_kwargs or {}),
        "policy_description": make_policy(policy_name, config, **(policy_kwargs or {})).describe(),
        "suite": suite.name,
        "suite_version": suite.version,
        "suite_fingerprint": suite.fingerprint(),
        "suite_base_seed": suite.base_seed,
        "seed": suite.base_seed,
        "episode_seeds": "base_seed + index (scenario seed and policy reset seed)",
        "env_config": config.to_dict(),
        "code_version": code_version(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        **(extra_config or {}),
    }
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        (tmp / "config.json").write_text(
            json.dumps(_json_safe(run_config), indent=2, allow_nan=False) + "\n"
        )
        rows = episode_rows(results)
        with open(tmp / "episodes.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        if plots:
            from fa_marl.evaluation.plots import write_plots

            write_plots(tmp, summary, results, config)
        (tmp / "summary.json").write_text(
            json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n"
        )
        if out.exists():
            out.rmdir()  # empty (checked above)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def load_run(run_dir: str | os.PathLike) -> dict[str, Any]:
    """Read a run folder back: ``{"summary", "config", "episodes"}`` (episodes: list of dicts).

    Raises ``RunFolderError`` naming the folder, the file and what is wrong with it.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise RunFolderError(f"run folder {run}: not a directory")
    missing = [name for name in RUN_FILES if not (run / name).is_file()]
    if missing:
        raise RunFolderError(f"run folder {run}: missing {', '.join(missing)}")
    summary = _read_json(run, "summary.json")
    config = _read_json(run, "config.json")
    need = ("policy", "suite", "episodes", "overall", "by_route", "by_density")
    absent = [key for key in need if key not in summary]
    if absent:
        raise RunFolderError(f"run folder {run}: summary.json lacks keys {absent}")
    groups = [("overall", summary["overall"])]
    for kind in ("by_route", "by_density"):
        if not isinstance(summary[kind], dict):
            raise RunFolderError(f"run folder {run}: summary.json {kind} is not an object")
        groups += [(f"{kind}/{label}", stats) for label, stats in summary[kind].items()]
    for name, stats in groups:
        if not isinstance(stats, dict):
            raise RunFolderError(f"run folder {run}: summary.json {name} is not an object")
        lacking = [key for key in SUMMARY_KEYS if key not in stats]
        if lacking:
            raise RunFolderError(f"run folder {run}: summary.json {name} lacks keys {lacking}")
    for kind in ("overall", "by_route", "by_density", "by_placement"):
        if kind in summary:
            summary[kind] = _nulls_to_nan(summary[kind])
    try:
        with open(run / "episodes.csv", newline="") as fh:
            episodes = list(csv.DictReader(fh))
    except (OSError, csv.Error, UnicodeDecodeError) as err:
        raise RunFolderError(f"run folder {run}: episodes.csv is unreadable ({err})") from None
    if len(episodes) != summary["episodes"]:
        raise RunFolderError(
            f"run folder {run}: episodes.csv has {len(episodes)} rows but summary.json "
            f"says {summary['episodes']} episodes"
        )
    return {"summary": summary, "config": config, "episodes": episodes}


def _read_json(run: Path, name: str) -> dict[str, Any]:
    try:
        data = json.loads((run / name).read_text())
    except UnicodeDecodeError:
        raise RunFolderError(f"run folder {run}: {name} is not UTF-8 text") from None
    except json.JSONDecodeError as err:
        raise RunFolderError(f"run folder {run}: {name} is not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"run folder {run}: {name} must hold a JSON object")
    return data


def _nulls_to_nan(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _nulls_to_nan(v) for k, v in value.items()}
    return math.nan if value is None else value


# -- tables ---------------------------------------------------------------------------------
def _fmt(value: float, digits: int = 2) -> str:
    return "nan" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pm(stats: dict[str, float], key: str, digits: int = 2) -> str:
    ci = stats.get(f"{key}_ci95", math.nan)
    if ci is None or not math.isfinite(ci):
        return _fmt(stats[key], digits)
    return f"{_fmt(stats[key], digits)} ± {_fmt(ci, digits)}"


TABLE_COLUMNS = (
    ("n", lambda s: f"{int(s['episodes'])}"),
    ("return", lambda s: _pm(s, "return_mean", 1)),
    ("reward/step", lambda s: _fmt(s["reward_per_step"], 3)),
    ("front zone", lambda s: _pm(s, "front_zone_frac", 2)),
    ("dist err m", lambda s: _fmt(s["dist_err_mean"], 2)),
    ("bearing err °", lambda s: _fmt(s["bearing_err_mean_deg"], 1)),
    ("obstacle coll", lambda s: _fmt(s["obstacle_collision_rate"], 3)),
    ("person coll", lambda s: _fmt(s["person_collision_rate"], 3)),
    ("lost", lambda s: _fmt(s["lost_rate"], 3)),
    ("success", lambda s: _fmt(s["success_rate"], 3)),
    ("min clear m", lambda s: _fmt(s["min_clearance_mean"], 2)),
    ("steps", lambda s: _fmt(s["length_mean"], 0)),
)


def markdown_table(rows: list[tuple[str, dict[str, float]]], first: str = "group") -> str:
    """A GitHub-markdown table, one row per (label, aggregate)."""
    header = [first, *[name for name, _ in TABLE_COLUMNS]]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---", *["---:"] * len(TABLE_COLUMNS)]) + "|",
    ]
    for label, stats in rows:
        lines.append("| " + " | ".join([label, *[fn(stats) for _, fn in TABLE_COLUMNS]]) + " |")
    return "\n".join(lines)


def summary_table(summary: dict[str, Any]) -> str:
    """The compact results table: overall, per route type, per density (markdown)."""
    rows = [("overall", summary["overall"])]
    rows += [(f"route {k}", v) for k, v in summary["by_route"].items()]
    rows += [(f"density {k}", v) for k, v in summary["by_density"].items()]
    title = (
        f"policy {summary['policy']} on suite {summary['suite']} ({summary['episodes']} "
        "episodes; mean ± 95% CI; rates are fractions of episodes)"
    )
    return title + "\n\n" + markdown_table(rows)


def run_label(summary: dict[str, Any], config: dict[str, Any] | None = None) -> str:
    """``policy`` plus its non-default arguments, e.g. ``oracle (lookahead=0.3)``."""
    kwargs = (config or {}).get("policy_kwargs") or {}
    if not kwargs:
        return str(summary["policy"])
    args = ", ".join(f"{key}={value}" for key, value in sorted(kwargs.items()))
    return f"{summary['policy']} ({args})"


def comparison_table(summaries: list[dict[str, Any]], labels: list[str] | None = None) -> str:
    """One overall row per run (markdown), for comparing policies on the same suite."""
    labels = labels or [s["policy"] for s in summaries]
    suites = list(dict.fromkeys(s["suite"] for s in summaries))
    if len(suites) > 1:
        labels = [f"{label} on {s['suite']}" for label, s in zip(labels, summaries)]
    rows = [(label, s["overall"]) for label, s in zip(labels, summaries)]
    title = f"suite {', '.join(suites)} (mean ± 95% CI; rates are fractions of episodes)"
    return title + "\n\n" + markdown_table(rows, first="policy")


_EPISODE_LABELS = (
    ("return", "return (sum of this episode's rewards)", 2),
    ("reward_per_step", "reward per step", 3),
    ("front_zone_frac", "front-zone fraction of steps", 3),
    ("dist_err_mean", "mean distance error (vs 1.5 m), m", 3),
    ("bearing_err_mean_deg", "mean bearing error (vs 0), deg", 1),
    ("obstacle_collision", "robot-obstacle collision", 0),
    ("person_collision", "robot-person collision", 0),
    ("lost", "person lost (> 5 m)", 0),
    ("success", "success (none of the three)", 0),
    ("min_clearance", "minimum clearance, m", 3),
    ("length", "length, steps", 0),
)


def episode_table(metrics: dict[str, float], end_reason: str | None = None) -> str:
    """One episode's metrics, one per line (markdown table)."""
    lines = ["| metric | value |", "|---|---:|"]
    for key, label, digits in _EPISODE_LABELS:
        lines.append(f"| {label} | {_fmt(metrics[key], digits)} |")
    if end_reason is not None:
        lines.append(f"| ended by | {end_reason} |")
    return "\n".join(lines)


def timestamp() -> str:
    return time.strftime("%Y%m%d-%H%M%S")
