"""Geometry checked against pymunk's own queries and analytic formulas written here:
clearance to cylinders, boxes and walls separately (a clearance that ignores boxes, or walls,
fails), the info's robot_clearance, and agent-obstacle overlap under pushing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, parallel_env
from fa_marl.envs.world import World
from tests.contract_helpers import (
    analytic_clearance,
    box_distance,
    circle_distance,
    make_scenario,
    pymunk_clearance,
    wall_distance,
)

PERSON, ROBOT = (3.0, 3.0, 0.0), (4.5, 3.0, 0.0)
KINDS = {
    "cylinders": dict(circles=[(10.0, 10.0, 0.4), (14.0, 7.0, 0.25), (6.0, 14.0, 0.45)]),
    "boxes": dict(boxes=[(10.0, 10.0, 1.2, 0.5, 0.3), (14.0, 7.0, 0.4, 0.9, -1.1)]),
    "walls": dict(),
    "moving": dict(moving=[(10.0, 10.0, 0.4, 1.2, 0.5, 0.6)]),
}


def _points(n=400, seed=0):
    return np.random.default_rng(seed).uniform(0.05, 19.95, (n, 2))


def _near(scenario, n=200, seed=1):
    """Points close to (and inside) the obstacles."""
    rng = np.random.default_rng(seed)
    centres = [c[:2] for c in scenario.circles] + [b[:2] for b in scenario.boxes]
    centres += [m[:2] for m in scenario.moving]
    if not centres:
        return rng.uniform(0.01, 1.0, (n, 2))  # near the walls' corner
    pick = np.array(centres)[rng.integers(len(centres), size=n)]
    return pick + rng.uniform(-1.0, 1.0, (n, 2))


@pytest.mark.parametrize("kind", list(KINDS))
def test_world_clearance_agrees_with_pymunk_and_the_analytic_distance(kind):
    scenario = make_scenario(PERSON, ROBOT, **KINDS[kind])
    world = World(EnvConfig(), scenario)
    inside = 0
    for p in np.concatenate((_points(), _near(scenario))):
        expected = pymunk_clearance(world, p)
        assert world.clearance(p) == pytest.approx(expected, abs=1e-7)
        assert analytic_clearance(p, scenario) == pytest.approx(expected, abs=1e-7)
        inside += expected < 0
    if kind != "walls":
        assert inside > 5  # the negative (inside) branch was exercised


def test_each_kind_alone_decides_the_clearance_where_it_is_nearest():
    # A point 0.3 m from a box, 2 m from a cylinder, 5 m from the walls: a clearance that
    # ignores boxes would say 2.0 (the cylinder).
    scenario = make_scenario(
        PERSON, ROBOT, circles=[(10.0, 7.0, 0.5)], boxes=[(10.0, 10.0, 1.0, 1.0, 0.0)]
    )
    world = World(EnvConfig(), scenario)
    p = np.array([10.0, 10.8])
    assert box_distance(p, scenario.boxes[0]) == pytest.approx(0.3)
    assert circle_distance(p, scenario.circles[0]) == pytest.approx(3.3)
    assert world.clearance(p) == pytest.approx(0.3)
    # The box's corner region: the distance to a corner, not to a face's line.
    q = np.array([10.8, 10.9])
    assert world.clearance(q) == pytest.approx(math.hypot(0.3, 0.4))
    # A rotated box: 45 degrees, so its corner points along +x.
    rotated = make_scenario(PERSON, ROBOT, boxes=[(10.0, 10.0, 1.0, 1.0, math.pi / 4)])
    world = World(EnvConfig(), rotated)
    assert world.clearance(np.array([10.0 + math.sqrt(0.5) + 0.2, 10.0])) == pytest.approx(0.2)
    assert world.clearance(np.array([10.0, 10.0])) == pytest.approx(-0.5)  # depth at centre
    # The walls: nothing else near.
    world = World(EnvConfig(), make_scenario(PERSON, ROBOT))
    assert world.clearance(np.array([0.7, 9.0])) == pytest.approx(0.7)
    assert world.clearance(np.array([12.0, 19.6])) == pytest.approx(0.4)
    assert wall_distance((19.1, 3.0), 20.0) == pytest.approx(world.clearance(np.array([19.1, 3.0])))


def test_moving_obstacles_move_in_the_clearance():
    scenario = make_scenario(PERSON, ROBOT, **KINDS["moving"])
    config = EnvConfig()
    world = World(config, scenario)
    probe = np.array([10.5, 10.3])
    for step in range(1, 30):
        world.step(np.zeros((2, 2)))
        t = step * config.dt
        assert world.clearance(probe) == pytest.approx(pymunk_clearance(world, probe), abs=1e-6)
        assert world.clearance(probe) == pytest.approx(
            analytic_clearance(probe, scenario, t), abs=1e-6
        )


@pytest.mark.parametrize("seed", [0, 1])
def test_info_clearance_is_pymunks_surface_distance_minus_the_radius(seed):
    config = EnvConfig(
        scenario=ScenarioConfig(n_obstacles=(10, 10), n_moving_obstacles=2),
        terminate_on_obstacle_collision=False,
        terminate_on_lost=False,
        max_steps=50,
    )
    env = parallel_env(config)
    env.reset(seed=seed)
    assert len(env.scenario.boxes) and len(env.scenario.circles)
    rng = np.random.default_rng(seed)
    while env.agents:
        action = np.array([0.8, 0.0]) + rng.normal(0, 0.6, 2)
        _, _, _, _, infos = env.step({ROBOT_AGENT: action, HUMAN_AGENT: np.array([0.5, 0.0])})
        robot = env.world.poses()[0]
        surface = pymunk_clearance(env.world, robot)
        assert infos[ROBOT_AGENT]["robot_clearance"] == pytest.approx(surface - 0.25, abs=1e-6)


@pytest.mark.parametrize("kind", ["cylinders", "boxes", "walls"])
def test_pushing_into_obstacles_overlaps_them_by_under_3_cm(kind):
    # The robot is driven at full speed around and into the obstacles for 8 s; pymunk's
    # point query of its centre against each obstacle shape measures the overlap.
    obstacles = {
        "cylinders": dict(circles=[(7.0, 3.0, 0.4)]),
        "boxes": dict(boxes=[(7.0, 3.0, 1.0, 1.6, 0.6)]),
        "walls": dict(),
    }[kind]
    robot = (18.0, 3.0, 0.0) if kind == "walls" else (5.5, 3.0, 0.0)
    person = (16.0, 3.0, 0.0) if kind == "walls" else PERSON
    scenario = make_scenario(person, robot, **obstacles)
    config = EnvConfig(terminate_on_obstacle_collision=False, max_steps=80)
    env = parallel_env(config)
    env.reset(options={"scenario": scenario})
    touching, worst = 0, -1.0
    rng = np.random.default_rng(3)
    while env.agents:
        action = np.array([1.0, rng.uniform(-0.3, 0.3)])
        _, _, _, _, infos = env.step({ROBOT_AGENT: action, HUMAN_AGENT: np.zeros(2)})
        overlap = 0.25 - pymunk_clearance(env.world, env.world.poses()[0])
        worst = max(worst, overlap)
        touching += infos[ROBOT_AGENT]["robot_obstacle_collision"] == 1.0
    assert touching > 10
    assert worst < 0.03
