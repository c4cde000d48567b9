"""Snapshots restore everything: after ``set_state`` the continuation equals the original one
field by field (observation slices by name, infos, rewards, flags, pose histories, previous
action), in both action modes. A snapshot that skips the histories, the previous action, the
route progress or the step counter fails here."""

from __future__ import annotations

import numpy as np
import pytest

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ScriptedHuman, parallel_env

CONFIG = dict(
    scenario=ScenarioConfig(n_obstacles=(5, 5), n_moving_obstacles=1),
    terminate_on_lost=False,
)


def _actions(mode: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if mode == "goal":
        return np.array([0.3, 0.0]) + rng.normal(0, 0.3, (n, 2))
    return np.array([0.5, 0.0]) + rng.normal(0, 0.5, (n, 2))


def _record(env, human, observations, actions):
    """Everything observable of a continuation, step by step."""
    out = []
    for action in actions:
        if not env.agents:
            break
        observations, rewards, terms, truncs, infos = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
        out.append(
            dict(
                observations={a: o.copy() for a, o in observations.items()},
                rewards=dict(rewards),
                terms=dict(terms),
                truncs=dict(truncs),
                infos={a: dict(i) for a, i in infos.items()},
                poses=env.world.poses().copy(),
                history=env.history.copy(),
                history_times=env.history_times.copy(),
                prev_action=env.prev_action.copy(),
                state=env.state().copy(),
                steps=env.steps,
                agents=list(env.agents),
            )
        )
    return out


def _assert_same(env, a, b):
    assert len(a) == len(b) > 0
    robot_slices = env.robot_layout.slices
    human_slices = env.human_layout.slices
    for step, (x, y) in enumerate(zip(a, b)):
        for name, sl in robot_slices.items():
            np.testing.assert_array_equal(
                x["observations"][ROBOT_AGENT][sl],
                y["observations"][ROBOT_AGENT][sl],
                err_msg=f"robot_0 {name} differs at step {step}",
            )
        for name, sl in human_slices.items():
            np.testing.assert_array_equal(
                x["observations"][HUMAN_AGENT][sl],
                y["observations"][HUMAN_AGENT][sl],
                err_msg=f"human_0 {name} differs at step {step}",
            )
        for key in ("rewards", "terms", "truncs", "infos", "steps", "agents"):
            assert x[key] == y[key], f"{key} differs at step {step}"
        for key in ("poses", "history", "history_times", "prev_action", "state"):
            np.testing.assert_array_equal(x[key], y[key], err_msg=f"{key} at step {step}")


@pytest.mark.parametrize(("mode", "seed"), [("goal", 3), ("velocity", 4)])
@pytest.mark.parametrize("history_dt", [0.1, 0.3])
def test_restore_reproduces_the_continuation_field_by_field(mode, seed, history_dt):
    config = EnvConfig(robot_action=mode, history_dt=history_dt, **CONFIG)
    env = parallel_env(config)
    human = ScriptedHuman(config)
    actions = _actions(mode, 45, seed)
    observations, _ = env.reset(seed=seed)
    # somewhere mid-episode, histories full
    obs = _record(env, human, observations, actions[:20])[-1]["observations"]
    snap = env.get_state()
    at_snapshot = dict(
        history=env.history.copy(),
        history_times=env.history_times.copy(),
        prev_action=env.prev_action.copy(),
        steps=env.steps,
        route_index=env.route_index,
        last_info=env.last_info,
        last_rewards=env.last_rewards,
        state=env.state().copy(),
        lidar=env.lidar_ranges.copy(),
        goal=None if env.robot_goal_world is None else env.robot_goal_world.copy(),
    )
    first = _record(env, human, obs, actions[20:])
    env.set_state(snap)
    # Right after the restore, every piece of episode state is the snapshot's again.
    np.testing.assert_array_equal(env.history, at_snapshot["history"])
    np.testing.assert_array_equal(env.history_times, at_snapshot["history_times"])
    np.testing.assert_array_equal(env.prev_action, at_snapshot["prev_action"])
    np.testing.assert_array_equal(env.state(), at_snapshot["state"])
    np.testing.assert_array_equal(env.lidar_ranges, at_snapshot["lidar"])
    assert env.steps == at_snapshot["steps"] == 20
    assert env.route_index == at_snapshot["route_index"]
    assert env.last_info == at_snapshot["last_info"]
    assert env.last_rewards == at_snapshot["last_rewards"]
    if mode == "goal":
        np.testing.assert_array_equal(env.robot_goal_world, at_snapshot["goal"])
    second = _record(env, human, obs, actions[20:])
    _assert_same(env, first, second)
    # The snapshot stays valid: a second restore replays it again.
    env.set_state(snap)
    third = _record(env, human, obs, actions[20:])
    _assert_same(env, first, third)


def test_restore_after_the_episode_ended_revives_it():
    config = EnvConfig(max_steps=12)
    env = parallel_env(config)
    env.reset(seed=1)
    act = {ROBOT_AGENT: np.array([0.2, 0.1]), HUMAN_AGENT: np.array([0.5, 0.0])}
    for _ in range(5):
        env.step(act)
    snap = env.get_state()
    while env.agents:
        env.step(act)
    assert env.steps == 12
    env.set_state(snap)
    assert env.agents == [ROBOT_AGENT, HUMAN_AGENT] and env.steps == 5
    for _ in range(6):
        env.step(act)
    _, _, _, truncs, _ = env.step(act)
    assert truncs[ROBOT_AGENT] and env.steps == 12


def test_restore_into_another_env_of_the_same_config():
    config = EnvConfig(robot_action="goal", **CONFIG)
    a, b = parallel_env(config), parallel_env(config)
    a.reset(seed=8)
    b.reset(seed=99)  # a different episode, overwritten by the restore
    act = {ROBOT_AGENT: np.array([0.3, 0.05]), HUMAN_AGENT: np.array([0.7, 0.1])}
    for _ in range(13):
        a.step(act)
    b.set_state(a.get_state())
    for _ in range(10):
        out_a, out_b = a.step(act), b.step(act)
        for x, y in zip(out_a, out_b):
            if isinstance(next(iter(x.values())), np.ndarray):
                for k in x:
                    np.testing.assert_array_equal(x[k], y[k])
            else:
                assert x == y
    np.testing.assert_array_equal(a.history, b.history)
    # the seed stream is part of the snapshot: the next unseeded resets agree
    a.reset()
    b.reset()
    np.testing.assert_array_equal(a.scenario.route, b.scenario.route)
