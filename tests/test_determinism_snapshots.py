"""Same seed, config and actions: the same whole episode, in any process; snapshots replay."""

import multiprocessing as mp

import numpy as np
import pytest

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from tests.helpers import run_episode

CONFIG = EnvConfig(
    robot_action="goal", scenario=ScenarioConfig(n_obstacles=(6, 6), n_moving_obstacles=2)
)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2))


def _episode_digest(seed: int) -> bytes:
    poses, rewards, _ = run_episode(CONFIG, seed, _actions(150))
    return poses.tobytes() + rewards.tobytes()


def test_whole_episode_repeats_exactly():
    a = run_episode(CONFIG, 11, _actions(150))
    b = run_episode(CONFIG, 11, _actions(150))
    assert len(a[0]) > 20
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2]


def test_different_seeds_differ():
    a = run_episode(CONFIG, 1, _actions(30))
    b = run_episode(CONFIG, 2, _actions(30))
    assert not np.array_equal(a[0][:5], b[0][:5])


def test_same_trajectory_in_a_spawned_worker():
    with mp.get_context("spawn").Pool(1) as pool:
        remote = pool.map(_episode_digest, [7])[0]
    assert remote == _episode_digest(7)


def test_reset_seed_stream_is_reproducible():
    env_a, env_b = FollowAheadEnv(CONFIG), FollowAheadEnv(CONFIG)
    env_a.reset(seed=3)
    env_b.reset(seed=3)
    for _ in range(3):
        env_a.reset()
        env_b.reset()
        np.testing.assert_array_equal(env_a.scenario.route, env_b.scenario.route)


def _continue(env, human, observations, actions):
    poses = []
    for action in actions:
        if not env.agents:
            break
        observations, *_ = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
        poses.append(env.world.poses())
    return np.array(poses)


def test_snapshot_round_trip_reproduces_the_continuation():
    env = FollowAheadEnv(CONFIG.replace(terminate_on_lost=False))
    human = ScriptedHuman(env.config)
    observations, _ = env.reset(seed=21)
    observations = _continue_to(env, human, observations, 40)
    snapshot = env.get_state()
    saved_obs = {k: v.copy() for k, v in observations.items()}
    actions = _actions(80, seed=5)
    first = _continue(env, human, observations, actions)
    env.set_state(snapshot)
    second = _continue(env, human, saved_obs, actions)
    env.set_state(snapshot)  # a snapshot can be restored again
    third = _continue(env, human, saved_obs, actions)
    assert len(first) == 80
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, third)


def _continue_to(env, human, observations, steps):
    for action in _actions(steps, seed=9):
        observations, *_ = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
    return observations


def test_snapshot_restores_observation_state_and_counters():
    env = FollowAheadEnv(CONFIG)
    env.reset(seed=4)
    snapshot = env.get_state()
    state_before = env.state()
    for _ in range(10):
        env.step({ROBOT_AGENT: np.array([0.5, 0.2]), HUMAN_AGENT: np.array([0.5, 0.0])})
    assert env.steps == 10
    env.set_state(snapshot)
    assert env.steps == 0
    np.testing.assert_array_equal(env.state(), state_before)


def test_set_state_rejects_foreign_objects():
    env = FollowAheadEnv(CONFIG)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not a FollowAheadEnv snapshot"):
        env.set_state({"world": None})
