"""Throughput of the environment and the navigation stack (``fa-marl bench``).

Every figure is env-steps per second of one process (one step = both agents), measured as
the best of ``--repeats`` timed runs, with the reference measured in the same run: the same
env casting its lidar ray by ray with pymunk's ``segment_query_first``. Timings on a shared
machine vary by +-10-20%: compare the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.algos.policies import heuristic_action
from fa_marl.common.files import atomic_write_json
from fa_marl.common.provenance import code_version
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman


def _endless(config: EnvConfig) -> EnvConfig:
    """No episode end, so that a timed run never pays for resets."""
    return config.replace(
        max_steps=10**9,
        terminate_on_obstacle_collision=False,
        terminate_on_person_collision=False,
        terminate_on_lost=False,
        truncate_on_route_end=False,
    )


def bench_config(box_fraction: float = 0.5, **changes) -> EnvConfig:
    """2 agents, 64 rays each, 10 static obstacles (half of them boxes by default)."""
    scenario = ScenarioConfig(n_obstacles=(10, 10), box_fraction=box_fraction)
    return _endless(EnvConfig(scenario=scenario, **changes))


def time_velocity_steps(config: EnvConfig, steps: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s of ``step`` with random velocity actions for both agents."""
    env = FollowAheadEnv(config)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = [
        {ROBOT_AGENT: a, HUMAN_AGENT: b}
        for a, b in zip(rng.uniform(-1, 1, (steps, 2)), rng.uniform(-1, 1, (steps, 2)))
    ]

    def run():
        for action in actions:
            env.step(action)

    return steps / _best_time(run, repeats)


def time_planning_steps(config: EnvConfig, steps: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s with a goal-mode robot (heuristic goal) and the scripted person: both
    agents run the navigation stack every step. Whole episodes, resets included."""
    env = FollowAheadEnv(config.replace(robot_action="goal"))
    human = ScriptedHuman(env.config)
    goal = heuristic_action(env.config, env.config.best_distance)
    rng = np.random.default_rng(seed)

    def run():
        observations, _ = env.reset(seed=int(rng.integers(2**31)))
        for _ in range(steps):
            actions = {ROBOT_AGENT: goal, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
            observations = env.step(actions)[0]
            if not env.agents:
                observations, _ = env.reset(seed=int(rng.integers(2**31)))

    return steps / _best_time(run, repeats)


def _best_time(fn: Callable[[], None], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


@dataclass(frozen=True)
class Figure:
    """One measured figure: a stable ``name`` (the JSON key), a human label, value and unit."""

    name: str
    label: str
    value: float
    unit: str


BENCHMARKS: dict[str, Callable[[int, int], list[Figure]]] = {}
"""Benchmark groups by name (``--only NAME``); each returns its figures."""

BENCHMARK_MODULES = (
    "fa_marl.evaluation.scale_bench",
    "fa_marl.evaluation.anchors",
    "fa_marl.algos.td3.bench",
    "fa_marl.algos.mcts.bench",
    "fa_marl.algos.world_model.bench",
    "fa_marl.algos.adversary.bench",
)
"""Modules that add groups with ``register_benchmark`` (imported by ``main``)."""


def register_benchmark(name: str):
    """Decorator: add a group ``fn(steps, repeats) -> list[Figure]`` to ``fa-marl bench``."""

    def decorate(fn):
        BENCHMARKS[name] = fn
        return fn

    return decorate


@register_benchmark("single")
def bench_single(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """Velocity actions, one env: analytic lidar vs pymunk ray by ray, boxes and cylinders."""
    figures = []
    for suffix, label, fraction in (("", "half boxes", 0.5), ("_cylinders", "cylinders", 0.0)):
        analytic = time_velocity_steps(bench_config(fraction), steps, repeats)
        reference = time_velocity_steps(
            bench_config(fraction, lidar_backend="pymunk"), max(steps // 4, 100), repeats
        )
        figures += [
            Figure(
                f"single_velocity{suffix}_steps_per_s",
                f"velocity actions, 10 obstacles ({label}), analytic lidar",
                analytic,
                "env-steps/s",
            ),
            Figure(
                f"reference_pymunk_lidar{suffix}_steps_per_s",
                f"velocity actions, 10 obstacles ({label}), pymunk ray-by-ray reference",
                reference,
                "env-steps/s",
            ),
            Figure(
                f"lidar_speedup{suffix}",
                f"  speed-up over the reference ({label})",
                analytic / reference,
                "x",
            ),
        ]
    return figures


@register_benchmark("planning")
def bench_planning(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """Goal-mode robot and scripted person, both running the navigation stack every step."""
    scenario = ScenarioConfig(n_obstacles=(10, 10))
    planning = time_planning_steps(EnvConfig(scenario=scenario), max(steps // 4, 100), repeats)
    return [
        Figure(
            "single_planning_steps_per_s",
            "goal-mode robot + scripted person (both plan every step)",
            planning,
            "env-steps/s",
        )
    ]


def machine_info() -> dict[str, Any]:
    """What the figures were measured on."""
    import pymunk
    import torch

    return {
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pymunk": pymunk.version,
        "torch": torch.__version__,
        "fa_marl": code_version(),
    }


def write_json(path: str | os.PathLike, figures: list[Figure], groups: list[str]) -> None:
    """Write (or update: figures of other groups are kept) the JSON file of figures."""
    path = Path(path)
    data: dict[str, Any] = {"figures": {}, "units": {}, "labels": {}}
    if path.is_file():
        try:
            data.update(json.loads(path.read_text()))
        except json.JSONDecodeError as err:
            raise SystemExit(
                f"fa-marl bench: {path} is not a benchmark JSON file ({err})"
            ) from None
    for fig in figures:
        data["figures"][fig.name] = fig.value
        data["units"][fig.name] = fig.unit
        data["labels"][fig.name] = fig.label.strip()
    data["machine"] = machine_info()
    data.setdefault("runs", []).append(
        {"groups": groups, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    )
    atomic_write_json(path, data)


def main(argv: list[str] | None = None) -> int:
    import importlib

    for module in BENCHMARK_MODULES:
        importlib.import_module(module)
    parser = argparse.ArgumentParser(
        prog="fa-marl bench",
        description="Throughput figures (one process), each with its reference measured in "
        "the same run: "
        + "; ".join(f"{k}: {fn.__doc__.splitlines()[0]}" for k, fn in BENCHMARKS.items()),
    )
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs; the best counts")
    parser.add_argument(
        "--only",
        action="append",
        choices=sorted(BENCHMARKS),
        default=None,
        help="run only this group (repeatable; default: all)",
    )
    parser.add_argument(
        "--json",
        default=None,
        metavar="FILE",
        help="also write every figure under its stable name to FILE (JSON; figures of "
        "groups not run are kept), with the machine it ran on",
    )
    args = parser.parse_args(argv)
    if args.steps < 10 or args.repeats < 1:
        parser.error("--steps must be >= 10 and --repeats >= 1")
    groups = args.only or list(BENCHMARKS)
    machine = machine_info()
    print(
        f"fa-marl bench on {machine['cpu']} ({machine['cpu_count']} CPUs), python "
        f"{machine['python']}, numpy {machine['numpy']}, torch {machine['torch']}"
    )
    figures: list[Figure] = []
    for group in groups:
        for fig in BENCHMARKS[group](args.steps, args.repeats):
            figures.append(fig)
            print(f"{fig.label:<70} {fig.value:>10.1f} {fig.unit:<12} {fig.name}")
    if args.json:
        write_json(args.json, figures, groups)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
