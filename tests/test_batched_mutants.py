"""Tests written to kill surviving mutants of fa_marl/envs/batched.py (tools/mutation/run.sh;
docs/mutation/triage.md maps the survivors to them).

The batched env against single envs driven by hand with the same actions, in the situations
the episode-level tests of ``tests/test_batched_env.py`` never reached: contacts that end
episodes (with a non-default obstacle reward and best distance), routes of different
lengths that end, an env reset from a scene with moving obstacles to one without, the pose
history's times; and the exact errors, defaults and bounds.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from fa_marl.config import ConfigError, EnvConfig, ScenarioConfig
from fa_marl.envs import FollowAheadEnv, ScriptedHuman
from fa_marl.envs.batched import BatchedFollowAheadEnv
from fa_marl.envs.follow_ahead import INFO_KEYS, ActionError
from fa_marl.envs.scenario import generate_scenario
from fa_marl.envs.world import PERSON

TOL = 1e-9
AGENTS = ("robot_0", "human_0")


def _compare_step(t, outs, singles, batched, step):
    observations, rewards, terminated, truncated, info = step
    for agent in AGENTS:
        np.testing.assert_array_equal(
            observations[agent], np.stack([o[0][agent] for o in outs]), err_msg=f"{t} {agent}"
        )
        np.testing.assert_allclose(
            rewards[agent], [o[1][agent] for o in outs], rtol=0, atol=TOL, err_msg=f"{t} {agent}"
        )
    assert terminated.tolist() == [o[2]["robot_0"] for o in outs], t
    assert truncated.tolist() == [o[3]["robot_0"] for o in outs], t
    for key in INFO_KEYS:
        np.testing.assert_allclose(
            info[key], [o[4]["robot_0"][key] for o in outs], rtol=0, atol=TOL, err_msg=key
        )
    np.testing.assert_array_equal(
        batched.history_times, np.stack([s.history_times for s in singles]), err_msg=f"{t}"
    )


def test_contacts_end_episodes_with_the_configured_reward_as_single_envs():
    """Both agents driven forward through cluttered scenes (obstacle reward -0.7, best
    distance 1.3 m): robot-obstacle, person-obstacle and robot-person contacts happen and
    end episodes as in the single envs, with the same rewards, infos and history times."""
    config = EnvConfig(
        max_steps=120,
        best_distance=1.3,
        obstacle_collision_reward=-0.7,
        scenario=ScenarioConfig(n_obstacles=(8, 10), n_moving_obstacles=2),
    )
    n = 6
    singles = [FollowAheadEnv(config) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(seed=40 + i)
    batched = BatchedFollowAheadEnv(config, n)
    batched.reset(seed=40)
    rng = np.random.default_rng(40)
    seen = dict.fromkeys(("robot_obstacle_collision", "person_obstacle_collision"), 0)
    seen.update(contact_only_person_collisions=0, obstacle_rewards=0, terminations=0)
    for t in range(200):
        robot = rng.uniform([0.6, -0.4], [1.0, 0.4], (n, 2))
        human = rng.uniform([0.6, -0.6], [1.0, 0.6], (n, 2))
        outs = [
            env.step({"robot_0": robot[i], "human_0": human[i]}) for i, env in enumerate(singles)
        ]
        step = batched.step(robot, human)
        _compare_step(t, outs, singles, batched, step)
        info = step[4]
        for key in ("robot_obstacle_collision", "person_obstacle_collision"):
            seen[key] += int(info[key].sum())
        far = info["distance"] >= config.person_collision_distance
        seen["contact_only_person_collisions"] += int((far & (info["person_collision"] > 0)).sum())
        seen["obstacle_rewards"] += int(np.sum(step[1]["robot_0"] == -0.7))
        seen["terminations"] += int(step[2].sum())
        if batched.done.any():
            for i in np.flatnonzero(batched.done):
                singles[i].reset()
            batched.reset(mask=batched.done)
    assert all(count > 0 for count in seen.values()), seen


def _short_route_scenario(route_length: float, moving: int, seed: int):
    config = EnvConfig(
        scenario=ScenarioConfig(route_length=route_length, n_moving_obstacles=moving)
    )
    return generate_scenario(config, seed)


def test_routes_of_different_lengths_end_and_a_reset_drops_the_moving_obstacles():
    """Env 0 walks a 3 m route with two moving obstacles, env 1 a 15 m one (set up after env
    0: the route store grows); env 0's route ends (truncation), then env 0 is reset into a
    scene without moving obstacles. The scripted person plans; each step equals the single
    envs'."""
    config = EnvConfig(max_steps=300)
    scenarios = [
        _short_route_scenario(3.0, 2, 1),
        generate_scenario(config, 2),
        _short_route_scenario(4.0, 0, 3),
    ]
    assert len(scenarios[0].moving) == 2 and len(scenarios[2].moving) == 0
    assert len(scenarios[1].route) > len(scenarios[0].route)
    person = ScriptedHuman(config)
    singles = [FollowAheadEnv(config), FollowAheadEnv(config)]
    single_obs = [env.reset(options={"scenario": sc})[0] for env, sc in zip(singles, scenarios)]
    batched = BatchedFollowAheadEnv(config, 2)
    batched_obs, _ = batched.reset(seed=0, options={"scenarios": scenarios[:2]})
    ended = restarted = 0
    for t in range(140):
        robot = np.tile([0.3, 0.0], (2, 1))
        human = np.stack([person.act(o["human_0"]) for o in single_obs])
        outs = [
            env.step({"robot_0": robot[i], "human_0": human[i]}) for i, env in enumerate(singles)
        ]
        step = batched.step(robot, human)
        _compare_step(t, outs, singles, batched, step)
        single_obs, batched_obs = [o[0] for o in outs], step[0]
        if batched.done[0]:
            assert step[3][0] and step[4]["route_done"][0] == 1.0  # the route's end
            ended += 1
            single_obs[0] = singles[0].reset(options={"scenario": scenarios[2]})[0]
            batched_obs, _ = batched.reset(
                mask=np.array([True, False]), options={"scenarios": [scenarios[2], None]}
            )
            np.testing.assert_array_equal(batched_obs["robot_0"][0], single_obs[0]["robot_0"])
            restarted = t
        assert not batched.done[1]
    assert ended >= 1 and restarted < 120  # at least 20 steps in the scene without movers


