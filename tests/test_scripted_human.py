"""The scripted person (``ScriptedHuman``) on hand-built human_0 observations: which route
point it walks to, how it reads its lidar and velocity, and its errors.

Observations are written slot by slot from ``human_layout``'s field names, so a policy
that reads the wrong slice, scale or guidance point walks somewhere else than the goal the
test placed by hand.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs import ScriptedHuman
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.lidar import ray_angles
from fa_marl.envs.observation import human_layout
from fa_marl.envs.planner import DWAPlanner, PlannerConfig

CONFIG = EnvConfig()


def observation(guidance, velocity=(0.0, 0.0), walls=None, config=CONFIG) -> np.ndarray:
    """human_0's observation: guidance points (n, 2) in the person's frame (m), its (v, w)
    (m/s, rad/s), lidar ranges (m) per ray (default: nothing in range)."""
    layout = human_layout(config)
    sl = layout.slices
    obs = np.zeros(layout.size, np.float32)
    ranges = np.full(config.lidar_rays, config.lidar_range) if walls is None else walls
    obs[sl["lidar"]] = ranges / config.lidar_range
    obs[sl["route_guidance"]] = (np.asarray(guidance, float) / config.position_scale).ravel()
    obs[sl["velocity"]] = (
        velocity[0] / config.person.max_speed,
        velocity[1] / config.person.max_turn_rate,
    )
    return obs


def guidance_toward(point, n: int = CONFIG.guidance_waypoints) -> np.ndarray:
    return np.tile(np.asarray(point, float), (n, 1))


def test_walks_straight_to_a_point_ahead_and_turns_toward_one_aside():
    person = ScriptedHuman(CONFIG)
    ahead = person.act(observation(guidance_toward((3.0, 0.0))))
    assert ahead.dtype == np.float32 and ahead.shape == (2,)
    assert ahead[0] > 0.1 and abs(ahead[1]) < 1e-6  # forward, no turn
    left = person.act(observation(guidance_toward((1.0, 3.0))))
    right = person.act(observation(guidance_toward((1.0, -3.0))))
    assert left[1] > 0.1 and right[1] < -0.1
    assert left[1] == pytest.approx(-right[1], abs=1e-6)  # mirror images
    assert np.all(np.abs(np.concatenate((ahead, left, right))) <= 1.0)


@pytest.mark.parametrize("lookahead", [None, 1, 2, 5])
def test_walks_to_the_guidance_point_lookahead_ahead(lookahead):
    """Points before and after the chosen one lie to the other side: only the chosen one
    (the ``lookahead``-th; the first by default) turns the person left."""
    guidance = np.tile((1.0, -3.0), (CONFIG.guidance_waypoints, 1))
    guidance[(lookahead or 1) - 1] = (1.0, 3.0)
    person = ScriptedHuman(CONFIG) if lookahead is None else ScriptedHuman(CONFIG, lookahead)
    assert person.act(observation(guidance))[1] > 0.1


@pytest.mark.parametrize(
    "config",
    [CONFIG, CONFIG.replace(person=replace(CONFIG.person, max_turn_rate=1.5))],
    ids=["default", "turn rate limit 1.5"],
)
def test_its_command_is_the_planners_for_the_goal_velocity_and_lidar_points_it_was_given(config):
    """The reference plans with a DWAPlanner built in the test from the person's limits and
    cruise speed, on the goal, velocity and obstacle points placed by hand (a wall of returns
    1.2 m ahead across the front rays); the command comes back over the person's limits."""
    limits = config.person
    angles = ray_angles(config.lidar_rays, config.lidar_fov)
    ranges = np.full(config.lidar_rays, config.lidar_range)
    front = np.abs(angles) < 0.5
    ranges[front] = 1.2 / np.cos(angles[front])
    goal, velocity = np.array([4.0, 0.5]), (0.45, -0.3)
    obs = observation(guidance_toward(goal), velocity, walls=ranges, config=config)
    got = ScriptedHuman(config).act(obs)

    planner = DWAPlanner(limits, config.dt, cruise_speed=config.scenario.person_speed)
    layout = human_layout(config)
    read = obs.astype(float)  # the person sees its observation, float32, not the inputs
    r = read[layout.slices["lidar"]] * config.lidar_range
    seen = (r < config.lidar_range - 1e-9) & (r < planner.reach)
    points = np.zeros((int(seen.sum()), 3))
    points[:, 0], points[:, 1] = r[seen] * np.cos(angles[seen]), r[seen] * np.sin(angles[seen])
    g = read[layout.slices["route_guidance"]][:2] * config.position_scale
    v = read[layout.slices["velocity"]] * (limits.max_speed, limits.max_turn_rate)
    v_cmd, w_cmd = planner.plan(g, ObstacleGeometry(points, np.zeros((0, 4))), tuple(v))
    expected = np.float32([v_cmd / limits.max_speed, w_cmd / limits.max_turn_rate])
    np.testing.assert_array_equal(got, expected)
    assert len(points) == int(front.sum()) and abs(w_cmd) > 0.1  # the wall is within reach
    # the wall matters: without it the command differs
    open_space = observation(guidance_toward(goal), velocity, config=config)
    assert not np.array_equal(got, ScriptedHuman(config).act(open_space))


