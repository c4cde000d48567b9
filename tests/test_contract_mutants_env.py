"""Tests written to kill surviving mutants of fa_marl/envs/follow_ahead.py (tools/mutation/run.sh).

Expected values are derived in the test: hand-built scenarios, frames written out again,
the documented state layout, the planner called on obstacles built by hand from the
scenario; docs/mutation/triage.md maps the survivors to these tests.
"""

import math

import numpy as np
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.geometry import ObstacleGeometry, box_corners
from fa_marl.envs.planner import DWAPlanner
from tests.contract_helpers import make_scenario, straight_route

PERSON = (8.0, 8.0, 0.3)
ROBOT = (9.2, 8.6, 0.1)


def _env(config=None, **scenario) -> FollowAheadEnv:
    env = FollowAheadEnv(config or EnvConfig())
    env.reset(options={"scenario": make_scenario(PERSON, ROBOT, **scenario)})
    return env


def _frame(points, pose):
    """World points (N, 2) in the frame of pose (x, y, theta), written out again."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(points, float) - pose[:2]
    return np.stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]), axis=1)


def test_action_space_is_the_unit_box_for_both_agents():
    env = FollowAheadEnv()
    for agent in (ROBOT_AGENT, HUMAN_AGENT):
        space = env.action_space(agent)
        assert space.shape == (2,)
        np.testing.assert_array_equal(space.low, [-1, -1])
        np.testing.assert_array_equal(space.high, [1, 1])


def test_render_needs_a_reset_then_draws_with_the_render_options_and_reuses_its_renderer():
    env = FollowAheadEnv(render_mode="rgb_array", render_options={"scale": 10.0})
    with pytest.raises(RuntimeError, match=r"^render\(\) before reset\(\)$"):
        env.render()
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    renderer = env._renderer
    assert env.render().shape == frame.shape and env._renderer is renderer
    other = FollowAheadEnv(render_mode="rgb_array", render_options={"scale": 20.0})
    other.reset(seed=0)
    big = other.render()
    assert big.shape[0] > 1.5 * frame.shape[0]  # the scale reached the renderer
    env.close()
    assert env._renderer is None
    assert env.render().shape == frame.shape  # a closed env draws again with a new renderer
    env.close()
    other.close()
    FollowAheadEnv().close()  # closing an env that never rendered is fine


def test_get_state_before_reset_names_the_problem():
    with pytest.raises(RuntimeError, match=r"^get_state\(\) before reset\(\)$"):
        FollowAheadEnv().get_state()


def test_set_state_rejects_an_incomplete_snapshot_and_names_what_is_missing():
    env = _env()
    snapshot = env.get_state()
    del snapshot["history"], snapshot["steps"]
    with pytest.raises(
        ValueError, match=r"^not a FollowAheadEnv snapshot: missing \['steps', 'history'\]$"
    ):
        env.set_state(snapshot)


def test_a_snapshot_is_not_changed_by_stepping_on():
    # Restore after the env has moved on: the continuation repeats (a shallow snapshot would
    # share the history arrays that step() shifts in place).
    env = _env()
    rng = np.random.default_rng(3)
    actions = [
        {ROBOT_AGENT: rng.uniform(-1, 1, 2), HUMAN_AGENT: rng.uniform(-1, 1, 2)} for _ in range(6)
    ]
    for a in actions[:2]:
        env.step(a)
    snapshot = env.get_state()
    first = [env.step(a)[0] for a in actions[2:]]
    for _ in range(2):  # and the snapshot stays valid for a second restore
        env.set_state(snapshot)
        again = [env.step(a)[0] for a in actions[2:]]
        for o1, o2 in zip(first, again):
            np.testing.assert_array_equal(o1[ROBOT_AGENT], o2[ROBOT_AGENT])
            np.testing.assert_array_equal(o1[HUMAN_AGENT], o2[HUMAN_AGENT])


def test_state_box_slot_radius_is_half_the_diagonal_and_progress_uses_a_short_route():
    route = straight_route(PERSON[0], PERSON[1], PERSON[2], 0.6)  # 0.6 m: 7 points
    config = EnvConfig(truncate_on_route_end=False)
    env = _env(config, route=route, boxes=[(3.0, 3.0, 2.0, 1.0, 0.4)])
    for _ in range(8):
        env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.array([1.0, 0.0])})
    state = env.state()
    assert env.route_index > 0
    assert state[12] == pytest.approx(env.route_index * 0.1 / 0.6, rel=1e-6)
    slot0 = 13 + 2 * env.config.guidance_waypoints
    np.testing.assert_allclose(
        state[slot0 : slot0 + 5], [1.0, 3.0, 3.0, math.sqrt(5) / 2, 1.0], rtol=1e-6
    )


@pytest.mark.parametrize("agent", [0, 1])
def test_drive_to_is_the_planner_on_the_true_geometry_in_the_agent_frame(agent):
    # planner_obstacles="ground_truth": cylinders, moving cylinders, the other agent's body,
    # box edges and the arena walls, all in the agent's frame; goal and goal velocity too.
    config = EnvConfig(planner_obstacles="ground_truth")
    moving = (11.0, 6.0, 0.3, 1.0, 0.5, 1.5)
    env = _env(config, circles=[(10.0, 9.0, 0.4)], boxes=[(7.0, 10.0, 1.0, 0.6, 0.2)],
               moving=[moving])  # fmt: skip
    for _ in range(3):
        env.step({ROBOT_AGENT: np.array([0.5, 0.2]), HUMAN_AGENT: np.array([0.4, -0.1])})
    poses = env.world.poses()
    pose, other = poses[agent], poses[1 - agent]
    limits = (config.robot, config.person)
    t = env.world.time
    mx = moving[0] + moving[3] * math.sin(moving[5] * t) * math.cos(moving[4])
    my = moving[1] + moving[3] * math.sin(moving[5] * t) * math.sin(moving[4])
    circles = np.array(
        [[10.0, 9.0, 0.4], [mx, my, 0.3], [other[0], other[1], limits[1 - agent].radius]]
    )
    local_circles = np.concatenate((_frame(circles[:, :2], pose), circles[:, 2:]), axis=1)
    corners = box_corners(7.0, 10.0, 1.0, 0.6, 0.2)
    edges = np.concatenate((corners, np.roll(corners, -1, axis=0)), axis=1)
    s = env.scenario.arena_size
    walls = np.array([[0, 0, s, 0], [s, 0, s, s], [s, s, 0, s], [0, s, 0, 0]], float)
    segments = np.concatenate((edges, walls))
    local_segments = np.concatenate(
        (_frame(segments[:, :2], pose), _frame(segments[:, 2:], pose)), axis=1
    )
    goal_world = pose[:2] + np.array([1.5, -0.8])
    goal_velocity = np.array([0.3, 0.2])
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    local_velocity = np.array(
        [
            c * goal_velocity[0] + sn * goal_velocity[1],
            -sn * goal_velocity[0] + c * goal_velocity[1],
        ]
    )
    planner = DWAPlanner(
        limits[agent], config.dt, cruise_speed=None if agent == 0 else config.scenario.person_speed
    )
    obstacles = ObstacleGeometry(local_circles, local_segments)
    used = env._obstacles_for_planner(agent, pose, planner.reach)  # what the planner gets
    np.testing.assert_allclose(used.circles, local_circles, atol=1e-9)
    key = lambda segs: sorted(map(tuple, np.round(segs, 9)))  # noqa: E731
    assert key(used.segments) == key(local_segments) or key(used.segments) == key(
        np.concatenate((local_segments[:, 2:], local_segments[:, :2]), axis=1)
    )
    velocity = tuple(env.world.velocity[agent])
    goal = _frame(goal_world[None], pose)[0]
    expected = planner.plan(goal, obstacles, velocity, local_velocity)
    got = env.drive_to(goal_world, agent, goal_velocity)
    assert got == pytest.approx(expected, abs=1e-9)
    assert env.drive_to(goal_world, agent) == pytest.approx(
        planner.plan(goal, obstacles, velocity, None), abs=1e-9
    )


def _slew(target, previous, limits, dt):
    """The world's command law written out again: clip to the limits, then the accel step."""
    v = min(max(target[0], -limits.max_reverse_speed), limits.max_speed)
    w = min(max(target[1], -limits.max_turn_rate), limits.max_turn_rate)
    dv, dw = limits.max_accel * dt, limits.max_turn_accel * dt
    return (min(max(v, previous[0] - dv), previous[0] + dv),
            min(max(w, previous[1] - dw), previous[1] + dw))  # fmt: skip


