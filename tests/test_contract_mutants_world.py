"""Tests written to kill surviving mutants of fa_marl/envs/world.py (tools/mutation/run.sh).

Expected values come from the config's limits (the slew-rate law written out again), hand
geometry of hand-built scenes, the Scenario's documented law of motion for moving cylinders,
and pymunk's own queries; docs/mutation/triage.md maps the survivors to these tests.
"""

import copy
import math

import numpy as np
import pymunk
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs.world import World
from tests.contract_helpers import circle_distance, make_scenario

ARENA = 20.0
ROBOT_START = (5.0, 5.0, 0.0)
PERSON_START = (10.0, 10.0, 0.0)


def _world(**kw) -> World:
    return World(EnvConfig(), make_scenario(PERSON_START, ROBOT_START, arena=ARENA, **kw))


def _ramp(target: float, step: float, k: int) -> float:
    """Slew-rate limited command after k control steps from rest: k * step, capped."""
    return math.copysign(min(abs(target), k * step), target)


def test_agent_bodies_carry_the_configured_mass_and_an_infinite_moment():
    # AgentLimits.mass is the body's mass; the module promises infinite moments (no spin).
    world = _world()
    for body, limits in zip(world.bodies, (world.config.robot, world.config.person)):
        assert body.mass == limits.mass
        assert body.moment == math.inf


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_commands_ramp_at_the_acceleration_limits_and_the_heading_follows(sign):
    world = _world()
    cfg = world.config
    robot, person = cfg.robot, cfg.person
    desired = np.array([[robot.max_speed, sign * 10.0], [person.max_speed, -sign * 10.0]])
    heading = np.array([ROBOT_START[2], PERSON_START[2]])
    for k in range(1, 8):
        world.step(desired)
        expected = [
            [_ramp(robot.max_speed, robot.max_accel * cfg.dt, k),
             _ramp(sign * robot.max_turn_rate, robot.max_turn_accel * cfg.dt, k)],
            [_ramp(person.max_speed, person.max_accel * cfg.dt, k),
             _ramp(-sign * person.max_turn_rate, person.max_turn_accel * cfg.dt, k)],
        ]  # fmt: skip
        np.testing.assert_allclose(world.command, expected, atol=1e-12)
        # Infinite moment: the heading turns by exactly the commanded rate times dt.
        heading += np.array(expected)[:, 1] * cfg.dt
        np.testing.assert_allclose(world.poses()[:, 2], heading, atol=1e-9)
        np.testing.assert_allclose(world.velocity[:, 1], np.array(expected)[:, 1], atol=1e-9)
        # The drive pulls the body at the commanded speed, a substep or so behind (<= 25%).
        np.testing.assert_allclose(world.velocity[:, 0], np.array(expected)[:, 0], rtol=0.25)


def test_contacts_are_reported_only_for_the_step_they_happen_in():
    # The robot drives into a cylinder 1 m ahead, touches it, then backs away.
    world = _world(circles=[(6.5, 5.0, 0.25)])
    seen = False
    for _ in range(40):
        contacts = world.step(np.array([[0.5, 0.0], [0.0, 0.0]]))
        seen |= contacts["robot_obstacle"]
    assert seen
    for _ in range(40):
        contacts = world.step(np.array([[-0.3, 0.0], [0.0, 0.0]]))
    gap = circle_distance(world.poses()[0], (6.5, 5.0, 0.25)) - world.config.robot.radius
    assert gap > 0.2
    assert not any(contacts.values())


