"""Obstacles really stop the agents; scenarios are seeded, non-overlapping and passable."""

import itertools
import math

import numpy as np
import pytest

from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.scenario import generate_scenario

OVERLAP_TOLERANCE = 0.03  #: m; pymunk resolves contacts iteratively


def _overlap(env) -> float:
    """Deepest overlap (m) of either agent into an obstacle or wall, now."""
    poses = env.world.poses()
    worst = 0.0
    for agent, radius in ((0, env.config.robot.radius), (1, env.config.person.radius)):
        clearance = env.world.clearance(poses[agent, :2]) - radius
        worst = max(worst, -clearance)
    return worst


@pytest.mark.parametrize("policy", ["random", "maximal"])
def test_no_agent_ends_a_step_inside_an_obstacle(policy):
    config = EnvConfig(
        max_steps=300,
        terminate_on_obstacle_collision=False,
        terminate_on_person_collision=False,
        terminate_on_lost=False,
        truncate_on_route_end=False,
        scenario=ScenarioConfig(n_obstacles=(10, 10), n_moving_obstacles=2),
    )
    rng = np.random.default_rng(1)
    worst, contacts = 0.0, 0
    for seed in range(12):
        env = FollowAheadEnv(config)
        env.reset(seed=seed)
        while env.agents:
            if policy == "random":  # mostly forward, so that the agents travel
                actions = {a: rng.uniform([-0.2, -1], [1, 1]) for a in env.agents}
            else:  # full speed ahead, turning hard one way per episode
                turn = 1.0 if seed % 2 else -1.0
                actions = {a: np.array([1.0, turn * 0.3]) for a in env.agents}
            _, _, _, _, infos = env.step(actions)
            contacts += int(infos[ROBOT_AGENT]["robot_obstacle_collision"])
            worst = max(worst, _overlap(env))
    assert contacts > 0  # the agents did run into things
    assert worst < OVERLAP_TOLERANCE


def test_contacts_are_reported():
    config = EnvConfig(terminate_on_obstacle_collision=False, truncate_on_route_end=False)
    env = FollowAheadEnv(config.replace(scenario=ScenarioConfig(n_obstacles=(0, 0))))
    env.reset(seed=0)
    seen = set()
    for _ in range(400):
        _, rewards, _, _, infos = env.step(
            {ROBOT_AGENT: np.array([1.0, 0.0]), HUMAN_AGENT: np.array([1.0, 0.0])}
        )
        info = infos[HUMAN_AGENT]
        if info["robot_obstacle_collision"]:
            seen.add("robot_obstacle")
            assert rewards[ROBOT_AGENT] == config.obstacle_collision_reward
        if info["person_obstacle_collision"]:
            seen.add("person_obstacle")
        if len(seen) == 2:
            break
    assert seen == {"robot_obstacle", "person_obstacle"}  # both walked into the walls


def test_robot_person_contact_ends_the_episode():
    env = FollowAheadEnv(EnvConfig(scenario=ScenarioConfig(start_placement="ahead")))
    env.reset(seed=0)
    terminated = False
    for _ in range(100):  # the person walks straight into the robot, which waits
        _, _, terms, _, infos = env.step(
            {ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.array([1.0, 0.0])}
        )
        if terms[ROBOT_AGENT]:
            terminated = True
            break
    assert terminated and infos[ROBOT_AGENT]["person_collision"] == 1.0


def test_scenarios_are_seeded():
    config = EnvConfig()
    a, b = generate_scenario(config, 42), generate_scenario(config, 42)
    for field in ("route", "circles", "boxes", "moving", "robot_start", "person_start"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert a.route_type == b.route_type
    c = generate_scenario(config, 43)
    assert not np.array_equal(a.route, c.route)


@pytest.mark.parametrize(
    ("route", "placement"), list(itertools.product(ROUTE_TYPES, START_PLACEMENTS))
)
def test_layouts_are_valid(route, placement):
    sc_config = ScenarioConfig(route_type=route, start_placement=placement, n_obstacles=(10, 10))
    config = EnvConfig(scenario=sc_config)
    for seed in range(3):
        sc = generate_scenario(config, seed)
        assert sc.route_type == route and sc.start_placement == placement
        assert sc.n_obstacles == 10
        size = sc.arena_size
        assert (sc.route > 0).all() and (sc.route < size).all()
        length = np.linalg.norm(np.diff(sc.route, axis=0), axis=1).sum()
        assert length == pytest.approx(sc_config.route_length, abs=0.11)
        bounds = [(x, y, r) for x, y, r in sc.circles]
        bounds += [(x, y, 0.5 * math.hypot(w, h)) for x, y, w, h, _ in sc.boxes]
        for (x1, y1, r1), (x2, y2, r2) in itertools.combinations(bounds, 2):
            assert math.hypot(x1 - x2, y1 - y2) >= r1 + r2 + sc_config.min_gap - 1e-9
        geometry = ObstacleGeometry(sc.circles, sc.box_segments())
        assert geometry.clearance(sc.route).min() >= sc_config.route_clearance - 1e-9
        for start, radius in ((sc.robot_start, 0.25), (sc.person_start, 0.2)):
            assert geometry.clearance(start[:2]) > radius + 0.5
        expected = {"ahead": 1.5, "beside_left": 1.5, "beside_right": 1.5, "behind": 1.5}
        gap = np.linalg.norm(sc.robot_start[:2] - sc.person_start[:2])
        assert gap == pytest.approx(expected.get(placement, sc_config.far_distance))
