"""``BatchedFollowAheadEnv`` against N single ``FollowAheadEnv``s, and its kernels against
the single env's: the lidar, the DWA planner and the cost-to-go map.

The reference is always the single env's own code run env by env (an independent
implementation of the same contract: scalar Python and per-env numpy there, stacked and
culled arrays here)."""

import numpy as np
import pytest

from fa_marl.config import ConfigError, EnvConfig, ScenarioConfig
from fa_marl.envs import batched_planner
from fa_marl.envs.batched import BatchedFollowAheadEnv
from fa_marl.envs.batched_lidar import BatchedLidar
from fa_marl.envs.batched_planner import lidar_point_batch, plan_many
from fa_marl.envs.costmap import CostToGo, CostToGoBatch
from fa_marl.envs.follow_ahead import HUMAN_AGENT, INFO_KEYS, ActionError, FollowAheadEnv
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.lidar import Lidar, lidar_points, ray_angles
from fa_marl.envs.planner import DWAPlanner
from fa_marl.envs.scripted_human import ScriptedHuman

TOL = 1e-9
AGENTS = ("robot_0", "human_0")


def _config(**changes) -> EnvConfig:
    """Short episodes, moving obstacles: resets, collisions and every end happen often."""
    return EnvConfig(
        max_steps=60, scenario=ScenarioConfig(n_moving_obstacles=2, n_obstacles=(4, 10))
    ).replace(**changes)


def _assert_close(what, single, batched):
    single, batched = np.asarray(single, float), np.asarray(batched, float)
    assert single.shape == batched.shape, what
    gap = np.max(np.abs(single - batched), initial=0.0)
    assert gap <= TOL, f"{what}: batched differs from the single envs by {gap}"


def _assert_same_observations(what, single, batched):
    """Observations bit for bit: both envs compute them with the same compiled kernel."""
    single = np.stack(single)
    assert single.dtype == batched.dtype == np.float32, what
    np.testing.assert_array_equal(batched, single, err_msg=what)


def _run_side_by_side(config, n_envs, steps, robot_actions, seed=40, person=None):
    """Step N single envs and the batched env with the same actions; finished envs reset
    (singles: ``reset()``, continuing their streams; batched: ``reset(mask=done)``).
    Observations must agree exactly, the rest to ``TOL``. Returns the number of resets
    seen (contacts and the episode ends they cause: ``tests/test_batched_mutants.py``)."""
    singles = [FollowAheadEnv(config) for _ in range(n_envs)]
    single_obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    batched = BatchedFollowAheadEnv(config, n_envs)
    batched_obs, batched_info = batched.reset(seed=seed)
    for agent in AGENTS:
        _assert_same_observations(
            f"reset {agent}", [o[agent] for o in single_obs], batched_obs[agent]
        )
    rng = np.random.default_rng(seed)
    resets = 0
    for t in range(steps):
        robot = robot_actions(rng, n_envs)
        if person is None:
            human_single = human_batched = rng.uniform(-1, 1, (n_envs, 2))
        else:
            human_single = np.stack([person.act(o["human_0"]) for o in single_obs])
            human_batched = person.act_batch(batched_obs["human_0"])
        outs = [
            env.step({"robot_0": robot[i], "human_0": human_single[i]})
            for i, env in enumerate(singles)
        ]
        batched_obs, rewards, terminated, truncated, info = batched.step(robot, human_batched)
        for agent in AGENTS:
            _assert_same_observations(
                f"step {t} obs {agent}", [o[0][agent] for o in outs], batched_obs[agent]
            )
            _assert_close(f"step {t} reward {agent}", [o[1][agent] for o in outs], rewards[agent])
        _assert_close(f"step {t} terminated", [o[2]["robot_0"] for o in outs], terminated)
        _assert_close(f"step {t} truncated", [o[3]["robot_0"] for o in outs], truncated)
        for key in INFO_KEYS:
            _assert_close(f"step {t} info {key}", [o[4]["robot_0"][key] for o in outs], info[key])
        _assert_close(f"step {t} poses", [e.world.poses() for e in singles], batched.poses)
        single_obs = [o[0] for o in outs]
        if batched.done.any():
            done = np.flatnonzero(batched.done)
            resets += len(done)
            for i in done:
                single_obs[i] = singles[i].reset()[0]
            batched_obs, _ = batched.reset(mask=batched.done)
            for agent in AGENTS:
                _assert_same_observations(
                    f"step {t} reset {agent}", [o[agent] for o in single_obs], batched_obs[agent]
                )
    return resets


