"""The scale benchmarks of ``fa-marl bench``: ``batched`` (env-steps/s of
``BatchedFollowAheadEnv`` by batch size), ``collection`` (TorchRL's Collector on the single
and the batched env) and ``backends`` (one suite's wall time on local workers and on Ray).

The ``batched`` workloads are the single env's (``fa_marl.benchmark``): 2 agents x 64
rays, 10 static obstacles (half boxes), no episode end; velocity actions drawn at random, or the
heuristic's goal for the robot and the scripted person, both planning every step (the
first ``WALKING_STEPS`` of an episode, while the people walk). The single env's figures are
measured in the same run as the reference.
"""

from __future__ import annotations

import time

import numpy as np

from fa_marl.algos.policies import heuristic_action
from fa_marl.benchmark import (
    Figure,
    _best_time,
    bench_config,
    register_benchmark,
    time_velocity_steps,
)
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.batched import BatchedFollowAheadEnv
from fa_marl.envs.follow_ahead import FollowAheadEnv
from fa_marl.envs.scripted_human import ScriptedHuman

BATCH_SIZES = (1, 16, 64, 256, 1024)


def time_batched_velocity(n_envs: int, env_steps: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s of the batched env with random velocity actions for both agents."""
    env = BatchedFollowAheadEnv(bench_config(), n_envs)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    calls = max(env_steps // n_envs, 5)
    actions = rng.uniform(-1, 1, (calls, 2, n_envs, 2))

    def run():
        for robot, human in actions:
            env.step(robot, human)

    return calls * n_envs / _best_time(run, repeats)


WALKING_STEPS = 100
"""Steps timed per episode in the planning workloads (10 s from a reset, not timed): every
scripted person still walks then. The bench's endless episodes let a person stand at its
route's end after about 30 s, where its planner has nothing to do and the robot's goal stops
moving; timing that stretch made the figures depend on how long each N ran (N = 16 measured
over 500 steps: about 10k steps/s, over its first 100: about 2k)."""


def _planning_agents(n_envs: int | None):
    """(env, scripted person, robot goal) of the planning workload: the heuristic's goal for
    a goal-mode robot, the scripted person; the batched env with ``n_envs``, else the single."""
    config = bench_config(robot_action="goal")
    env = FollowAheadEnv(config) if n_envs is None else BatchedFollowAheadEnv(config, n_envs)
    goal = heuristic_action(config, config.best_distance)
    return env, ScriptedHuman(config), goal if n_envs is None else np.tile(goal, (n_envs, 1))


def time_batched_planning(n_envs: int, repeats: int, seed: int = 0) -> float:
    """Env-steps/s with goal-mode robots (the heuristic's goal) and scripted people, every
    agent running the navigation stack every step: ``WALKING_STEPS`` calls from a reset."""
    env, human, goal = _planning_agents(n_envs)

    def run() -> float:
        observations, _ = env.reset(seed=seed)
        start = time.perf_counter()
        for _ in range(WALKING_STEPS):
            observations = env.step(goal, human.act_batch(observations[HUMAN_AGENT]))[0]
        return time.perf_counter() - start

    return WALKING_STEPS * n_envs / min(run() for _ in range(repeats))


def time_single_planning(episodes: int, repeats: int) -> float:
    """The same workload on the single env (the reference): ``episodes`` episodes of
    ``WALKING_STEPS`` steps, each from a reset (not timed)."""
    env, human, goal = _planning_agents(None)

    def run() -> float:
        elapsed = 0.0
        for episode in range(episodes):
            observations, _ = env.reset(seed=episode)
            start = time.perf_counter()
            for _ in range(WALKING_STEPS):
                actions = {ROBOT_AGENT: goal, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
                observations = env.step(actions)[0]
            elapsed += time.perf_counter() - start
        return elapsed

    return episodes * WALKING_STEPS / min(run() for _ in range(repeats))


@register_benchmark("batched")
def bench_batched(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """Batched env by N (velocity; both planning), beside the single env, one process."""
    figures = []
    single = time_velocity_steps(bench_config(), steps, repeats)
    velocity = {n: time_batched_velocity(n, 4 * steps, repeats) for n in BATCH_SIZES}
    for n, rate in velocity.items():
        figures.append(
            Figure(
                f"batched_velocity_steps_per_s_n{n}",
                f"batched, velocity actions, N = {n}",
                rate,
                "env-steps/s",
            )
        )
    best_n = max(velocity, key=velocity.get)
    figures += [
        Figure(
            "batched_velocity_steps_per_s_best",
            f"batched, velocity actions, best N ({best_n})",
            velocity[best_n],
            "env-steps/s",
        ),
        Figure(
            "reference_single_velocity_steps_per_s",
            "single env, velocity actions (reference)",
            single,
            "env-steps/s",
        ),
        Figure(
            "batched_velocity_speedup_n64",
            "  batched N = 64 over the single env",
            velocity[64] / single,
            "x",
        ),
    ]
    planning_single = time_single_planning(max(steps // (4 * WALKING_STEPS), 1), repeats)
    planning = {n: time_batched_planning(n, repeats) for n in (16, 64, 256)}
    figures += [
        Figure(
            f"batched_planning_steps_per_s_n{n}",
            f"batched, both agents planning, N = {n}",
            rate,
            "env-steps/s",
        )
        for n, rate in planning.items()
    ]
    figures += [
        Figure(
            "reference_single_planning_steps_per_s",
            "single env, both agents planning (reference)",
            planning_single,
            "env-steps/s",
        ),
        Figure(
            "batched_planning_speedup_n64",
            "  batched N = 64 over the single env",
            planning[64] / planning_single,
            "x",
        ),
    ]
    return figures


def collector_frames_per_s(collector) -> float:
    """Frames/s of one pass over a TorchRL collector (shut down after it)."""
    start, got = time.perf_counter(), 0
    for batch in collector:
        got += batch.numel()
    collector.shutdown()
    return got / (time.perf_counter() - start)


def time_collector(num_envs: int, frames: int, robot_action: str) -> float:
    """Frames/s of TorchRL's ``Collector`` with TD3's exploring actor, on TD3's single env
    (``num_envs`` = 1) or on ``num_envs`` batched envs (the frames TD3's learner would get)."""
    import torch
    from torchrl.collectors import Collector

    from fa_marl.algos.td3 import factories as F
    from fa_marl.algos.td3.config import TD3Config

    env_config = bench_config(robot_action=robot_action)
    cfg = TD3Config(frames_per_batch=num_envs * 10, eval_interval=num_envs * 10)
    torch.manual_seed(0)
    _, _, explore = F.make_agent(cfg, env_config)
    env = F.make_env(env_config) if num_envs == 1 else F.make_batched_env(env_config, num_envs)
    env.set_seed(0)
    collector = Collector(
        env,
        explore,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=frames,
        auto_register_policy_transforms=False,  # TD3's MLP actor needs no InitTracker
    )
    return collector_frames_per_s(collector)


@register_benchmark("collection")
def bench_collection(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """TorchRL Collector frames/s with TD3's actor: the single env vs 16 batched envs."""
    figures = []
    for mode in ("goal", "velocity"):
        frames = steps if mode == "velocity" else steps // 2
        single = max(time_collector(1, frames, mode) for _ in range(repeats))
        batched = max(time_collector(16, 4 * frames, mode) for _ in range(repeats))
        figures += [
            Figure(
                f"collector_single_{mode}_frames_per_s",
                f"Collector + TD3 actor, single env, {mode} actions",
                single,
                "frames/s",
            ),
            Figure(
                f"collector_batched16_{mode}_frames_per_s",
                f"Collector + TD3 actor, 16 batched envs, {mode} actions",
                batched,
                "frames/s",
            ),
            Figure(
                f"collector_batched16_{mode}_speedup",
                "  batched over single",
                batched / single,
                "x",
            ),
        ]
    return figures


SUITE = "smoke"


def _wall(**kwargs) -> tuple[float, list]:
    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    start = time.perf_counter()
    results = evaluate("heuristic", get_suite(SUITE), progress=False, **kwargs)
    return time.perf_counter() - start, [r.metrics for r in results]


@register_benchmark("backends")
def bench_backends(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """Suite wall time (heuristic on smoke): 1 and 2 local workers, and Ray with 2 CPUs."""
    one, reference = min((_wall(workers=1) for _ in range(repeats)), key=lambda x: x[0])
    two, metrics_two = min((_wall(workers=2) for _ in range(repeats)), key=lambda x: x[0])
    figures = [
        Figure("suite_wall_s_local_1", f"{SUITE} suite, 1 local worker", one, "s"),
        Figure("suite_wall_s_local_2", f"{SUITE} suite, 2 local workers", two, "s"),
    ]
    try:
        ray_wall, metrics_ray = _wall(workers=2, backend="ray")
    except RuntimeError as err:  # Ray not installed: say so, measure the rest
        print(f"backends: Ray skipped ({err})")
        return figures
    if metrics_ray != reference or metrics_two != reference:
        raise RuntimeError("the backends gave different results: a bug, not a timing")
    figures.append(
        Figure(
            "suite_wall_s_ray_2", f"{SUITE} suite, Ray (2 CPUs, start-up included)", ray_wall, "s"
        )
    )
    return figures
