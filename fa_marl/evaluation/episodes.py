"""One evaluation episode: a robot policy and a person policy on one suite scenario.

An episode is a pure function of (robot policy and its arguments, person policy and its
arguments, env config, episode spec): a fresh env and fresh policies, both reset with the
spec's seed, the episode's own scenario.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.scenario import ROUTE_STEP, Scenario
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.evaluation.metrics import EpisodeTrace, episode_metrics
from fa_marl.evaluation.suite import EpisodeSpec, scenario_digest

END_REASONS = ("obstacle_collision", "person_collision", "lost", "route_end", "time_limit")


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode.

    ``robot_poses`` and ``person_poses`` are world poses (T + 1, 3) from reset to the last
    step (x, y m; theta rad). ``end_reason`` is one of ``END_REASONS``. ``n_obstacles`` is the
    static obstacle count that actually ran (the spec's density, or an override).
    ``route_length`` is the person's route (m); ``person_obstacle_collision`` whether the
    person touched an obstacle or wall on any step (the plausibility report reads both).
    """

    spec: EpisodeSpec
    metrics: dict[str, float]
    trace: EpisodeTrace
    robot_poses: np.ndarray
    person_poses: np.ndarray
    end_reason: str
    scenario_digest: str
    n_obstacles: int
    route_length: float = 0.0
    person_obstacle_collision: bool = False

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
    person: Any = None,
    on_step: Callable[[FollowAheadEnv], None] | None = None,
) -> EpisodeResult:
    """Run one episode of ``policy`` (robot_0) and ``person`` (human_0; default
    ``ScriptedHuman``) on ``scenario``; both are reset with ``spec.seed``.

    ``env`` must have been built with ``robot_action = policy.action_mode``; it may render.
    A ``privileged`` policy or person also receives the live env in ``act``; a privileged
    policy with a ``set_person(person)`` method (the oracles) is also handed ``person``.
    ``on_step(env)`` is called after the reset and after every step (e.g. to grab frames).
    """
    person = person or ScriptedHuman(env.config)
    policy.reset(seed=spec.seed)
    person.reset(seed=spec.seed)
    observations, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
    robot_env = env if getattr(policy, "privileged", False) else None
    person_env = env if getattr(person, "privileged", False) else None
    if robot_env is not None and hasattr(policy, "set_person"):
        policy.set_person(person)  # an oracle simulates the person who really walks
    columns: dict[str, list[float]] = {k: [] for k in ("reward", "d", "b", "oc", "pc", "lost", "c")}
    poses = [env.world.poses()]
    person_hit = False
    terminated = False
    info: dict[str, float] = {}
    if on_step is not None:
        on_step(env)
    while env.agents:
        actions = {
            ROBOT_AGENT: policy.act(observations[ROBOT_AGENT], robot_env),
            HUMAN_AGENT: person.act(observations[HUMAN_AGENT], person_env),
        }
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
        person_hit = person_hit or bool(info["person_obstacle_collision"])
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
        best_distance=env.config.best_distance,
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
        n_obstacles=scenario.n_obstacles,
        route_length=(len(scenario.route) - 1) * ROUTE_STEP,
        person_obstacle_collision=person_hit,
    )
