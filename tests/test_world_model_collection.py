"""One real episode of the World Model's data collection (``data.run_job``), checked against
the same episode stepped again here in a fresh env with the recorded actions, and each
behaviour's actions against what it is documented to do: random goals held over the whole
[-1, 1], the heuristic's goal plus independent Gaussian noise clipped to [-1, 1], C plus
noise. Statistical checks use fixed seeds and bounds of several standard errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from fa_marl.algos.policies import heuristic_action
from fa_marl.algos.world_model.agent import WorldModelAgent, to_payload
from fa_marl.algos.world_model.data import Job, run_jobs
from fa_marl.config import EnvConfig
from fa_marl.envs.robot_only import RobotOnlyEnv
from tests.test_world_model_agent import parts

CONFIG = EnvConfig(robot_action="goal").with_overrides({"max_steps": 120})
KEYS = {"observations", "actions", "rewards", "terminated", "behaviour", "seed", "resets"}


def _replay(config: EnvConfig, seed: int, actions: np.ndarray):
    """The episode stepped again with ``actions``: observations, rewards, last flags."""
    env = RobotOnlyEnv(config)
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    terminated = truncated = False
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
    return np.asarray(observations), np.asarray(rewards), terminated, truncated


@pytest.mark.parametrize(
    "behaviour, noise, seed, terminated",
    [
        ("random", 0.0, 11, False),  # runs to the time limit (120 steps)
        ("random", 0.0, 17, True),  # loses the person at step 26
        ("noisy-heuristic", 0.3, 11, False),
    ],
)
def test_an_episode_is_the_env_stepped_with_its_actions(behaviour, noise, seed, terminated):
    (result,) = run_jobs(CONFIG, [Job(seed, behaviour, noise, hold_steps=7)])
    assert set(result) == KEYS
    assert (result["behaviour"], result["seed"], result["resets"]) == (behaviour, seed, 1)
    obs, actions, rewards = result["observations"], result["actions"], result["rewards"]
    assert obs.dtype == actions.dtype == rewards.dtype == np.float32
    n = len(actions)
    assert obs.shape[0] == n + 1 and actions.shape == (n, 2) and rewards.shape == (n,)
    real_obs, real_rewards, real_terminated, truncated = _replay(CONFIG, seed, actions)
    np.testing.assert_allclose(obs, real_obs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rewards, real_rewards, rtol=0, atol=1e-6)
    # it ran to the episode's end, whichever end that was, and says which
    assert real_terminated is terminated and truncated is not terminated
    assert result["terminated"] is terminated


def test_random_goals_are_held_and_spread_over_the_whole_range():
    jobs = [Job(seed, "random", hold_steps=3) for seed in (1, 2, 3)]
    goals = []
    for result in run_jobs(CONFIG, jobs):
        actions = result["actions"]
        for start in range(0, len(actions), 3):
            block = actions[start : start + 3]
            assert (block == block[0]).all()  # held for 3 steps
        goals.append(actions[::3])
        assert not (actions[::3][1:] == actions[::3][:-1]).all(axis=1).any()  # then re-drawn
    goals = np.concatenate(goals)
    assert len(goals) >= 60
    assert np.all(goals >= -1.0) and np.all(goals <= 1.0)
    assert np.all(goals.min(0) < -0.8) and np.all(goals.max(0) > 0.8)


def test_the_noisy_heuristic_is_its_goal_plus_independent_noise_clipped():
    base = heuristic_action(CONFIG, CONFIG.best_distance)
    small = np.concatenate(
        [r["actions"] for r in run_jobs(CONFIG, [Job(s, "noisy-heuristic", 0.1) for s in (4, 5)])]
    )
    noise = small - base  # 0.1 never reaches the clip from the heuristic's goal (0.3, 0)
    se = 0.1 / np.sqrt(len(noise))
    assert np.all(np.abs(noise.mean(0)) < 5 * se)
    np.testing.assert_allclose(noise.std(0), 0.1, rtol=0.2)
    assert abs(np.corrcoef(noise.T)[0, 1]) < 0.3  # each axis its own draw
    # large noise: clipped at both ends of [-1, 1], on both axes
    large = run_jobs(CONFIG, [Job(6, "noisy-heuristic", 2.0)])[0]["actions"]
    assert np.all(large >= -1.0) and np.all(large <= 1.0)
    for axis in (0, 1):
        assert (large[:, axis] == -1.0).any() and (large[:, axis] == 1.0).any()


def test_the_controller_behaviour_adds_its_noise_to_cs_action():
    vae, m, shape, params = parts()
    params = params * 0.05  # C's actions well inside [-1, 1]: the noise seldom clips
    config = EnvConfig(robot_action="goal").with_overrides({"max_steps": 60})
    payload = to_payload("goal", vae, m, shape, params)
    quiet, noisy = run_jobs(
        config, [Job(8, "controller", 0.0), Job(8, "controller", 0.2)], payload=payload
    )
    # without noise: C's own actions, step by step, from a fresh agent on the same episode
    agent = WorldModelAgent(config, vae, m, shape, params)
    agent.reset()
    expected = [agent.act(o) for o in quiet["observations"][:-1]]
    np.testing.assert_allclose(quiet["actions"], np.asarray(expected), rtol=0, atol=1e-6)
    # with noise: at an episode's first step (the same state and h in both runs) the action
    # is C's plus a draw of std 0.2 per axis, the axes drawn apart
    short = EnvConfig(robot_action="goal").with_overrides({"max_steps": 2})
    seeds = range(40)
    quiet = run_jobs(short, [Job(s, "controller", 0.0) for s in seeds], payload=payload)
    noisy = run_jobs(short, [Job(s, "controller", 0.2) for s in seeds], payload=payload)
    first = np.asarray([n["actions"][0] - q["actions"][0] for q, n in zip(quiet, noisy)])
    inside = np.all(np.abs(np.asarray([n["actions"][0] for n in noisy])) < 1.0, axis=1)
    first = first[inside]
    assert len(first) >= 30
    assert np.all(np.abs(first.mean(0)) < 5 * 0.2 / np.sqrt(len(first)))
    np.testing.assert_allclose(first.std(0), 0.2, rtol=0.3)
    assert abs(np.corrcoef(first.T)[0, 1]) < 0.4


def test_an_unknown_behaviour_and_a_controller_without_payload_are_named():
    message = "unknown behaviour 'walk'"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        run_jobs(CONFIG, [Job(1, "walk")])
    message = "the controller behaviour needs a World Model payload"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        run_jobs(CONFIG, [Job(1, "controller")])


def test_a_candidates_parameters_act_in_float32_whatever_they_are_given_as():
    vae, m, shape, params = parts(seed=3)
    params = params * 0.05
    config = EnvConfig(robot_action="goal").with_overrides({"max_steps": 60})
    payload = to_payload("goal", vae, m, shape, torch.zeros(shape.size))
    given = params.double().numpy() + 1e-9  # float64, not a float32 value
    (result,) = run_jobs(config, [Job(8, "controller", 0.0)], payload=payload, params=[given])
    agent = WorldModelAgent(config, vae, m, shape, given.astype(np.float32))
    agent.reset()
    expected = np.asarray([agent.act(o) for o in result["observations"][:-1]], np.float32)
    np.testing.assert_array_equal(result["actions"], expected)