@pytest.mark.parametrize("action", [(0.1, 0.2), (-0.3, -0.1), (0.0, 0.05)])
def test_velocity_actions_scale_to_the_documented_limits(action):
    # [-1, 1] -> [-max_reverse_speed, max_speed] (a negative action scales max_reverse_speed)
    # and [-max_turn_rate, max_turn_rate]; small actions stay inside one step's accel limit.
    env = _env()
    cfg = env.config
    env.step({ROBOT_AGENT: np.array(action), HUMAN_AGENT: np.array(action)})
    for i, limits in enumerate((cfg.robot, cfg.person)):
        speed = limits.max_speed if action[0] >= 0 else limits.max_reverse_speed
        mapped = (action[0] * speed, action[1] * limits.max_turn_rate)
        np.testing.assert_allclose(env.world.command[i], _slew(mapped, (0, 0), limits, cfg.dt))
    assert env.world.command[0, 0] == pytest.approx(action[0] * (0.8 if action[0] >= 0 else 0.4))


def test_goal_actions_drive_to_a_goal_held_in_the_moving_person_frame():
    # The goal a * goal_range in the person's frame; its velocity is the person's v along the
    # heading plus w x (goal - person): the planner is asked for that moving goal.
    env = _env(EnvConfig(robot_action="goal"))
    cfg = env.config
    rng = np.random.default_rng(5)
    for k in range(6):
        action = rng.uniform(-1, 1, 2) * 0.5
        poses = env.world.poses()
        person = poses[1]
        v, w = env.world.velocity[1]
        c, s = math.cos(person[2]), math.sin(person[2])
        g = action * cfg.goal_range
        goal = person[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        off = goal - person[:2]
        goal_velocity = np.array([v * c - w * off[1], v * s + w * off[0]])
        planned = env.drive_to(goal, 0, goal_velocity)
        previous = env.world.command[0].copy()
        env.step({ROBOT_AGENT: action, HUMAN_AGENT: np.array([0.8, 0.6 if k < 3 else -0.6])})
        np.testing.assert_allclose(env.robot_goal_world, goal, atol=1e-9)
        np.testing.assert_allclose(
            env.world.command[0], _slew(planned, previous, cfg.robot, cfg.dt), atol=1e-9
        )


def test_route_progress_jumps_at_most_1_4_m_ahead_in_a_step():
    # The route starts 2 m behind the person: the first step moves the index to the nearest
    # point within 1.4 m (14 samples of 0.1 m), i.e. index 14, not further.
    route = straight_route(PERSON[0] - 2 * math.cos(PERSON[2]), PERSON[1] - 2 * math.sin(PERSON[2]),
                           PERSON[2], 12.0)  # fmt: skip
    env = _env(route=route)
    env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})
    assert env.route_index == 14


