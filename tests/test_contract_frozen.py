"""Frozen means frozen: the exact env config the v1 suite runs under, start placements on the
right side of the person, the reset seed stream, and pose histories (at reset and with a
history spacing other than the control step). Expected values are written out literally."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.config import START_PLACEMENTS, EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, parallel_env
from fa_marl.envs.scenario import generate_scenario
from fa_marl.evaluation.suite import get_suite, suite_config
from tests.contract_helpers import in_person_frame, make_scenario

# The env config every v1 episode runs under (route type, placement and obstacle count are
# the spec's; robot_action is the policy's). Changing ANY of these changes what v1 measures:
# make a v2 instead.
V1_CONFIG = {
    "dt": 0.1,
    "substeps": 5,
    "max_steps": 400,
    "robot": {
        "radius": 0.25,
        "max_speed": 0.8,
        "max_reverse_speed": 0.4,
        "max_turn_rate": 1.8,
        "max_accel": 1.5,
        "max_turn_accel": 4.0,
        "mass": 20.0,
    },
    "person": {
        "radius": 0.2,
        "max_speed": 0.6,
        "max_reverse_speed": 0.0,
        "max_turn_rate": 1.0,
        "max_accel": 1.0,
        "max_turn_accel": 3.0,
        "mass": 70.0,
    },
    "lidar_rays": 64,
    "lidar_range": 6.0,
    "lidar_fov": 2 * math.pi,
    "lidar_backend": "analytic",
    "history_len": 10,
    "history_dt": 0.1,
    "position_scale": 6.0,
    "robot_action": "velocity",
    "goal_range": 5.0,
    "planner_obstacles": "lidar",
    "guidance_waypoints": 5,
    "guidance_spacing": 1.0,
    "best_distance": 1.5,
    "person_collision_distance": 0.3,
    "lost_distance": 5.0,
    "obstacle_collision_reward": -1.0,
    "terminate_on_person_collision": True,
    "terminate_on_obstacle_collision": True,
    "terminate_on_lost": True,
    "truncate_on_route_end": True,
    "route_end_tolerance": 0.5,
    "max_obstacles_in_state": 16,
    "scenario": {
        "arena_size": 20.0,
        "route_length": 15.0,
        "start_offset": 1.5,
        "far_distance": 4.0,
        "n_moving_obstacles": 0,
        "cylinder_radius": (0.15, 0.45),
        "box_side": (0.3, 1.2),
        "box_fraction": 0.5,
        "min_gap": 1.1,
        "start_clearance": 1.0,
        "corridor_half_width": 3.0,
        "route_clearance": 0.6,
        "moving_speed": 0.3,
        "person_speed": 0.5,
        "random_heading_period": 5.0,
    },
}
V1_OBSTACLES = {"none": 0, "sparse": 4, "dense": 10}


def test_v1_runs_under_the_pinned_env_config():
    suite = get_suite("v1")
    assert len(suite) == 150
    for spec in suite.episodes:
        config = suite_config(spec)
        got = config.to_dict()
        scenario = got.pop("scenario")
        expected = dict(V1_CONFIG)
        expected_scenario = dict(expected.pop("scenario"))
        assert got == expected, f"v1 env config changed (episode {spec.index})"
        assert scenario.pop("route_type") == spec.route_type
        assert scenario.pop("start_placement") == spec.start_placement
        k = V1_OBSTACLES[spec.density]
        assert tuple(scenario.pop("n_obstacles")) == (k, k)
        assert {key: tuple(v) if isinstance(v, list) else v for key, v in scenario.items()} == (
            expected_scenario
        )
        assert config.history_stride == 1


def test_v1_config_pin_covers_every_field():
    # A new EnvConfig field must be added to the pin (and decided: does v1 change?).
    fields = set(EnvConfig().to_dict())
    assert fields == set(V1_CONFIG)
    scenario_fields = set(EnvConfig().scenario.__dict__) - {
        "route_type",
        "start_placement",
        "n_obstacles",
    }
    assert scenario_fields == set(V1_CONFIG["scenario"])


@pytest.mark.parametrize("placement", START_PLACEMENTS)
def test_start_placements_are_on_the_named_side(placement):
    config = EnvConfig(scenario=ScenarioConfig(start_placement=placement, n_obstacles=(0, 0)))
    bearings = []
    for seed in range(12):
        sc = generate_scenario(config, seed)
        assert sc.start_placement == placement
        x, y = in_person_frame(sc.robot_start, sc.person_start)
        d = math.hypot(x, y)
        bearings.append(math.atan2(y, x))
        assert sc.robot_start[2] == pytest.approx(sc.person_start[2])  # same heading
        if placement == "ahead":
            assert x == pytest.approx(1.5, abs=1e-9) and y == pytest.approx(0.0, abs=1e-9)
        elif placement == "beside_left":
            assert x == pytest.approx(0.0, abs=1e-9) and y == pytest.approx(1.5, abs=1e-9)
        elif placement == "beside_right":
            assert x == pytest.approx(0.0, abs=1e-9) and y == pytest.approx(-1.5, abs=1e-9)
        elif placement == "behind":
            assert x == pytest.approx(-1.5, abs=1e-9) and y == pytest.approx(0.0, abs=1e-9)
        else:
            assert d == pytest.approx(4.0, abs=1e-9)
        # The person starts at the route's start, heading along it (a zig-zag's first leg
        # is already turned by its zig angle).
        np.testing.assert_allclose(sc.person_start[:2], sc.route[0])
        step = sc.route[1] - sc.route[0]
        if sc.route_type != "zigzag":
            assert math.atan2(step[1], step[0]) == pytest.approx(sc.person_start[2], abs=1e-6)
    if placement == "far":  # a drawn bearing, not a fixed side
        assert np.ptp(bearings) > 1.0


@pytest.mark.parametrize("placement", ["beside_left", "behind"])
def test_env_reset_places_the_robot_as_its_scenario_says(placement):
    env = parallel_env(scenario=ScenarioConfig(start_placement=placement, n_obstacles=(0, 0)))
    _, infos = env.reset(seed=5)
    poses = env.world.poses()
    x, y = in_person_frame(poses[0], poses[1])
    if placement == "beside_left":
        assert y == pytest.approx(1.5) and infos[ROBOT_AGENT]["bearing_deg"] == pytest.approx(90)
    else:
        assert x == pytest.approx(-1.5)
        assert abs(infos[ROBOT_AGENT]["bearing_deg"]) == pytest.approx(180)


def _signature(env):
    sc = env.scenario
    return (sc.seed, sc.route.tobytes(), sc.robot_start.tobytes(), sc.circles.tobytes())


def test_the_seed_stream_advances_across_resets():
    env = parallel_env()
    env.reset(seed=21)
    first = _signature(env)
    env.reset()
    second = _signature(env)
    env.reset()
    third = _signature(env)
    assert len({first, second, third}) == 3  # unseeded resets draw new scenarios
    env.reset(seed=21)
    assert _signature(env) == first  # the same seed, the same scenario
    env.reset()
    assert _signature(env) == second  # ... and the same stream after it
    other = parallel_env()
    other.reset()
    other_first = _signature(other)
    other.reset()
    assert _signature(other) != other_first  # even without any seed


def test_reset_with_the_same_seed_twice_gives_the_same_episode_start():
    env = parallel_env()
    obs_a, info_a = env.reset(seed=4)
    obs_b, info_b = env.reset(seed=4)
    for agent in (ROBOT_AGENT, HUMAN_AGENT):
        np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
    assert info_a == info_b


def test_histories_at_reset_hold_the_start_pose():
    config = EnvConfig(history_dt=0.2)
    env = parallel_env(config)
    scenario = make_scenario((6.0, 10.0, 0.4), (7.0, 11.0, -0.3))
    observations, _ = env.reset(options={"scenario": scenario})
    np.testing.assert_allclose(env.history[0], np.tile([7.0, 11.0, -0.3], (10, 1)))
    np.testing.assert_allclose(env.history[1], np.tile([6.0, 10.0, 0.4], (10, 1)))
    np.testing.assert_allclose(env.history_times, -0.2 * np.arange(9, -1, -1), atol=1e-12)
    sl = env.robot_layout.slices
    robot = observations[ROBOT_AGENT][sl["robot_history"]].reshape(10, 2) * 6.0
    person = observations[ROBOT_AGENT][sl["person_history"]].reshape(10, 2) * 6.0
    expected = in_person_frame((7.0, 11.0), (6.0, 10.0, 0.4))
    np.testing.assert_allclose(robot, np.tile(expected, (10, 1)), atol=1e-5)
    np.testing.assert_allclose(person, 0.0, atol=1e-6)
    np.testing.assert_array_equal(observations[ROBOT_AGENT][sl["previous_action"]], 0.0)
    assert observations[ROBOT_AGENT][sl["relative_heading"]][0] == pytest.approx(-0.7 / math.pi)


@pytest.mark.parametrize("history_dt", [0.1, 0.2, 0.3])
def test_histories_sample_the_poses_every_history_dt(history_dt):
    config = EnvConfig(history_dt=history_dt, scenario=ScenarioConfig(n_obstacles=(0, 0)))
    stride = round(history_dt / 0.1)
    env = parallel_env(config)
    scenario = make_scenario((5.0, 10.0, 0.0), (6.5, 10.5, 0.0))
    env.reset(options={"scenario": scenario})
    recorded = {0: env.world.poses().copy()}
    for step in range(1, 33):
        observations, *_ = env.step(
            {ROBOT_AGENT: np.array([0.6, 0.2]), HUMAN_AGENT: np.array([0.9, 0.15])}
        )
        recorded[step] = env.world.poses().copy()
        # the samples: the poses at the last 10 multiples of the stride (start pose before 0)
        last = (step // stride) * stride
        steps = [max(last - stride * j, 0) for j in range(9, -1, -1)]
        expected = np.stack([recorded[s] for s in steps], axis=1)  # (2, 10, 3)
        np.testing.assert_array_equal(env.history, expected)
        times = [(last - stride * j) * 0.1 for j in range(9, -1, -1)]
        np.testing.assert_allclose(env.history_times, times, atol=1e-9)
        # the observation holds them in the person's CURRENT frame, / 6 m, oldest first
        person_now = recorded[step][1]
        sl = env.robot_layout.slices
        for agent, name in ((0, "robot_history"), (1, "person_history")):
            got = observations[ROBOT_AGENT][sl[name]].reshape(10, 2)
            want = np.array([in_person_frame(p, person_now) for p in expected[agent]]) / 6.0
            np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-6)
    assert len(np.unique(env.history[1, :, 0])) == 10  # all samples distinct after 32 steps