def test_contacts_flagged_in_a_row_go_to_their_kind_and_only_there():
    """``flag_contacts_in``: the robot touches a cylinder, the person another, the robot the
    person; each sets its own slot of the row (robot_obstacle, robot_person,
    person_obstacle), and ``step`` reports none of them."""
    world = _world(circles=[(6.5, 5.0, 0.25)])
    row = np.zeros(3, bool)
    world.flag_contacts_in(row)
    for _ in range(40):
        contacts = world.step(np.array([[0.5, 0.0], [0.0, 0.0]]))
        assert not any(contacts.values())  # reported in the row instead
    assert row.tolist() == [True, False, False]
    row[:] = False
    person_ahead = _world(circles=[(14.0, 10.0, 0.25)])  # a cylinder 4 m ahead of the person
    person_ahead.flag_contacts_in(row)
    for _ in range(120):
        person_ahead.step(np.array([[0.0, 0.0], [0.6, 0.0]]))
    assert row.tolist() == [False, False, True]
    row[:] = False
    person_in_front = World(EnvConfig(), make_scenario((7.0, 5.0, 0.0), ROBOT_START, arena=ARENA))
    person_in_front.flag_contacts_in(row)
    for _ in range(60):
        person_in_front.step(np.array([[0.5, 0.0], [0.0, 0.0]]))
    assert row.tolist() == [False, True, False]


def test_wall_segments_are_the_four_inner_faces_of_the_arena():
    segments = _world().wall_segments()
    assert segments.shape == (4, 4)
    corners = {(0.0, 0.0), (ARENA, 0.0), (ARENA, ARENA), (0.0, ARENA)}
    sides = {frozenset(((x0, y0), (x1, y1))) for x0, y0, x1, y1 in segments.tolist()}
    expected = {
        frozenset(((0.0, 0.0), (ARENA, 0.0))),
        frozenset(((ARENA, 0.0), (ARENA, ARENA))),
        frozenset(((ARENA, ARENA), (0.0, ARENA))),
        frozenset(((0.0, ARENA), (0.0, 0.0))),
    }
    assert sides == expected
    assert {p for side in sides for p in side} == corners


def test_obstacle_geometry_holds_cylinders_moving_cylinders_now_and_box_edges():
    # moving: x, y, radius, amplitude, direction, omega; at centre + A sin(w t) (cos, sin)(dir)
    moving = (12.0, 3.0, 0.3, 1.0, math.pi / 2, 2.0)
    world = _world(circles=[(3.0, 12.0, 0.5)], boxes=[(15.0, 15.0, 2.0, 1.0, 0.0)], moving=[moving])
    for _ in range(4):
        world.step(np.zeros((2, 2)))
    t = 4 * world.config.dt
    geometry = world.obstacle_geometry()
    offset = 1.0 * math.sin(2.0 * t)
    np.testing.assert_allclose(
        geometry.circles, [[3.0, 12.0, 0.5], [12.0, 3.0 + offset, 0.3]], atol=1e-9
    )
    # the box's four edges (x in [14, 16], y in [14.5, 15.5]), in any order and direction
    sides = {
        frozenset((tuple(np.round(s[:2], 9)), tuple(np.round(s[2:], 9)))) for s in geometry.segments
    }
    a, b, c, d = (14.0, 14.5), (16.0, 14.5), (16.0, 15.5), (14.0, 15.5)
    assert sides == {frozenset(e) for e in ((a, b), (b, c), (c, d), (d, a))}
    assert len(_world().obstacle_geometry().circles) == 0  # no moving ones: none added


def test_own_shape_filter_hides_exactly_that_agents_body_from_queries():
    world = _world()
    poses = world.poses()
    shapes = [next(iter(body.shapes)) for body in world.bodies]
    for agent in (0, 1):
        own = poses[agent, :2]
        other = poses[1 - agent, :2]
        f = world.own_shape_filter(agent)
        hit = world.space.point_query_nearest(tuple(own), 0.0, f)
        assert hit is None or hit.shape is not shapes[agent]
        seen = world.space.point_query_nearest(tuple(other), 0.0, f)
        assert seen is not None and seen.shape is shapes[1 - agent]
        # a ray from the agent's centre toward the other agent hits the other's body first
        ray = world.space.segment_query_first(tuple(own), tuple(other), 0.0, f)
        assert ray is not None and ray.shape is shapes[1 - agent]