def test_route_progress_on_a_route_shorter_than_a_metre():
    """A 0.5 m route: the progress is the fraction of 0.5 m walked, as the single env's."""
    config = EnvConfig(max_steps=40, truncate_on_route_end=False)
    scenario = _short_route_scenario(0.5, 0, 1)
    single = FollowAheadEnv(config)
    single.reset(options={"scenario": scenario})
    batched = BatchedFollowAheadEnv(config, 1)
    batched.reset(options={"scenarios": [scenario]})
    for _ in range(15):
        walk = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
        info = batched.step(*walk)[4]
        expected = single.step({"robot_0": walk[0][0], "human_0": walk[1][0]})[4]["robot_0"]
        assert info["route_progress"][0] == expected["route_progress"]
    assert 0.0 < expected["route_progress"] <= 1.0


def test_the_route_index_looks_fifteen_points_ahead():
    env = BatchedFollowAheadEnv(EnvConfig(), 1)
    env.reset(seed=0)
    route = env.scenarios[0].route
    env.poses[0, PERSON, :2] = route[60]  # far ahead of index 0
    env._advance_progress()
    assert env.progress.tolist() == [14]


def test_defaults_bounds_and_the_person_planners_cruise_speed():
    config = EnvConfig(scenario=ScenarioConfig(person_speed=0.37))
    env = BatchedFollowAheadEnv(config)
    assert env.num_envs == 1
    assert env.planners[1].cruise_speed == 0.37
    assert env.planners[0].cruise_speed == config.robot.max_speed
    env.reset(seed=0)
    assert env.robot_goal_world.shape == (1, 2) and np.isnan(env.robot_goal_world).all()


def test_a_reset_mask_of_ints_is_read_as_booleans():
    env = BatchedFollowAheadEnv(EnvConfig(), 3)
    env.reset(seed=0)
    env.step(np.full((3, 2), 0.5), np.full((3, 2), 0.5))
    poses = env.poses.copy()
    env.reset(mask=[1, 0, 1])
    assert env.steps.tolist() == [0, 1, 0]
    np.testing.assert_array_equal(env.poses[1], poses[1])


def test_given_scenarios_are_used():
    config = EnvConfig()
    scenarios = [generate_scenario(config, 11), None]
    env = BatchedFollowAheadEnv(config, 2)
    env.reset(seed=0, options={"scenarios": scenarios})
    assert env.scenarios[0] is scenarios[0]
    assert env.scenarios[1] is not None


def test_a_step_with_no_turn_warns_nothing():
    """sin(x) / x at x = 0 is computed and discarded (``np.where``): no numpy warning."""
    env = BatchedFollowAheadEnv(EnvConfig(), 2)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(np.array([[0.5, 0.0], [0.5, 0.0]]), np.zeros((2, 2)))


def _raises(error, message: str):
    """``pytest.raises`` of ``error`` whose message contains ``message`` literally."""
    return pytest.raises(error, match=re.escape(message))


def test_the_errors_say_exactly_what_is_wrong():
    with _raises(
        ConfigError,
        "the batched env plans on lidar obstacles only; got "
        "planner_obstacles='ground_truth' (use FollowAheadEnv)",
    ):
        BatchedFollowAheadEnv(EnvConfig(planner_obstacles="ground_truth"))
    with _raises(
        ConfigError,
        "the batched env casts the analytic lidar; got lidar_backend='pymunk' "
        "(use FollowAheadEnv for the pymunk reference)",
    ):
        BatchedFollowAheadEnv(EnvConfig(lidar_backend="pymunk"))
    env = BatchedFollowAheadEnv(EnvConfig(), 3)
    finished = (
        "envs [0, 1, 2] have finished their episodes; reset them first (reset(mask=env.done))"
    )
    with pytest.raises(RuntimeError, match=f"^{re.escape(finished)}$"):
        env.step(np.zeros((3, 2)), np.zeros((3, 2)))
    with _raises(TypeError, "seed must be an int, a sequence of 3 entries or None"):
        env.reset(seed=3.5)
    with _raises(ValueError, "seed needs one entry per env (3), got 2"):
        env.reset(seed=[1, 2])
    with _raises(ValueError, "options['scenarios'] needs one entry per env (3), got 1"):
        env.reset(options={"scenarios": [None]})
    with _raises(TypeError, "env 1: a scenario must be a Scenario, got <class 'str'>"):
        env.reset(options={"scenarios": [None, "x", None]})
    env.reset(seed=0)
    with _raises(ActionError, "robot_0: actions are not numeric ("):
        env.step([["a", "b"]] * 3, np.zeros((3, 2)))
    bad = np.zeros((3, 2))
    bad[1:, 0] = np.nan
    with _raises(ActionError, "(envs with bad actions: [1, 2]; no env was stepped)"):
        env.step(np.zeros((3, 2)), bad)
