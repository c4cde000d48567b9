"""The env under the ecosystem's own checkers: PettingZoo, Gymnasium and TorchRL."""

import types
import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test

import fa_marl  # noqa: F401  (registers the envs)
from fa_marl import envs
from fa_marl.envs import GYM_ID, PARALLEL_ID


def test_parallel_api():
    parallel_api_test(envs.parallel_env(), num_cycles=200)


def test_parallel_api_goal_mode():
    parallel_api_test(envs.parallel_env(robot_action="goal"), num_cycles=60)


def test_aec_api():
    api_test(envs.env(), num_cycles=100)


def test_max_cycles():
    max_cycles_test(types.SimpleNamespace(parallel_env=envs.parallel_env, env=envs.env))


def test_registered_with_pettingzoo_and_gymnasium():
    parallel = pettingzoo.make("parallel", PARALLEL_ID, robot_action="goal")
    assert parallel.config.robot_action == "goal"
    aec = pettingzoo.make("aec", PARALLEL_ID)
    aec.reset(seed=0)
    assert aec.agent_selection in ("robot_0", "human_0")
    robot = gymnasium.make(GYM_ID)
    obs, info = robot.reset(seed=0)
    assert obs.shape == robot.observation_space.shape and "distance" in info


def test_spaces_are_cached_objects():
    env = envs.parallel_env()
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)


def test_gymnasium_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        check_env(envs.robot_env(), skip_render_check=True)


def test_torchrl_pettingzoo_wrapper_specs():
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(envs.parallel_env(max_cycles=30), return_state=True, use_mask=False)
    assert set(env.group_map) == {"robot", "human"}
    check_env_specs(env, seed=0)
    rollout = env.rollout(10)
    assert rollout["next", "robot", "reward"].shape == (10, 1, 1)
    assert rollout["next", "robot", "info", "distance"].shape == (10, 1)


def test_info_keys_identical_at_reset_and_step():
    env = envs.parallel_env()
    _, infos = env.reset(seed=1)
    keys = {a: set(i) for a, i in infos.items()}
    for _ in range(20):
        actions = {a: env.action_space(a).sample() for a in env.agents}
        _, _, _, _, step_infos = env.step(actions)
        for agent, info in step_infos.items():
            assert set(info) == keys[agent]
            assert all(isinstance(v, float) for v in info.values())
        if not env.agents:
            break


def test_state_matches_state_space():
    env = envs.parallel_env()
    env.reset(seed=3)
    state = env.state()
    assert env.state_space.contains(state)
    assert state.shape == env.state_space.shape


@pytest.mark.parametrize("mode", ["velocity", "goal"])
def test_observations_inside_their_spaces(mode):
    env = envs.parallel_env(robot_action=mode)
    observations, _ = env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(100):
        for agent, obs in observations.items():
            assert env.observation_space(agent).contains(obs), agent
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        observations, *_ = env.step(actions)
        if not env.agents:
            break