def test_deepcopy_keeps_shared_references_shared():
    world = _world(moving=[(12.0, 3.0, 0.3, 1.0, 0.0, 2.0)])
    a, b = copy.deepcopy([world, world])
    assert a is b and a is not world
    clone, space = copy.deepcopy([world, world.space])
    assert clone.space is space and space is not world.space
    assert isinstance(clone.space, pymunk.Space)


def test_moving_circles_is_m_by_3_even_when_empty():
    assert _world().moving_circles().shape == (0, 3)
    world = _world(moving=[(12.0, 3.0, 0.3, 1.0, 0.0, 2.0), (4.0, 14.0, 0.4, 0.5, 1.0, 1.0)])
    np.testing.assert_allclose(world.moving_circles(), [[12.0, 3.0, 0.3], [4.0, 14.0, 0.4]])


@pytest.mark.parametrize("turn", [1.0, -0.5, 0.0])
def test_a_steady_step_moves_along_the_chords_of_the_unicycle_arc(turn):
    # At a steady (v, w) the drive moves the body along the chord of the unicycle arc of each
    # control step: speed v sin(w dt / 2) / (w dt / 2), direction the mid-step heading.
    # pymunk integrates positions before it applies the drive's impulse, so the first of the
    # `substeps` substeps still follows the previous step's chord (heading w dt earlier).
    world = _world()
    cfg = world.config
    h = cfg.dt / cfg.substeps
    v, w = 0.8 * cfg.robot.max_speed, turn * cfg.robot.max_turn_rate
    half = w * cfg.dt / 2
    speed = v * (math.sin(half) / half if w else 1.0)
    desired = np.array([[v, w], [0.0, 0.0]])
    for _ in range(15):  # ramp up to (v, w)
        world.step(desired)
    for _ in range(3):
        x0, y0, a0 = world.poses()[0]
        world.step(desired)
        x1, y1, a1 = world.poses()[0]
        before, now = a0 - half, a0 + half  # mid-step headings of the last and this step
        ex = x0 + speed * (h * math.cos(before) + (cfg.dt - h) * math.cos(now))
        ey = y0 + speed * (h * math.sin(before) + (cfg.dt - h) * math.sin(now))
        assert (x1, y1, a1) == pytest.approx((ex, ey, a0 + w * cfg.dt), abs=1e-9)
        along = speed * (h * math.cos(2 * half) + cfg.dt - h) / cfg.dt  # projected on `now`
        assert world.velocity[0] == pytest.approx((along, w), abs=1e-9)


@pytest.mark.parametrize("speed", [0.8, 0.5])
def test_an_agent_driven_into_a_wall_at_45_degrees_slides_at_the_coulomb_speed(speed):
    # Driven at 45 degrees into the bottom wall, the robot slides along it. The drive is a
    # velocity joint with a force limit: blocked across the wall it saturates, pulling along
    # the velocity error (v cos 45 - u, v sin 45); Coulomb friction (mu = 0.3 * 0.3, pymunk
    # multiplies the agent's and the obstacle's 0.3) balances the tangential pull when
    # v cos 45 - u = mu v sin 45, i.e. u = v (1 - mu) / sqrt 2.
    world = World(EnvConfig(), make_scenario(PERSON_START, (5.0, 0.6, -math.pi / 4), arena=ARENA))
    xs = []
    for _ in range(60):
        world.step(np.array([[speed, 0.0], [0.0, 0.0]]))
        xs.append(world.poses()[0, 0])
    u = (xs[-1] - xs[-11]) / (10 * world.config.dt)
    assert u == pytest.approx(speed * (1 - 0.09) / math.sqrt(2), rel=1e-6)
    assert world.poses()[0, 1] == pytest.approx(world.config.robot.radius, abs=3e-3)
