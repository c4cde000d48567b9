"""Bad input gets a clear error that names the problem; finite out-of-range actions clip."""

import math

import numpy as np
import pytest

from fa_marl.config import AgentLimits, ConfigError, EnvConfig, ScenarioConfig, default_robot
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ActionError, FollowAheadEnv


@pytest.fixture()
def env():
    e = FollowAheadEnv()
    e.reset(seed=0)
    return e


GOOD = np.array([0.5, 0.0])


@pytest.mark.parametrize(
    ("robot_action", "message"),
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([np.inf, 0.0]), "finite"),
        (np.array([0.1, 0.2, 0.3]), "shape"),
        (np.zeros((2, 1)), "shape"),
        ("fast", "numeric"),
    ],
)
def test_bad_actions_name_the_agent_and_problem(env, robot_action, message):
    with pytest.raises(ActionError, match=message) as err:
        env.step({ROBOT_AGENT: robot_action, HUMAN_AGENT: GOOD})
    assert ROBOT_AGENT in str(err.value)
    assert env.steps == 0  # nothing was applied


def test_unknown_and_missing_agents(env):
    with pytest.raises(ActionError, match="unknown agents"):
        env.step({ROBOT_AGENT: GOOD, HUMAN_AGENT: GOOD, "robot_1": GOOD})
    with pytest.raises(ActionError, match="missing actions"):
        env.step({ROBOT_AGENT: GOOD})
    with pytest.raises(ActionError, match="dict"):
        env.step([GOOD, GOOD])
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("robot_7")


def test_out_of_range_actions_are_clipped():
    config = EnvConfig(terminate_on_obstacle_collision=False, terminate_on_person_collision=False)
    env, twin = FollowAheadEnv(config), FollowAheadEnv(config)
    env.reset(seed=0)
    twin.reset(seed=0)
    for _ in range(15):
        env.step({ROBOT_AGENT: np.array([7.0, -3.0]), HUMAN_AGENT: np.array([2.0, 5.0])})
        twin.step({ROBOT_AGENT: np.array([1.0, -1.0]), HUMAN_AGENT: np.array([1.0, 1.0])})
    np.testing.assert_array_equal(env.world.poses(), twin.world.poses())
    np.testing.assert_array_equal(env.prev_action, [1.0, -1.0])
    assert env.world.command[0, 0] == pytest.approx(env.config.robot.max_speed)


def test_step_after_episode_end_and_render_before_reset():
    env = FollowAheadEnv(max_cycles=2)
    env.reset(seed=0)
    env.step({ROBOT_AGENT: GOOD, HUMAN_AGENT: GOOD})
    env.step({ROBOT_AGENT: GOOD, HUMAN_AGENT: GOOD})
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({ROBOT_AGENT: GOOD, HUMAN_AGENT: GOOD})
    with pytest.raises(RuntimeError, match="reset"):
        FollowAheadEnv(render_mode="rgb_array").render()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"robot": AgentLimits(-0.25, 0.8, 0.4, 1.8, 1.5, 4.0, 20.0)}, "robot.radius"),
        ({"dt": 0.0}, "dt"),
        ({"lidar_rays": 0}, "lidar_rays"),
        ({"robot_action": "teleport"}, "robot_action"),
        ({"history_dt": 0.15}, "history_dt"),
        ({"scenario": ScenarioConfig(n_obstacles=(300, 300))}, "fit"),
        ({"scenario": ScenarioConfig(n_obstacles=(5, 2))}, "n_obstacles"),
        ({"scenario": ScenarioConfig(route_type="spiral")}, "route_type"),
        ({"obstacle_collision_reward": -5.0}, "obstacle_collision_reward"),
    ],
)
def test_invalid_configs_are_rejected(changes, message):
    with pytest.raises(ConfigError, match=message):
        EnvConfig(**changes)


def test_negative_reverse_speed_and_nan_limits():
    with pytest.raises(ConfigError, match="max_reverse_speed"):
        AgentLimits(0.25, 0.8, -1.0, 1.8, 1.5, 4.0, 20.0).validate("robot")
    limits = default_robot()
    with pytest.raises(ConfigError, match="max_speed"):
        AgentLimits(limits.radius, math.nan, 0.0, 1.0, 1.0, 1.0, 1.0).validate("robot")


def test_config_round_trips_and_rejects_unknown_fields():
    config = EnvConfig(robot_action="goal", scenario=ScenarioConfig(n_obstacles=(3, 3)))
    assert EnvConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match="unknown EnvConfig fields"):
        EnvConfig.from_dict({"warp_drive": True})


def test_bad_render_mode_and_reset_options():
    with pytest.raises(ValueError, match="render_mode"):
        FollowAheadEnv(render_mode="ascii")
    with pytest.raises(TypeError, match="Scenario"):
        FollowAheadEnv().reset(options={"scenario": "not a scenario"})