def test_velocity_actions_reproduce_single_envs_over_episodes_with_resets():
    resets = _run_side_by_side(_config(), 5, 220, lambda rng, n: rng.uniform(-1.3, 1.3, (n, 2)))
    assert resets >= 10  # whole episodes, ended by time limits and collisions


def test_goal_mode_and_scripted_person_reproduce_single_envs(monkeypatch):
    """Both agents plan every step; goals are drawn wide, so the cost-to-go fallback and the
    boxed-in choice are exercised (counted), not just the common path."""
    used = {"cost_to_go_rows": 0}
    original = batched_planner.CostToGoBatch

    def counting(goals, *args, **kwargs):
        used["cost_to_go_rows"] += len(goals)
        return original(goals, *args, **kwargs)

    monkeypatch.setattr(batched_planner, "CostToGoBatch", counting)
    config = _config(robot_action="goal", max_steps=80)
    resets = _run_side_by_side(
        config,
        6,
        200,
        lambda rng, n: np.clip(rng.normal([0.3, 0.0], 0.5, (n, 2)), -1, 1),
        person=ScriptedHuman(config),
    )
    assert resets >= 6
    assert used["cost_to_go_rows"] > 0


def test_int_seed_gives_env_i_the_single_envs_seed_plus_i_and_partial_reset_keeps_others():
    config = _config()
    batched = BatchedFollowAheadEnv(config, 3)
    batched.reset(seed=7)
    for i in range(3):
        single = FollowAheadEnv(config)
        single.reset(seed=7 + i)
        np.testing.assert_array_equal(single.scenario.route, batched.scenarios[i].route)
    batched.step(np.zeros((3, 2)), np.zeros((3, 2)))
    poses = batched.poses.copy()
    routes = [sc.route for sc in batched.scenarios]
    batched.reset(mask=np.array([False, True, False]))
    np.testing.assert_array_equal(batched.poses[[0, 2]], poses[[0, 2]])
    assert batched.steps.tolist() == [1, 0, 1]
    assert batched.scenarios[0].route is routes[0]
    assert not np.array_equal(batched.scenarios[1].route, routes[1])  # the stream went on


def test_batched_lidar_equals_the_single_lidar_exactly():
    """Random scenes with cylinders and boxes, origins anywhere (next to and inside
    bounding circles), full-circle and partial fields of view; each scene's moving circles
    (its two bodies, and in some scenes a third circle) NaN-padded to the longest list."""
    rng = np.random.default_rng(3)
    for fov in (2 * np.pi, np.radians(240)):
        angles = ray_angles(64, fov)
        n = 6
        batched = BatchedLidar(angles, 6.0, n)
        singles, poses = [], rng.uniform(0.5, 11.5, (n, 2, 3))
        moving = np.full((n, 3, 3), np.nan)
        poses[..., 2] = rng.uniform(-10, 10, (n, 2))
        for i in range(n):
            n_circles, n_boxes = rng.integers(0, 6, 2)
            circles = np.column_stack(
                (rng.uniform(0, 12, (n_circles, 2)), rng.uniform(0.1, 0.6, n_circles))
            )
            boxes = np.column_stack(
                (
                    rng.uniform(0, 12, (n_boxes, 2)),
                    rng.uniform(0.2, 1.5, (n_boxes, 2)),
                    rng.uniform(-3, 3, n_boxes),
                )
            )
            if len(boxes):  # an origin 5 cm from a box centre: inside its bounding circle
                poses[i, 0, :2] = boxes[0, :2] + 0.05
            batched.set_scene(i, circles, boxes, 12.0)
            singles.append(Lidar(angles, 6.0, circles, boxes, 12.0))
            moving[i, :2] = np.column_stack((poses[i, :, :2], [0.25, 0.2]))
            if i % 2:  # a moving cylinder 1 m ahead of the robot: always in its scan
                heading = poses[i, 0, 2]
                moving[i, 2, :2] = poses[i, 0, :2] + (np.cos(heading), np.sin(heading))
                moving[i, 2, 2] = 0.3
        ranges = batched.scan(poses, moving)
        for i in range(n):
            bodies = moving[i, : 2 + i % 2]
            np.testing.assert_array_equal(ranges[i], singles[i].scan(poses[i], bodies))