def test_the_route_ends_only_near_its_last_point_in_both_coordinates():
    # The person stands level with the route's end in x but 1 m beside it: not finished.
    route = straight_route(PERSON[0] - 6.0, PERSON[1] + 1.0, 0.0, 6.0)  # ends 1 m "above"
    env = _env(route=route)
    _, _, term, trunc, _ = env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})
    assert not term[ROBOT_AGENT] and not trunc[ROBOT_AGENT]


@pytest.mark.parametrize("moving", [0, 2])
def test_the_pymunk_lidar_backend_agrees_with_the_analytic_one(moving):
    # lidar_backend="pymunk" casts with segment_query_first, skipping each agent's own body;
    # the analytic lidar (checked against pymunk in test_lidar.py) must give the same scan.
    circles = [(10.0, 9.0, 0.4), (6.0, 8.0, 0.5)]
    movers = [(11.0, 6.0, 0.3, 1.0, 0.5, 1.5), (5.0, 11.0, 0.4, 0.8, 2.0, 1.0)][:moving]
    boxes = [(7.0, 10.0, 1.0, 0.6, 0.2)]
    a = _env(EnvConfig(lidar_backend="pymunk"), circles=circles, boxes=boxes, moving=movers)
    b = _env(EnvConfig(), circles=circles, boxes=boxes, moving=movers)
    for _ in range(4):
        step = {ROBOT_AGENT: np.array([0.5, 0.3]), HUMAN_AGENT: np.array([0.4, -0.2])}
        oa, ob = a.step(step)[0], b.step(step)[0]
        assert a.lidar_ranges.shape == (2, a.config.lidar_rays)
        np.testing.assert_allclose(a.lidar_ranges, b.lidar_ranges, atol=1e-6)
        np.testing.assert_allclose(oa[HUMAN_AGENT], ob[HUMAN_AGENT], atol=1e-6)
    assert (a.lidar_ranges < a.config.lidar_range).any()


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_observations_slot_by_slot_with_clipping_and_a_short_route():
    # The robot 8 m ahead-left of the person (beyond position_scale: clipped to 1) and turned
    # 4 rad from it (wrapped); a 0.8 m route, so late guidance points sit on its last point.
    config = EnvConfig(terminate_on_lost=False, truncate_on_route_end=False, best_distance=2.5)
    person = (8.0, 8.0, 0.3)
    robot = (8.0 + 8 * math.cos(0.5), 8.0 + 8 * math.sin(0.5), 0.3 + 4.0)
    route = straight_route(person[0], person[1], person[2], 0.8)
    env = FollowAheadEnv(config)
    env.reset(options={"scenario": make_scenario(person, robot, route=route, arena=30.0)})
    for _ in range(3):
        obs, _, _, _, infos = env.step(
            {ROBOT_AGENT: np.array([0.3, -0.4]), HUMAN_AGENT: np.array([0.9, 0.5])}
        )
    cfg = env.config
    poses = env.world.poses()
    p, r = poses[1], poses[0]
    rel = _wrap(r[2] - p[2])
    vel = env.world.velocity / [[cfg.robot.max_speed, cfg.robot.max_turn_rate],
                                [cfg.person.max_speed, cfg.person.max_turn_rate]]  # fmt: skip
    human, hl = obs[HUMAN_AGENT], env.human_layout.slices
    np.testing.assert_allclose(human[hl["lidar"]], env.lidar_ranges[1] / cfg.lidar_range, 1e-6)
    stride = cfg.guidance_spacing / 0.1
    idx = [min(env.route_index + round(stride * k), len(route) - 1)
           for k in range(1, cfg.guidance_waypoints + 1)]  # fmt: skip
    guidance = np.clip(_frame(route[idx], p) / cfg.position_scale, -1, 1).ravel()
    np.testing.assert_allclose(human[hl["route_guidance"]], guidance, atol=1e-6)
    robot_xy = np.clip(_frame(r[None, :2], p)[0] / cfg.position_scale, -1, 1)
    np.testing.assert_allclose(
        human[hl["robot_pose"]], [*robot_xy, math.sin(rel), math.cos(rel)], atol=1e-6
    )
    assert robot_xy[0] == 1.0  # the clip acted
    np.testing.assert_allclose(human[hl["velocity"]], np.clip(vel[1], -1, 1), atol=1e-6)
    rob, rl = obs[ROBOT_AGENT], env.robot_layout.slices
    assert rob[rl["relative_heading"]][0] == pytest.approx(rel / math.pi, abs=1e-6)
    np.testing.assert_allclose(rob[rl["robot_velocity"]], np.clip(vel[0], -1, 1), atol=1e-6)
    np.testing.assert_allclose(rob[rl["person_velocity"]], np.clip(vel[1], -1, 1), atol=1e-6)
    np.testing.assert_allclose(rob[rl["previous_action"]], [0.3, -0.4], atol=1e-6)
    np.testing.assert_allclose(rob[rl["lidar"]], env.lidar_ranges[0] / cfg.lidar_range, 1e-6)
    assert np.abs(rob[rl["robot_history"]]).max() == 1.0  # 8 m / 6 m, clipped
    # infos: the documented keys; the front zone at this episode's best distance (2.5 m)
    info = infos[ROBOT_AGENT]
    assert set(info) == {"distance", "bearing_deg", "in_front_zone", "person_collision",
                         "robot_obstacle_collision", "person_obstacle_collision", "lost",
                         "robot_clearance", "route_progress", "route_done", "step"}  # fmt: skip
    assert info["route_progress"] == pytest.approx(env.route_index * 0.1 / 0.8)


