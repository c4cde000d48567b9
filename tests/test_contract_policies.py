"""Policies against their definitions: the oracle's goal is the heuristic rule on the person's
future pose (derived here by rolling the env forward and restoring it), expressed in the
CURRENT person frame; the shipped HINN checkpoint moves its goal when the person's real
features change."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.algos.policies import make_policy
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ScriptedHuman, parallel_env
from tests.contract_helpers import in_person_frame, make_scenario, straight_route

GOAL_CONFIG = EnvConfig(
    robot_action="goal", scenario=ScenarioConfig(n_obstacles=(3, 3), route_type="left_curve")
)
HEURISTIC = np.array([1.5, 0.0]) / 5.0


def _future_person_pose(env, human, human_obs, steps):
    """Roll the env ``steps`` steps forward (heuristic robot, scripted person), read the
    person's pose, and restore the env."""
    snap = env.get_state()
    for _ in range(steps):
        observations, *_ = env.step({ROBOT_AGENT: HEURISTIC, HUMAN_AGENT: human(human_obs)})
        human_obs = observations[HUMAN_AGENT]
    future = env.world.poses()[1].copy()
    env.set_state(snap)
    return future


def _expected_goal(future, person_now, ahead=1.5, left=0.0):
    c, s = math.cos(future[2]), math.sin(future[2])
    goal_world = (future[0] + ahead * c - left * s, future[1] + ahead * s + left * c)
    x, y = in_person_frame(goal_world, person_now)
    return np.clip(np.array([x, y]) / 5.0, -1.0, 1.0)


@pytest.mark.parametrize(("lookahead", "replan_every"), [(1.0, 1), (0.6, 5)])
def test_oracle_goal_is_the_rule_on_the_future_pose_in_the_current_frame(lookahead, replan_every):
    env = parallel_env(GOAL_CONFIG)
    human = ScriptedHuman(GOAL_CONFIG)
    oracle = make_policy("oracle", GOAL_CONFIG, lookahead=lookahead, replan_every=replan_every)
    oracle.reset(seed=2)
    observations, _ = env.reset(seed=2)
    k = round(lookahead / 0.1)
    checked, turned = 0, 0.0
    for step in range(60):
        if step % replan_every == 0 and step >= 20:
            person_now = env.world.poses()[1].copy()
            before = env.world.poses().copy()
            future = _future_person_pose(env, human, observations[HUMAN_AGENT], k)
            np.testing.assert_array_equal(env.world.poses(), before)
            action = oracle.act(observations[ROBOT_AGENT], env)
            np.testing.assert_array_equal(env.world.poses(), before)  # the live env untouched
            np.testing.assert_allclose(action, _expected_goal(future, person_now), atol=1e-6)
            turned = max(turned, abs(future[2] - person_now[2]))
            checked += 1
        else:
            action = oracle.act(observations[ROBOT_AGENT], env)
        observations, *_ = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
        if not env.agents:
            break
    assert checked >= 4
    assert turned > 0.02  # on a curve: the future frame differs from the current one


def test_oracle_with_zero_lookahead_is_the_heuristic():
    oracle = make_policy("oracle", GOAL_CONFIG, lookahead=0.0)
    env = parallel_env(GOAL_CONFIG)
    observations, _ = env.reset(seed=0)
    np.testing.assert_allclose(oracle.act(observations[ROBOT_AGENT], env), [0.3, 0.0])


def _turning_env(turn_rate: float, speed: float = 0.8, steps: int = 20):
    """A person walking a free arena with a constant turn; the robot held 1.5 m ahead."""
    config = EnvConfig(robot_action="goal")
    scenario = make_scenario(
        (6.0, 10.0, 0.0), (7.5, 10.0, 0.0), route=straight_route(6.0, 10.0, 0.0, 10.0)
    )
    env = parallel_env(config)
    env.reset(options={"scenario": scenario})
    for _ in range(steps):
        obs, *_ = env.step({ROBOT_AGENT: HEURISTIC, HUMAN_AGENT: np.array([speed, turn_rate])})
    return config, env, obs[ROBOT_AGENT]


@pytest.fixture(scope="module")
def hinn_goals():
    goals, policy = {}, None
    for name, (w, v) in {"left": (0.6, 0.8), "right": (-0.6, 0.8), "still": (0.0, 0.0)}.items():
        config, env, obs = _turning_env(w, v)
        policy = policy or make_policy("hinn", config)  # the shipped checkpoint
        action = policy.act(obs, env)
        goals[name] = (action * 5.0, policy.last_prediction.copy())
    return goals


def test_hinn_goal_turns_with_the_person(hinn_goals):
    (left, pred_left), (right, pred_right) = hinn_goals["left"], hinn_goals["right"]
    assert pred_left[2] > 0.1 > -0.1 > pred_right[2]  # predicted heading follows the turn
    assert left[1] > right[1] + 0.3  # the goal moves to the side the person turns to
    assert left[1] > 0 > right[1]


def test_hinn_goal_moves_ahead_with_a_walking_person(hinn_goals):
    (walking, pred_walking), (still, pred_still) = hinn_goals["left"], hinn_goals["still"]
    assert pred_walking[0] > pred_still[0] + 0.1  # a walking person is predicted further on
    assert abs(pred_still[1]) < 0.1 and abs(pred_still[2]) < 0.1  # no turn
    assert not np.allclose(walking, still, atol=0.1)