def _planner_cases():
    """(goal, points, velocity, goal velocity) in the agent's frame: hand-built situations."""
    ring = 0.45 * np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 40)), np.sin(a)], 1)
    wall = np.column_stack((np.full(30, 1.0), np.linspace(-1.5, 1.5, 30)))
    return [
        ("at the goal: stop", np.array([0.05, 0.0]), wall, (0.0, 0.0), (0.0, 0.0)),
        ("boxed in by a ring", np.array([2.0, 0.0]), ring, (0.0, 0.0), (0.0, 0.0)),
        ("goal behind a wall", np.array([2.5, 0.2]), wall, (0.3, 0.1), (0.0, 0.0)),
        ("moving goal, open", np.array([1.5, 0.5]), np.zeros((0, 2)), (0.5, 0.0), (0.4, 0.1)),
        ("goal behind, turning", np.array([-2.0, 0.3]), wall[:10], (0.0, 0.5), (0.0, 0.0)),
    ]


@pytest.mark.parametrize("case", _planner_cases(), ids=lambda c: c[0])
def test_plan_many_gives_the_single_planners_command(case):
    _, goal, points, velocity, goal_velocity = case
    config = EnvConfig()
    planner = DWAPlanner(config.robot, config.dt)
    angles = np.arctan2(points[:, 1], points[:, 0])
    ranges = np.hypot(points[:, 0], points[:, 1])
    geometry = lidar_points(ranges, angles, 10.0, planner.reach)
    expected = planner.plan(goal, geometry, velocity, np.asarray(goal_velocity))
    batch_points, real = lidar_point_batch(ranges[None], angles, 10.0, planner.reach)
    # the same agent twice, beside an agent with nothing around: rows must not mix
    got = plan_many(
        planner,
        np.stack([goal, goal, [3.0, 0.0]]),
        np.concatenate([batch_points, batch_points, np.full_like(batch_points, np.inf)]),
        np.concatenate([real, real, np.zeros_like(real)]),
        np.array([velocity, velocity, (0.0, 0.0)]),
        np.array([goal_velocity, goal_velocity, (0.0, 0.0)]),
    )
    np.testing.assert_array_equal(got[0], expected)
    np.testing.assert_array_equal(got[1], expected)
    alone = planner.plan(
        np.array([3.0, 0.0]), ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4))), (0.0, 0.0)
    )
    np.testing.assert_array_equal(got[2], alone)


def test_cost_to_go_batch_builds_each_rows_single_map():
    rng = np.random.default_rng(5)
    goals = rng.uniform(-4, 4, (5, 2))
    points = np.full((5, 30, 2), np.inf)
    real = np.zeros((5, 30), bool)
    for i, count in enumerate((30, 12, 0, 25, 5)):
        points[i, :count] = rng.uniform(-3, 3, (count, 2))
        real[i, :count] = True
    batch = CostToGoBatch(goals, points, real, 0.3, half_width=3.5)
    queries = rng.uniform(-3.5, 3.5, (5, 40, 2))
    costs, headings = batch(queries), batch.descent_heading(queries)
    for i in range(5):
        circles = np.column_stack((points[i, real[i]], np.zeros(real[i].sum())))
        single = CostToGo(goals[i], ObstacleGeometry(circles, np.zeros((0, 4))), 0.3, 3.5)
        np.testing.assert_array_equal(batch.grid[i], single.grid)
        np.testing.assert_array_equal(costs[i], single(queries[i]))
        np.testing.assert_array_equal(headings[i], single.descent_heading(queries[i]))