def test_the_front_zone_info_follows_the_configured_best_distance():
    # Robot 2.5 m straight ahead of the person: in the zone at best 2.5, not at best 1.5.
    for best, inside in ((2.5, 1.0), (1.5, 0.0)):
        env = FollowAheadEnv(EnvConfig(best_distance=best))
        _, infos = env.reset(options={"scenario": make_scenario((8, 8, 0), (10.5, 8, 0))})
        assert infos[ROBOT_AGENT]["in_front_zone"] == inside


def test_drive_to_in_lidar_mode_plans_around_the_agents_own_lidar_returns():
    # planner_obstacles="lidar": the obstacles are the rays' hit points closer than the
    # planner's reach, as zero-radius circles in the agent's frame, and no segments.
    config = EnvConfig(planner_obstacles="lidar")
    env = _env(config, circles=[(10.0, 9.0, 0.4), (8.8, 7.2, 0.3)])
    env.step({ROBOT_AGENT: np.array([0.3, 0.2]), HUMAN_AGENT: np.array([0.4, -0.1])})
    for agent, limits in ((0, config.robot), (1, config.person)):
        planner = DWAPlanner(
            limits, config.dt, cruise_speed=None if agent == 0 else config.scenario.person_speed
        )
        r, a = env.lidar_ranges[agent], env.ray_angles
        keep = (r < config.lidar_range - 1e-6) & (r < planner.reach)
        assert keep.any()
        points = np.stack((r[keep] * np.cos(a[keep]), r[keep] * np.sin(a[keep]), 0 * r[keep]), 1)
        pose = env.world.poses()[agent]
        goal_world = pose[:2] + np.array([2.0, 0.5])
        goal = _frame(goal_world[None], pose)[0]
        velocity = tuple(env.world.velocity[agent])
        expected = planner.plan(goal, ObstacleGeometry(points, np.zeros((0, 4))), velocity)
        used = env._obstacles_for_planner(agent, pose, planner.reach)  # what the planner gets
        np.testing.assert_allclose(used.circles, points, atol=1e-9)
        assert used.segments.shape == (0, 4)
        assert env.drive_to(goal_world, agent) == pytest.approx(expected, abs=1e-9)


