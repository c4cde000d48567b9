"""LBGP's reward by hand, the observation layouts, and the pose histories."""

import numpy as np
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.reward import lbgp_reward, robot_reward


@pytest.mark.parametrize(
    ("d", "a", "hit", "expected"),
    [
        (1.5, 0.0, False, 1.0),  # 0.25 + 0.5 + 0.25 = 1.0
        (1.8, 10.0, False, 0.5 * 0.2 + 0.5 * 15 / 25 + 0.25),
        (3.0, 0.0, False, -0.25 * 1.0 + 0.5),
        (0.7, 0.0, False, -(0.3 / 1.0) + 0.5),
        (1.5, 90.0, False, 0.25 - 0.25 * 90 / 180),
        (0.4, 0.0, False, -1.3 + 0.5),
        (0.25, 0.0, True, -0.8),  # the collision term is overridden by d < 0.5
        (8.0, 180.0, False, -1.0),  # clipped
    ],
)
def test_lbgp_reward_values(d, a, hit, expected):
    assert lbgp_reward(d, a, hit) == pytest.approx(expected)


def test_obstacle_term_replaces_the_reward():
    assert robot_reward(1.5, 0.0, False, True) == -1.0
    assert robot_reward(1.5, 0.0, False, True, obstacle_reward=-0.5) == -0.5
    assert robot_reward(1.5, 0.0, False, False) == 1.0


def test_layouts_are_documented_and_sized():
    env = FollowAheadEnv()
    assert env.robot_layout.size == 47 + 64 == env.observation_space(ROBOT_AGENT).shape[0]
    assert env.human_layout.size == 64 + 10 + 4 + 2 == env.observation_space(HUMAN_AGENT).shape[0]
    table = env.robot_layout.describe()
    for name in ("robot_history", "person_history", "relative_heading", "lidar"):
        assert name in table


def test_histories_are_distinct_timestamped_and_in_the_person_frame():
    config = EnvConfig(scenario=EnvConfig().scenario.__class__(n_obstacles=(0, 0)))
    env = FollowAheadEnv(config)
    observations, _ = env.reset(seed=2)
    for _ in range(15):
        observations, *_ = env.step(
            {ROBOT_AGENT: np.array([0.6, 0.1]), HUMAN_AGENT: np.array([0.8, 0.2])}
        )
    np.testing.assert_allclose(np.diff(env.history_times), 0.1)
    assert env.history_times[-1] == pytest.approx(1.5)
    person = env.history[1, :, :2]
    assert len(np.unique(np.round(person, 6), axis=0)) == config.history_len  # 10 distinct
    sl = env.robot_layout.slices
    person_hist = observations[ROBOT_AGENT][sl["person_history"]].reshape(-1, 2)
    np.testing.assert_allclose(person_hist[-1], 0.0, atol=1e-6)  # newest = the frame origin
    assert person_hist[0, 0] * 6.0 < -0.3  # the person walked forward: its past lies behind
    robot_hist = observations[ROBOT_AGENT][sl["robot_history"]].reshape(-1, 2) * 6.0
    info_d = env._last_info["distance"]
    assert np.hypot(*robot_hist[-1]) == pytest.approx(info_d, abs=1e-5)


def test_goal_action_places_the_goal_in_the_person_frame():
    env = FollowAheadEnv(EnvConfig(robot_action="goal"))
    env.reset(seed=0)
    env.step({ROBOT_AGENT: np.array([0.3, 0.2]), HUMAN_AGENT: np.zeros(2)})
    person = env.history[1, -2]  # the person's pose when the action was taken
    c, s = np.cos(person[2]), np.sin(person[2])
    expected = person[:2] + np.array([[c, -s], [s, c]]) @ np.array([1.5, 1.0])
    np.testing.assert_allclose(env.robot_goal_world, expected, atol=1e-9)


def test_a_used_layout_and_its_env_pickle_and_deepcopy():
    """The layouts cache their slices as a read-only proxy: copies (the oracle's deepcopy of
    the env, worker processes' pickles) must still work once the cache is filled."""
    import copy
    import pickle

    from fa_marl.envs.observation import robot_layout

    layout = robot_layout(EnvConfig())
    expected = dict(layout.slices), layout.size
    for clone in (pickle.loads(pickle.dumps(layout)), copy.deepcopy(layout)):
        assert (dict(clone.slices), clone.size) == expected
        with pytest.raises(TypeError):
            clone.slices["lidar"] = slice(0, 1)  # still read-only
    env = FollowAheadEnv(EnvConfig())
    env.reset(seed=0)
    env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})
    twin = copy.deepcopy(env)
    np.testing.assert_array_equal(twin.state(), env.state())


def test_layout_tables_written_out_for_a_small_config():
    """Every field's name, slice and meaning, by hand, for a config off every default
    (3 samples x 0.2 s, 8 rays over 240 degrees, 5 m range and scale, 2 waypoints 1.5 m
    apart): the first ray is at -120 degrees, -2.09 rad."""
    from fa_marl.envs.observation import human_layout, robot_layout

    config = EnvConfig(
        history_len=3,
        history_dt=0.2,
        lidar_rays=8,
        lidar_range=5.0,
        lidar_fov=np.radians(240),
        position_scale=5.0,
        guidance_waypoints=2,
        guidance_spacing=1.5,
    )
    rays = "rays counter-clockwise from -2.09 rad (0 = the agent's heading)"
    span = "3 samples x 0.2 s, oldest first"
    robot = robot_layout(config)
    assert robot.size == 6 + 6 + 2 + 2 + 1 + 2 + 8
    assert robot.describe().splitlines() == [
        "| field | slice | meaning |",
        "|---|---|---|",
        f"| `robot_history` | 0:6 | robot (x, y) in the person's current frame / 5 m, {span} |",
        f"| `person_history` | 6:12 | person (x, y) in the person's current frame / 5 m, {span} |",
        "| `robot_velocity` | 12:14 | robot (v / max_speed, w / max_turn_rate), measured |",
        "| `person_velocity` | 14:16 | person (v / max_speed, w / max_turn_rate), measured |",
        "| `relative_heading` | 16:17 | robot heading - person heading, / pi |",
        "| `previous_action` | 17:19 | robot_0's previous action (clipped), in [-1, 1] |",
        f"| `lidar` | 19:27 | robot lidar ranges / 5 m, {rays} |",
    ]
    human = human_layout(config)
    assert human.size == 8 + 4 + 4 + 2
    assert human.describe().splitlines() == [
        "| field | slice | meaning |",
        "|---|---|---|",
        f"| `lidar` | 0:8 | person lidar ranges / 5 m, {rays} |",
        "| `route_guidance` | 8:12 | next 2 route points every 1.5 m: (x, y) in the person's "
        "frame / 5 m |",
        "| `robot_pose` | 12:16 | robot (x / 5 m, y / 5 m) in the person's frame, then sin and "
        "cos of the relative heading |",
        "| `velocity` | 16:18 | person (v / max_speed, w / max_turn_rate), measured |",
    ]
    assert dict(human.slices) == {
        "lidar": slice(0, 8),
        "route_guidance": slice(8, 12),
        "robot_pose": slice(12, 16),
        "velocity": slice(16, 18),
    }
