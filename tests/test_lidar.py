"""The analytic lidar against pymunk's own ray casts, to 1e-6 m."""

import numpy as np
import pytest

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.lidar import Lidar, cast_rays_pymunk, ray_angles


def _compare(env) -> float:
    poses = env.world.poses()
    worst = 0.0
    for agent in (0, 1):
        reference = cast_rays_pymunk(
            env.world.space,
            poses[agent, :2],
            poses[agent, 2] + env.ray_angles,
            env.config.lidar_range,
            env.world.own_shape_filter(agent),
        )
        worst = max(worst, float(np.abs(reference - env.lidar_ranges[agent]).max()))
    return worst


@pytest.mark.parametrize("moving", [0, 3])
def test_lidar_matches_pymunk_along_episodes(moving):
    config = EnvConfig(
        terminate_on_lost=False,
        terminate_on_obstacle_collision=False,
        terminate_on_person_collision=False,
        scenario=ScenarioConfig(n_obstacles=(10, 10), n_moving_obstacles=moving),
    )
    rng = np.random.default_rng(0)
    worst = 0.0
    hits = 0
    for seed in range(8):
        env = FollowAheadEnv(config)
        env.reset(seed=seed)
        for _ in range(40):
            env.step({ROBOT_AGENT: rng.uniform(-1, 1, 2), HUMAN_AGENT: rng.uniform(-1, 1, 2)})
            worst = max(worst, _compare(env))
            hits += int((env.lidar_ranges < env.config.lidar_range).sum())
    assert hits > 1000  # the rays did hit things
    assert worst < 1e-6


def test_lidar_sees_the_other_agent_not_itself():
    env = FollowAheadEnv(EnvConfig(scenario=ScenarioConfig(n_obstacles=(0, 0))))
    env.reset(seed=0)
    poses = env.world.poses()
    rel = poses[1, :2] - poses[0, :2]
    bearing = np.arctan2(rel[1], rel[0]) - poses[0, 2]
    ray = int(np.argmin(np.abs(np.angle(np.exp(1j * (env.ray_angles - bearing))))))
    expected = np.hypot(*rel) - env.config.person.radius
    assert env.lidar_ranges[0, ray] == pytest.approx(expected, abs=0.05)
    assert env.lidar_ranges.min() > env.config.robot.radius - 1e-9  # own body is invisible


def test_lidar_configurable_count_range_and_fov():
    env = FollowAheadEnv(EnvConfig(lidar_rays=16, lidar_range=3.0, lidar_fov=np.pi))
    observations, _ = env.reset(seed=0)
    assert env.lidar_ranges.shape == (2, 16)
    assert env.lidar_ranges.max() <= 3.0
    assert env.ray_angles.min() == pytest.approx(-np.pi / 2)
    assert observations[ROBOT_AGENT].shape == (47 + 16,)


def test_ray_angles_full_circle_has_no_duplicate():
    angles = ray_angles(64, 2 * np.pi)
    assert len(np.unique(np.round(np.mod(angles, 2 * np.pi), 9))) == 64


def test_lidar_box_and_wall_hits_by_hand():
    # One axis-aligned 1 x 1 box centred 3 m east of an agent in a 10 m arena.
    lidar = Lidar(
        np.array([0.0, np.pi / 2, np.pi]),
        20.0,
        np.zeros((0, 3)),
        np.array([[5.0, 2.0, 1.0, 1.0, 0.0]]),
        arena_size=10.0,
    )
    ranges = lidar.scan(np.array([[2.0, 2.0, 0.0]]))
    np.testing.assert_allclose(ranges[0], [2.5, 8.0, 2.0], atol=1e-12)