def test_error_messages_name_the_offending_type_and_the_finished_episode():
    env = _env()
    with pytest.raises(
        TypeError, match=r"^options\['scenario'\] must be a Scenario, got <class 'str'>$"
    ):
        env.reset(options={"scenario": "a string"})
    env = _env()
    with pytest.raises(ValueError, match=r"got <class 'list'>$"):
        env.step([np.zeros(2), np.zeros(2)])
    env = FollowAheadEnv(EnvConfig(max_steps=1))
    env.reset(seed=0)
    env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})
    with pytest.raises(
        RuntimeError, match=r"^step\(\) called on a finished episode; call reset\(\) first$"
    ):
        env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})


def test_spaces_attributes_and_reset_values_before_and_after_reset():
    env = FollowAheadEnv()
    assert env.agents == [] and env.scenario is None and env.world is None
    for agent, layout in ((ROBOT_AGENT, env.robot_layout), (HUMAN_AGENT, env.human_layout)):
        space = env.observation_space(agent)
        low = np.full(layout.size, -1.0, np.float32)
        low[layout.slices["lidar"]] = 0.0  # ranges / lidar_range are never negative
        np.testing.assert_array_equal(space.low, low)
        np.testing.assert_array_equal(space.high, np.ones(layout.size, np.float32))
    assert np.all(env.state_space.low == -np.inf) and np.all(env.state_space.high == np.inf)
    observations, infos = env.reset(seed=11)
    assert env.scenario.seed == int(np.random.default_rng(11).integers(2**31))  # the stream
    for agent in (ROBOT_AGENT, HUMAN_AGENT):
        assert observations[agent].dtype == np.float32
        assert env.observation_space(agent).contains(observations[agent])
        for key in ("person_collision", "robot_obstacle_collision", "person_obstacle_collision"):
            assert infos[agent][key] == 0.0  # nothing touched at reset
    assert env.state_space.contains(env.state())
    assert env.last_rewards == {ROBOT_AGENT: 0.0, HUMAN_AGENT: 0.0}


