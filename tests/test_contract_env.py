"""Contracts of the env's wiring, each checked against a derivation made in the test.

Rewards, infos and episode ends are recomputed from the raw poses in ``env.world`` and the
scenario's own obstacle lists (never from ``lbgp_reward`` or ``world.clearance``): a reward
fed the bearing in radians, a clearance that forgets boxes, a ``lost`` that never ends the
episode or a switch that is ignored each fail one of these.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ActionError, ScriptedHuman, parallel_env
from tests.contract_helpers import (
    analytic_clearance,
    make_scenario,
    moving_centre,
    pymunk_clearance,
    ref_lbgp,
    relative,
    straight_route,
)

IDLE = np.zeros(2)
FORWARD = np.array([1.0, 0.0])
PERSON = (6.0, 10.0, 0.0)  # the person of the hand-built cases: mid-arena, facing +x


def _step(env, robot, human=IDLE):
    return env.step({ROBOT_AGENT: np.asarray(robot, float), HUMAN_AGENT: np.asarray(human, float)})


def _progress_index(route, lo, person) -> int:
    """The documented progress rule: the nearest route point at most 14 samples ahead."""
    window = route[lo : lo + 15]
    return lo + int(np.argmin(np.hypot(window[:, 0] - person[0], window[:, 1] - person[1])))


def check_step(env, info, rewards, progress_before: int) -> int:
    """Every info value and both rewards of the step just taken, derived from the raw poses.
    Returns the progress index the person has reached."""
    cfg, sc = env.config, env.scenario
    poses = env.world.poses()
    d, a = relative(poses)
    assert info["distance"] == pytest.approx(d, abs=1e-9)
    assert info["bearing_deg"] == pytest.approx(a, abs=1e-7)
    assert -180.0 <= info["bearing_deg"] <= 180.0
    in_zone = abs(d - 1.5) < 0.5 and abs(a) < 25.0
    assert info["in_front_zone"] == float(in_zone)
    assert info["lost"] == float(d > 5.0)
    assert info["step"] == float(env.steps)
    t = env.steps * cfg.dt
    clearance = analytic_clearance(poses[0], sc, t)
    assert info["robot_clearance"] == pytest.approx(clearance - cfg.robot.radius, abs=1e-6)
    # Collision flags must agree with the geometry where the geometry is unambiguous.
    if d < 0.3:
        assert info["person_collision"] == 1.0
    if d > 0.75:
        assert info["person_collision"] == 0.0
    if clearance - cfg.robot.radius < -0.005:
        assert info["robot_obstacle_collision"] == 1.0
    if clearance - cfg.robot.radius > 0.2:
        assert info["robot_obstacle_collision"] == 0.0
    # robot_0: LBGP on (d, bearing in degrees), or the obstacle term on a contact.
    if info["robot_obstacle_collision"]:
        expected = cfg.obstacle_collision_reward
    else:
        expected = ref_lbgp(d, a, bool(info["person_collision"]), 1.5)
    assert rewards[ROBOT_AGENT] == pytest.approx(expected, abs=1e-9)
    # human_0: its progress along the route, m.
    index = _progress_index(sc.route, progress_before, poses[1])
    assert rewards[HUMAN_AGENT] == pytest.approx((index - progress_before) * 0.1, abs=1e-9)
    route_length = (len(sc.route) - 1) * 0.1
    assert info["route_progress"] == pytest.approx(index * 0.1 / route_length, abs=1e-9)
    to_end = math.hypot(poses[1][0] - sc.route[-1][0], poses[1][1] - sc.route[-1][1])
    assert info["route_done"] == float(to_end < cfg.route_end_tolerance)
    return index


def _random_episode(config, seed, steps):
    env = parallel_env(config)
    human = ScriptedHuman(config)
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    assert infos[ROBOT_AGENT] == infos[HUMAN_AGENT]
    index, seen = 0, {"zone": 0, "out": 0}
    for _ in range(steps):
        if config.robot_action == "goal":
            robot = np.array([0.3, 0.0]) + rng.normal(0, 0.25, 2)
        else:
            robot = np.array([0.6, 0.0]) + rng.normal(0, 0.5, 2)
        observations, rewards, terms, truncs, infos = _step(
            env, robot, human(observations[HUMAN_AGENT])
        )
        assert infos[ROBOT_AGENT] == infos[HUMAN_AGENT]
        index = check_step(env, infos[ROBOT_AGENT], rewards, index)
        seen["zone" if infos[ROBOT_AGENT]["in_front_zone"] else "out"] += 1
        if not env.agents:
            break
    return seen


EPISODE_CONFIG = dict(
    scenario=ScenarioConfig(n_obstacles=(6, 8), n_moving_obstacles=1),
    obstacle_collision_reward=-0.7,
    max_steps=60,
)


@pytest.mark.parametrize(
    ("mode", "seed"), [("goal", 1), ("goal", 2), ("velocity", 3), ("velocity", 4)]
)
def test_rewards_and_infos_match_the_geometry_along_random_episodes(mode, seed):
    _random_episode(EnvConfig(robot_action=mode, **EPISODE_CONFIG), seed, 60)


def test_goal_mode_episodes_visit_the_front_zone_and_leave_it():
    seen = {"zone": 0, "out": 0}
    for seed in (5, 6):
        for k, v in _random_episode(EnvConfig(robot_action="goal", max_steps=80), seed, 80).items():
            seen[k] += v
    assert seen["zone"] > 0 and seen["out"] > 0  # both branches of in_front_zone exercised


@pytest.mark.parametrize(
    ("robot_start", "bearing"),
    [
        ((7.5, 10.0, 0.0), 0.0),  # 1.5 m straight ahead
        ((6.0, 11.5, 0.0), 90.0),  # to the person's left
        ((6.0, 8.5, 0.0), -90.0),  # to its right
        ((4.5, 10.0, 0.0), 180.0),  # behind
        ((6.0 + 1.5 * math.cos(0.3), 10.0 + 1.5 * math.sin(0.3), 0.0), math.degrees(0.3)),
    ],
)
def test_reset_infos_on_hand_built_states(robot_start, bearing):
    env = parallel_env()
    _, infos = env.reset(options={"scenario": make_scenario(PERSON, robot_start)})
    info = infos[ROBOT_AGENT]
    assert info["distance"] == pytest.approx(1.5)
    assert abs(info["bearing_deg"]) == pytest.approx(abs(bearing), abs=1e-9)
    if abs(bearing) < 179:
        assert info["bearing_deg"] == pytest.approx(bearing, abs=1e-9)
    assert info["in_front_zone"] == float(abs(bearing) < 25)
    assert info["step"] == 0.0 and info["route_progress"] == 0.0


def test_bearing_is_taken_in_the_person_frame_not_the_world_frame():
    # The person faces +y; the robot is 1.5 m along +y, i.e. straight ahead of it.
    env = parallel_env()
    scenario = make_scenario((6.0, 6.0, math.pi / 2), (6.0, 7.5, 0.0))
    _, infos = env.reset(options={"scenario": scenario})
    assert infos[ROBOT_AGENT]["bearing_deg"] == pytest.approx(0.0, abs=1e-9)
    assert infos[ROBOT_AGENT]["in_front_zone"] == 1.0
    # Rotate the person by -100 degrees: the robot now lies at +100 degrees.
    scenario = make_scenario((6.0, 6.0, math.radians(-10.0)), (6.0, 7.5, 0.0))
    _, infos = env.reset(options={"scenario": scenario})
    assert infos[ROBOT_AGENT]["bearing_deg"] == pytest.approx(100.0, abs=1e-9)


@pytest.mark.parametrize(
    ("robot_xy", "expected_reward"),
    [
        # d = 1.5, bearing 0: 0.5 * 0.5 + 0.5 + 0.25 = 1.0 (clipped to 1)
        ((7.5, 10.0), 1.0),
        # d = 1.2, bearing 0: 0.5 * 0.2 + 0.5 + 0.25 = 0.85
        ((7.2, 10.0), 0.85),
        # d = 3.0 straight ahead: -0.25 * 1.0 + 0.5 = 0.25
        ((9.0, 10.0), 0.25),
        # d = 1.5, bearing 90: 0.25 - 0.25 * 90 / 180 = 0.125
        ((6.0, 11.5), 0.125),
        # d = 0.8, bearing 0: -(1.0 - 0.8) / 1.0 + 0.5 = 0.3
        ((6.8, 10.0), 0.3),
    ],
)
def test_first_step_reward_on_hand_built_states(robot_xy, expected_reward):
    # Both agents idle: nobody moves, so the step's reward is that of the start state.
    env = parallel_env()
    env.reset(options={"scenario": make_scenario(PERSON, (*robot_xy, 0.0))})
    _, rewards, *_ = _step(env, IDLE, IDLE)
    assert rewards[ROBOT_AGENT] == pytest.approx(expected_reward, abs=1e-9)
    assert rewards[HUMAN_AGENT] == 0.0


def test_human_reward_sums_to_the_distance_walked_along_the_route():
    env = parallel_env(max_cycles=40)
    env.reset(options={"scenario": make_scenario(PERSON, (9.0, 12.0, 0.0))})
    total = 0.0
    while env.agents:
        _, rewards, *_ = _step(env, IDLE, FORWARD)
        assert rewards[HUMAN_AGENT] >= 0.0
        total += rewards[HUMAN_AGENT]
    walked = env.world.poses()[1, 0] - PERSON[0]  # straight route along +x
    assert walked > 1.5
    assert total == pytest.approx(walked, abs=0.06)  # within the 0.1 m route sampling


def _collide_into(scenario, config=None, robot=FORWARD, human=IDLE, steps=60):
    env = parallel_env(config or EnvConfig())
    env.reset(options={"scenario": scenario})
    history = []
    for _ in range(steps):
        out = _step(env, robot, human)
        history.append(out)
        if not env.agents:
            break
    return env, history


OBSTACLES = {
    "cylinder": dict(circles=[(8.5, 10.0, 0.3)]),
    "box": dict(boxes=[(8.7, 10.0, 0.6, 1.0, 0.4)]),
    "wall": dict(),  # the robot faces the east wall 1 m away
}


def _obstacle_scenario(kind):
    robot = (18.5, 10.0, 0.0) if kind == "wall" else (7.5, 10.0, 0.0)
    person = (17.0, 10.0, 0.0) if kind == "wall" else PERSON
    route = straight_route(person[0], person[1], math.pi, 10.0)
    return make_scenario(person, robot, route=route, **OBSTACLES[kind])


@pytest.mark.parametrize("kind", list(OBSTACLES))
def test_obstacle_contact_earns_the_obstacle_term_and_terminates(kind):
    config = EnvConfig(obstacle_collision_reward=-0.6)
    env, history = _collide_into(_obstacle_scenario(kind), config)
    _, rewards, terms, truncs, infos = history[-1]
    info = infos[ROBOT_AGENT]
    assert info["robot_obstacle_collision"] == 1.0
    assert rewards[ROBOT_AGENT] == -0.6
    assert terms == {ROBOT_AGENT: True, HUMAN_AGENT: True}
    assert truncs == {ROBOT_AGENT: False, HUMAN_AGENT: False}
    assert env.agents == []
    # The robot really touches: pymunk's own distance to the surface is (nearly) zero.
    surface = pymunk_clearance(env.world, env.world.poses()[0]) - 0.25
    assert surface < 0.01
    assert info["robot_clearance"] == pytest.approx(surface, abs=1e-6)
    # Before the contact, no step was flagged and the reward was LBGP's.
    for _, r, t, _, i in history[:-1]:
        assert i[ROBOT_AGENT]["robot_obstacle_collision"] == 0.0
        assert not t[ROBOT_AGENT]
        assert r[ROBOT_AGENT] != -0.6
    with pytest.raises(RuntimeError):
        _step(env, IDLE)


@pytest.mark.parametrize("kind", list(OBSTACLES))
def test_obstacle_contact_without_termination(kind):
    config = EnvConfig(obstacle_collision_reward=-0.6, terminate_on_obstacle_collision=False)
    env, history = _collide_into(_obstacle_scenario(kind), config, steps=40)
    flagged = [h for h in history if h[4][ROBOT_AGENT]["robot_obstacle_collision"]]
    assert len(flagged) >= 2  # it keeps pushing, and the episode goes on
    assert all(h[1][ROBOT_AGENT] == -0.6 for h in flagged)
    assert not any(h[2][ROBOT_AGENT] for h in history)
    assert len(history) == 40 and env.agents


def test_termination_wins_over_truncation_on_the_same_step():
    env, history = _collide_into(_obstacle_scenario("cylinder"))
    k = len(history)
    env, history = _collide_into(_obstacle_scenario("cylinder"), EnvConfig(max_steps=k))
    _, _, terms, truncs, _ = history[-1]
    assert len(history) == k and terms[ROBOT_AGENT] and not truncs[ROBOT_AGENT]


def _person_collision(config=None):
    # The robot 0.6 m ahead of the person, facing it; both walk forward into each other.
    scenario = make_scenario(PERSON, (6.6, 10.0, math.pi))
    return _collide_into(scenario, config, robot=FORWARD, human=FORWARD, steps=30)


def test_person_contact_terminates():
    env, history = _person_collision()
    _, rewards, terms, truncs, infos = history[-1]
    assert infos[ROBOT_AGENT]["person_collision"] == 1.0
    assert terms[ROBOT_AGENT] and terms[HUMAN_AGENT] and not truncs[ROBOT_AGENT]
    d, a = relative(env.world.poses())
    assert d < 0.5  # bodies touch (0.25 + 0.2 m)
    assert rewards[ROBOT_AGENT] == pytest.approx(ref_lbgp(d, a, True))
    assert rewards[ROBOT_AGENT] == pytest.approx(-1.3 + 0.5 * (25 - abs(a)) / 25)
    assert len(history) < 10


def test_person_contact_without_termination():
    env, history = _person_collision(EnvConfig(terminate_on_person_collision=False))
    flagged = [h for h in history if h[4][ROBOT_AGENT]["person_collision"]]
    assert flagged and len(history) == 30 and env.agents
    assert not any(h[2][ROBOT_AGENT] for h in history)


def test_closer_than_the_collision_distance_counts_as_a_collision():
    # No contact is possible when the person_collision_distance exceeds the body radii:
    # d = 0.7 m is a "collision" at person_collision_distance 0.8.
    config = EnvConfig(person_collision_distance=0.8)
    env = parallel_env(config)
    env.reset(options={"scenario": make_scenario(PERSON, (6.7, 10.0, 0.0))})
    _, rewards, terms, _, infos = _step(env, IDLE, IDLE)
    assert infos[ROBOT_AGENT]["person_collision"] == 1.0 and terms[ROBOT_AGENT]
    assert rewards[ROBOT_AGENT] == pytest.approx(ref_lbgp(0.7, 0.0, True))


def _lost(config=None, steps=40):
    # The robot 4.8 m behind a person who walks away at full speed; the robot stays.
    scenario = make_scenario(PERSON, (1.2, 10.0, 0.0))
    return _collide_into(scenario, config, robot=IDLE, human=FORWARD, steps=steps)


def test_losing_the_person_terminates():
    env, history = _lost()
    _, _, terms, truncs, infos = history[-1]
    assert infos[ROBOT_AGENT]["lost"] == 1.0
    assert relative(env.world.poses())[0] > 5.0
    assert terms[ROBOT_AGENT] and not truncs[ROBOT_AGENT] and env.agents == []
    assert all(h[4][ROBOT_AGENT]["lost"] == 0.0 for h in history[:-1])
    assert 2 <= len(history) <= 10


def test_lost_without_termination_keeps_running_and_flagging():
    env, history = _lost(EnvConfig(terminate_on_lost=False), steps=25)
    lost = [h[4][ROBOT_AGENT]["lost"] for h in history]
    assert len(history) == 25 and env.agents
    assert lost[-1] == 1.0 and sum(lost) > 10
    assert not any(h[2][ROBOT_AGENT] for h in history)


def _route_end(config=None, steps=60):
    route = straight_route(*PERSON[:2], 0.0, 1.2)  # a 1.2 m route
    scenario = make_scenario(PERSON, (9.0, 12.0, 0.0), route=route)
    return _collide_into(scenario, config, robot=IDLE, human=FORWARD, steps=steps)


def test_route_end_truncates():
    env, history = _route_end()
    _, _, terms, truncs, infos = history[-1]
    person = env.world.poses()[1]
    end = env.scenario.route[-1]
    assert math.hypot(person[0] - end[0], person[1] - end[1]) < 0.5
    assert truncs == {ROBOT_AGENT: True, HUMAN_AGENT: True}
    assert not terms[ROBOT_AGENT] and env.agents == []
    assert not any(h[3][ROBOT_AGENT] for h in history[:-1])
    assert len(history) >= 5  # about 0.7 m walked at 0.6 m/s
    assert infos[ROBOT_AGENT]["route_done"] == 1.0
    assert not any(h[4][ROBOT_AGENT]["route_done"] for h in history[:-1])


def test_route_end_ignored_when_switched_off():
    env, history = _route_end(EnvConfig(truncate_on_route_end=False), steps=40)
    assert len(history) == 40 and env.agents
    assert not any(h[3][ROBOT_AGENT] for h in history)
    # walking past the end: near it for some steps, flagged there, and the episode goes on
    assert any(h[4][ROBOT_AGENT]["route_done"] for h in history)
    assert not history[-1][4][ROBOT_AGENT]["route_done"]


@pytest.mark.parametrize("max_steps", [1, 7])
def test_time_limit_truncates_exactly_at_max_steps(max_steps):
    for env in (
        parallel_env(max_steps=max_steps),
        parallel_env(max_cycles=max_steps),
    ):
        env.reset(options={"scenario": make_scenario(PERSON, (7.5, 10.0, 0.0))})
        for step in range(1, max_steps + 1):
            _, _, terms, truncs, infos = _step(env, IDLE, IDLE)
            assert truncs[ROBOT_AGENT] == (step == max_steps)
            assert truncs[HUMAN_AGENT] == (step == max_steps)
            assert not terms[ROBOT_AGENT]
            assert infos[ROBOT_AGENT]["step"] == step
        assert env.agents == []


# -- bad input, both agents ---------------------------------------------------------------
BAD = [
    (np.array([np.nan, 0.0]), "finite"),
    (np.array([0.0, np.inf]), "finite"),
    (np.array([-np.inf, 0.0]), "finite"),
    (np.zeros(3), "shape"),
    (np.zeros(1), "shape"),
    (np.zeros((1, 2)), "shape"),
    (0.5, "shape"),
    ("left", "numeric"),
]


@pytest.mark.parametrize("agent", [ROBOT_AGENT, HUMAN_AGENT])
@pytest.mark.parametrize(("action", "problem"), BAD)
@pytest.mark.parametrize("mode", ["velocity", "goal"])
def test_bad_actions_for_either_agent_raise_naming_it(agent, action, problem, mode):
    env = parallel_env(robot_action=mode)
    env.reset(seed=0)
    before = env.world.poses().copy()
    actions = {ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2), agent: action}
    with pytest.raises(ActionError, match=problem) as err:
        env.step(actions)
    assert agent in str(err.value)
    other = HUMAN_AGENT if agent == ROBOT_AGENT else ROBOT_AGENT
    assert other not in str(err.value)
    assert env.steps == 0
    np.testing.assert_array_equal(env.world.poses(), before)


@pytest.mark.parametrize("missing", [ROBOT_AGENT, HUMAN_AGENT])
def test_a_missing_agent_is_named(missing):
    env = parallel_env()
    env.reset(seed=0)
    present = HUMAN_AGENT if missing == ROBOT_AGENT else ROBOT_AGENT
    with pytest.raises(ActionError, match="missing") as err:
        env.step({present: np.zeros(2)})
    assert missing in str(err.value) and env.steps == 0
    with pytest.raises(ActionError, match="missing"):
        env.step({})


def test_an_unknown_agent_is_named():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ActionError, match="unknown") as err:
        env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2), "human_1": np.zeros(2)})
    assert "human_1" in str(err.value)
    with pytest.raises(ActionError, match="human_1"):
        env.step({ROBOT_AGENT: np.zeros(2), "human_1": np.zeros(2)})
    assert env.steps == 0


def test_out_of_range_human_actions_are_clipped_not_rejected():
    env_a, env_b = parallel_env(), parallel_env()
    scenario = make_scenario(PERSON, (9.0, 12.0, 0.0))
    for env in (env_a, env_b):
        env.reset(options={"scenario": scenario})
    for _ in range(5):
        _step(env_a, IDLE, [7.0, -3.0])
        _step(env_b, IDLE, [1.0, -1.0])
    np.testing.assert_array_equal(env_a.world.poses(), env_b.world.poses())


# -- state() ------------------------------------------------------------------------------
def test_state_values_follow_the_documented_layout():
    circles = [(10.0, 14.0, 0.3), (14.0, 6.0, 0.4)]
    boxes = [(3.0, 15.0, 0.6, 0.8, 0.5)]
    moving = [(15.0, 15.0, 0.35, 1.0, 0.7, 0.4)]
    scenario = make_scenario(PERSON, (7.5, 10.5, 0.2), circles=circles, boxes=boxes, moving=moving)
    config = EnvConfig(max_obstacles_in_state=6)
    env = parallel_env(config)
    env.reset(options={"scenario": scenario})
    previous = env.world.poses().copy()
    for _ in range(12):
        _step(env, [0.5, 0.3], [0.8, -0.2])
        poses = env.world.poses()
        state = env.state()
        assert state.shape == env.state_space.shape == (13 + 10 + 5 * 6,)
        assert state.dtype == np.float32
        for i, offset in ((0, 0), (1, 6)):
            x, y, th = poses[i]
            np.testing.assert_allclose(
                state[offset : offset + 4], [x, y, math.sin(th), math.cos(th)], atol=1e-5
            )
            # measured velocities: free motion, so |displacement| / dt and dtheta / dt
            step = poses[i] - previous[i]
            v, w = state[offset + 4 : offset + 6]
            assert abs(v) == pytest.approx(math.hypot(step[0], step[1]) / 0.1, abs=1e-4)
            assert w == pytest.approx(step[2] / 0.1, abs=1e-4)
        previous = poses.copy()
        index = _progress_from_info(env)
        assert state[12] == pytest.approx(index * 0.1 / 12.0, abs=1e-6)
        route = scenario.route
        guidance = route[np.minimum(index + 10 * np.arange(1, 6), len(route) - 1)]
        np.testing.assert_allclose(state[13:23], guidance.ravel(), atol=1e-5)
        slots = state[23:].reshape(6, 5)
        t = env.steps * 0.1
        expected = [(1, *c[:3], 0) for c in circles]
        expected += [(1, b[0], b[1], 0.5 * math.hypot(b[2], b[3]), 1) for b in boxes]
        expected += [(1, *moving_centre(m, t), m[2], 2) for m in moving]
        expected += [(0, 0, 0, 0, 0)] * 2
        np.testing.assert_allclose(slots, np.array(expected, float), atol=1e-5)


def _progress_from_info(env) -> int:
    return int(round(env.last_info["route_progress"] * 120))


def test_state_at_reset_holds_the_start_poses():
    scenario = make_scenario(PERSON, (7.0, 11.0, 1.0))
    env = parallel_env()
    env.reset(options={"scenario": scenario})
    state = env.state()
    np.testing.assert_allclose(
        state[:12],
        [7.0, 11.0, math.sin(1.0), math.cos(1.0), 0, 0, 6.0, 10.0, 0.0, 1.0, 0, 0],
        atol=1e-6,
    )
    assert state[12] == 0.0
    np.testing.assert_allclose(state[13:23], [7, 10, 8, 10, 9, 10, 10, 10, 11, 10], atol=1e-5)
    assert not state[23:].any()  # no obstacles: every slot empty