def test_its_current_velocity_shapes_the_command():
    """The planner rolls out from the person's own (v, w): already turning hard to the right,
    toward a point straight ahead it commands a left turn rate, to bring its heading back."""
    person = ScriptedHuman(CONFIG)
    still = person.act(observation(guidance_toward((3.0, 0.0))))
    turning = person.act(observation(guidance_toward((3.0, 0.0)), velocity=(0.3, -1.0)))
    assert abs(still[1]) < 1e-6 and turning[1] > 0.05


def test_at_its_goal_it_stops():
    action = ScriptedHuman(CONFIG).act(observation(guidance_toward((0.05, 0.0))))
    np.testing.assert_array_equal(action, [0.0, 0.0])


def test_act_batch_equals_act_row_by_row():
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(6):
        guidance = rng.uniform(-4, 4, (CONFIG.guidance_waypoints, 2))
        walls = rng.uniform(0.3, CONFIG.lidar_range, CONFIG.lidar_rays)
        walls[rng.random(CONFIG.lidar_rays) < 0.5] = CONFIG.lidar_range
        velocity = (rng.uniform(0, 0.6), rng.uniform(-1, 1))
        rows.append(observation(guidance, velocity, walls))
    person = ScriptedHuman(CONFIG, lookahead=2)
    batch = person.act_batch(np.stack(rows))
    assert batch.dtype == np.float32 and batch.shape == (6, 2)
    for row, got in zip(rows, batch):
        np.testing.assert_allclose(got, person.act(row), atol=1e-6)
        assert np.array_equal(person(row), person.act(row))


def test_bad_observations_and_lookaheads_are_refused_with_the_expected_shape():
    person = ScriptedHuman(CONFIG)
    size = human_layout(CONFIG).size
    with pytest.raises(ValueError, match=rf"shape \({size},\), got \(3,\)"):
        person.act(np.zeros(3))
    with pytest.raises(ValueError, match=rf"\(N, {size}\), got \({size},\)"):
        person.act_batch(np.zeros(size))
    with pytest.raises(ValueError, match=rf"\(N, {size}\), got \(2, 5\)"):
        person.act_batch(np.zeros((2, 5)))
    for lookahead in (0, CONFIG.guidance_waypoints + 1):
        with pytest.raises(ValueError, match=rf"\[1, {CONFIG.guidance_waypoints}\], got"):
            ScriptedHuman(CONFIG, lookahead=lookahead)
    assert ScriptedHuman(CONFIG, lookahead=3).describe() == {"lookahead": 3}
    assert ScriptedHuman.privileged is False


def test_it_cruises_at_the_scenarios_person_speed():
    """Far from its goal in the open, the person settles at the scenario's cruising speed
    (0.6 m/s limit), stepping its own (v, w) along as the world would."""
    config = EnvConfig()
    person = ScriptedHuman(config)
    v = w = 0.0
    for _ in range(40):
        action = person.act(observation(guidance_toward((8.0, 0.0)), (v, w)))
        v_cmd = float(action[0]) * config.person.max_speed
        v = min(v_cmd, v + config.person.max_accel * config.dt)
        w = float(action[1]) * config.person.max_turn_rate
    assert v == pytest.approx(config.scenario.person_speed, abs=1e-6)
    assert math.isclose(w, 0.0, abs_tol=1e-9)


def test_its_planner_settings_are_the_ones_it_was_given():
    """With a goal tolerance of 0.5 m the person stops 0.3 m short of its goal, where the
    default tolerance (0.1 m) walks on."""
    obs = observation(guidance_toward((0.3, 0.0)))
    assert ScriptedHuman(CONFIG).act(obs)[0] > 0.0
    patient = ScriptedHuman(CONFIG, planner=PlannerConfig(goal_tolerance=0.5))
    np.testing.assert_array_equal(patient.act(obs), [0.0, 0.0])


def test_it_reads_any_float_observation_in_double_precision():
    """A float16 observation whose goal lies 0.099994 m away (stop: closer than 0.1 m) in
    double precision, 0.10004 m in float16 arithmetic: the person stops, one by one and
    in a batch, as it does for the same values in float64."""
    layout = human_layout(CONFIG)
    obs = np.ones(layout.size, np.float16)
    obs[layout.slices["route_guidance"]] = np.tile(
        np.float16([0.01025390625, 0.0131378173828125]), CONFIG.guidance_waypoints
    )
    obs[layout.slices["velocity"]] = 0.0
    person = ScriptedHuman(CONFIG)
    np.testing.assert_array_equal(person.act(obs.astype(float)), [0.0, 0.0])
    np.testing.assert_array_equal(person.act(obs), [0.0, 0.0])
    np.testing.assert_array_equal(person.act_batch(obs[None]), [[0.0, 0.0]])