def test_the_analytic_lidar_sees_the_arena_walls():
    # The robot 1 m from the west wall, facing it: the ray along its heading returns 1 m.
    env = FollowAheadEnv(EnvConfig(terminate_on_lost=False))
    env.reset(options={"scenario": make_scenario((6.0, 10.0, 0.0), (1.0, 10.0, math.pi))})
    ahead = int(np.argmin(np.abs(env.ray_angles)))
    assert env.lidar_ranges[0, ahead] == pytest.approx(1.0, abs=1e-9)


def test_human_render_mode_draws_at_reset_and_at_each_step():
    env = FollowAheadEnv(render_mode="human")  # headless: SDL's dummy driver (conftest)
    env.reset(seed=0)
    assert env._renderer is not None
    env.close()
    env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})
    assert env._renderer is not None
    env.close()


def test_a_snapshot_keeps_its_own_scenario_stream():
    # reset() after a restore draws the scenario that followed the snapshot, even when the
    # env drew other scenarios in between.
    env = FollowAheadEnv()
    env.reset(seed=4)
    snapshot = env.get_state()
    env.reset()
    following = env.scenario.seed
    env.reset()
    env.reset()
    env.set_state(snapshot)
    env.reset()
    assert env.scenario.seed == following


def test_out_of_range_actions_are_clipped_and_far_positions_clip_to_minus_one():
    # Actions beyond [-1, 1] are clipped (previous_action shows it); the robot 8 m behind the
    # person gives history and pose entries of -8/6, clipped to -1.
    env = FollowAheadEnv(EnvConfig(terminate_on_lost=False))
    env.reset(options={"scenario": make_scenario((12.0, 10.0, 0.0), (4.0, 10.0, 0.0))})
    obs = env.step({ROBOT_AGENT: np.array([-1.5, 1.7]), HUMAN_AGENT: np.array([-3.0, 2.0])})[0]
    rl, hl = env.robot_layout.slices, env.human_layout.slices
    np.testing.assert_array_equal(obs[ROBOT_AGENT][rl["previous_action"]], [-1.0, 1.0])
    assert obs[ROBOT_AGENT][rl["robot_history"]].min() == -1.0
    assert obs[HUMAN_AGENT][hl["robot_pose"]][0] == -1.0
    np.testing.assert_allclose(env.world.command[1], [0.0, env.config.person.max_turn_accel * 0.1])