# -- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [0, -3, 2.5, True, "4"])
def test_bad_batch_sizes_are_refused(n):
    with pytest.raises(ValueError, match="num_envs"):
        BatchedFollowAheadEnv(EnvConfig(), n)


def test_ground_truth_planner_obstacles_are_refused_with_the_alternative():
    with pytest.raises(ConfigError, match="FollowAheadEnv"):
        BatchedFollowAheadEnv(EnvConfig(planner_obstacles="ground_truth"), 2)


def test_a_nan_action_names_its_env_and_moves_no_env():
    env = BatchedFollowAheadEnv(_config(), 4)
    env.reset(seed=0)
    poses, steps = env.poses.copy(), env.steps.copy()
    robot = np.zeros((4, 2))
    robot[2, 1] = np.nan
    with pytest.raises(ActionError, match=r"env 2: robot_0 action must be finite"):
        env.step(robot, np.zeros((4, 2)))
    np.testing.assert_array_equal(env.poses, poses)
    np.testing.assert_array_equal(env.steps, steps)
    env.step(np.zeros((4, 2)), np.zeros((4, 2)))  # the env is still usable
    assert env.steps.tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize("shape", [(3, 2), (4,), (4, 3), (2, 4, 2)])
def test_actions_of_the_wrong_shape_are_refused(shape):
    env = BatchedFollowAheadEnv(_config(), 4)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"human_0: actions must have shape \(4, 2\)"):
        env.step(np.zeros((4, 2)), np.zeros(shape))


def test_finished_envs_must_be_reset_before_stepping():
    env = BatchedFollowAheadEnv(_config(max_steps=1), 2)
    env.reset(seed=0)
    env.step(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match=r"envs \[0, 1\] have finished"):
        env.step(np.zeros((2, 2)), np.zeros((2, 2)))


def test_bad_reset_arguments_are_refused():
    env = BatchedFollowAheadEnv(_config(), 3)
    with pytest.raises(ValueError, match="never been reset"):
        env.reset(mask=np.array([True, False, True]))
    with pytest.raises(ValueError, match="one entry per env"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"mask must have shape \(3,\)"):
        env.reset(mask=np.ones(2, bool))
    env.reset(seed=0)
    routes = [sc.route for sc in env.scenarios]
    with pytest.raises(TypeError, match="env 1: a scenario must be a Scenario"):
        env.reset(options={"scenarios": [None, "corridor", None]})
    assert all(sc.route is r for sc, r in zip(env.scenarios, routes))  # no env restarted


def test_the_planning_bench_times_people_who_still_walk():
    """``fa-marl bench``'s planning workload times ``WALKING_STEPS`` from a reset: no person
    of the N = 64 batch has reached its route's end by then (in the bench's endless episodes
    a person then stands still and its planner idles, which made the figures flatter the
    batched env), while the same people do reach it if the episode goes on (the check can fail)."""
    from fa_marl.evaluation.scale_bench import WALKING_STEPS, _planning_agents

    env, human, goal = _planning_agents(64)
    observations, _ = env.reset(seed=0)
    finished = np.zeros(64, dtype=bool)
    for step in range(WALKING_STEPS + 400):
        observations, _, _, _, info = env.step(goal, human.act_batch(observations[HUMAN_AGENT]))
        finished |= info["route_done"] > 0
        if step < WALKING_STEPS:
            assert not finished.any(), f"envs {np.flatnonzero(finished)} ended their routes"
        elif finished.any():
            break
    assert finished.any()
