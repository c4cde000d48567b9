"""MCTS (issue 10): the search on hand-built trees, backup arithmetic by hand, anytime
stopping, the planning model against hand-derived kinematics, the reward on arrays against
the LBGP formula written out again, and the policies in real episodes."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from contract_helpers import circle_distance, make_scenario, ref_lbgp, relative

from fa_marl.algos.mcts.config import MCTSConfig
from fa_marl.algos.mcts.models import (
    PersonForecaster,
    RobotModel,
    Rollout,
    rebuilt_person_bins,
)
from fa_marl.algos.mcts.tree import SearchTree
from fa_marl.algos.policies import make_policy
from fa_marl.algos.predictors import interpolate_track
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.reward import robot_reward_array
from fa_marl.envs.scripted_human import ScriptedHuman

GOAL = EnvConfig(robot_action="goal")


def constant_rewards(per_action: list[float], horizon: int):
    """An evaluator whose step rewards are the first action's value (a bandit)."""

    def evaluate(paths):
        return np.repeat(np.asarray(per_action)[paths[:, 0]][:, None], horizon, axis=1)

    return evaluate


# -- the tree --------------------------------------------------------------------------
def test_bandit_picks_the_best_action_and_visits_concentrate_there():
    tree = SearchTree(n_actions=4, depth=1, period=3, gamma=0.9, exploration=0.5)
    result = tree.search(constant_rewards([0.1, 0.2, 0.6, 0.3], 3), n_simulations=200, batch=8)
    assert result.action == 2
    assert result.visits.sum() == 200
    assert result.visits[2] > 0.5 * 200  # most of the budget went to the best arm
    np.testing.assert_allclose(result.values, [0.1, 0.2, 0.6, 0.3])  # mean per-step reward


def deep_bandit_rewards(paths):
    """Two levels of one step each: action 1 earns 0.3 at both steps whatever follows;
    action 0 earns 0, then 1.0 if followed by action 0 again (0 otherwise)."""
    first, second = paths[:, 0], paths[:, 1]
    r = np.zeros((len(paths), 2))
    r[first == 1] = 0.3
    r[(first == 0) & (second == 0), 1] = 1.0
    return r


def test_deep_search_finds_the_sequence_a_greedy_rule_misses():
    """On ``deep_bandit_rewards`` with gamma 1 the best sequence is (0, 0): return
    (0 + 1) / 2 = 0.5 > 0.3, where a greedy first step takes action 1."""
    tree = SearchTree(n_actions=2, depth=2, period=1, gamma=1.0, exploration=0.3)
    result = tree.search(deep_bandit_rewards, n_simulations=300, batch=4)
    assert result.action == 0
    assert result.values[0] == pytest.approx(0.5, abs=0.05)
    assert result.values[1] == pytest.approx(0.3)


def test_backup_arithmetic_by_hand():
    """One action, depth 2, period 2, gamma 0.5, every path scoring rewards (1, 2, 3, 4).

    Simulation 1 expands the root's edge (path (0, -1)); simulation 2 goes down to the child
    and expands its edge (path (0, 0)). Level 0's return is
    (1 + 0.5*2 + 0.25*3 + 0.125*4) / (1 + 0.5 + 0.25 + 0.125) = 3.25 / 1.875, level 1's is
    (3 + 0.5*4) / (1 + 0.5) = 5 / 1.5.
    """
    seen = []

    def evaluate(paths):
        seen.append(paths.tolist())
        return np.tile([1.0, 2.0, 3.0, 4.0], (len(paths), 1))

    tree = SearchTree(n_actions=1, depth=2, period=2, gamma=0.5, exploration=1.0)
    tree.search(evaluate, n_simulations=2, batch=1)
    assert seen == [[[0, -1]], [[0, 0]]]
    child = tree.children[0, 0]
    assert tree.visits[0, 0] == 2 and tree.visits[child, 0] == 1
    assert tree.value_sum[0, 0] == pytest.approx(2 * 3.25 / 1.875)
    assert tree.value_sum[child, 0] == pytest.approx(5 / 1.5)


def test_the_leaf_rollout_tail_counts_in_every_level_return():
    """depth 2, period 1, tail 2, gamma 1, rewards (1, 2, 3, 4): level 0 averages all four
    steps (2.5), level 1 the last three (3.0)."""
    tree = SearchTree(n_actions=1, depth=2, period=1, gamma=1.0, exploration=1.0, tail=2)
    tree.search(lambda p: np.tile([1.0, 2.0, 3.0, 4.0], (len(p), 1)), n_simulations=2, batch=1)
    assert tree.value_sum[0, 0] == pytest.approx(2 * 2.5)
    assert tree.value_sum[tree.children[0, 0], 0] == pytest.approx(3.0)


def test_virtual_loss_spreads_one_batch_over_equal_actions():
    tree = SearchTree(n_actions=3, depth=1, period=1, gamma=1.0, exploration=0.1)
    tree.search(constant_rewards([0.5, 0.5, 0.5], 1), n_simulations=3, batch=3)
    paths, _ = tree.select(3)  # all tried and equal: the virtual loss must spread them
    assert sorted(paths[:, 0].tolist()) == [0, 1, 2]


def test_anytime_returns_the_best_so_far_when_time_runs_out():
    def slow(paths):
        time.sleep(0.05)
        return constant_rewards([0.0, 1.0], 1)(paths)

    tree = SearchTree(n_actions=2, depth=1, period=1, gamma=1.0, exploration=0.5)
    result = tree.search(slow, n_simulations=1000, batch=4, time_budget_s=0.01)
    assert result.simulations == 4  # the round in flight finishes, then the search stops
    assert result.action == 1
    tree.reset()
    none = tree.search(slow, n_simulations=1000, batch=4, time_budget_s=1e-9, default_action=0)
    assert none.simulations == 0 and none.action == 0  # nothing finished: the fallback


ORDER = np.array([[0, 1, 2, 3], [1, 3, 0, 2], [2, 0, 3, 1], [3, 2, 1, 0]])


def test_widening_tries_each_nodes_actions_in_its_order_and_no_more_than_allowed():
    """With ``widening=0.5`` a node below the root reached by action ``a`` has, after ``n``
    visits, tried exactly the first ``min(4, 1 + floor(sqrt(n - 1)))`` actions of row ``a``
    (the allowance when its last visit chose); the root tries all four first, as without."""
    tree = SearchTree(
        4,
        depth=3,
        period=1,
        gamma=1.0,
        exploration=0.5,
        widening=0.5,
        child_order=ORDER,
        max_nodes=200,
    )
    rng = np.random.default_rng(0)
    for _ in range(120):
        paths, nodes = tree.select(1)
        tree.backup(paths, nodes, rng.uniform(-1, 1, (1, tree.horizon)))
    assert (tree.visits[0] > 0).all()
    incoming = {int(c): a for row in tree.children[: tree.n_nodes] for a, c in enumerate(row)}
    checked = 0
    for node in range(1, tree.n_nodes):
        n = int(tree.visits[node].sum())
        if n == 0:
            continue
        allowed = min(4, 1 + math.isqrt(n - 1))
        tried = set(np.flatnonzero(tree.visits[node]).tolist())
        assert tried == set(ORDER[incoming[node], :allowed].tolist()), node
        checked += allowed > 1
    assert checked >= 4  # nodes that widened past their first action
    level = {0: 0}
    for node in range(tree.n_nodes):
        level.update({int(c): level[node] + 1 for c in tree.children[node] if c >= 0})
    assert max(level.values()) == 3  # 120 simulations reach the full depth


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"widening": 0.0, "child_order": ORDER},
            r"^the search's widening must lie in \(0, 1\], got 0.0$",
        ),
        (
            {"widening": 0.5},
            "^widening needs child_order: for each action a permutation of all 4 actions$",
        ),
        ({"widening": 0.5, "child_order": ORDER[:, :3]}, "^widening needs child_order"),
        (
            {"widening": 0.5, "child_order": np.array([[0, 0, 1, 2]] * 4)},
            "^widening needs child_order",
        ),
    ],
)
def test_widening_refuses_a_bad_exponent_or_order(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SearchTree(4, depth=2, period=1, gamma=1.0, exploration=0.5, **kwargs)


def test_widening_order_lists_the_nearest_goals_first():
    """Goals (0.5, -1), (0.5, 1), (2, -1), (2, 1) in the person's frame: from the first, the
    one 1.5 m ahead of it (distance 1.5) before the one 2 m to its left, the far corner last."""
    config = MCTSConfig(ahead=(0.5, 2.0), lateral=(-1.0, 1.0))
    np.testing.assert_array_equal(
        config.widening_order(), [[0, 2, 1, 3], [1, 3, 0, 2], [2, 0, 3, 1], [3, 1, 2, 0]]
    )


def test_search_refuses_a_bad_budget_and_bad_rewards():
    tree = SearchTree(n_actions=2, depth=1, period=1, gamma=1.0, exploration=0.5)
    with pytest.raises(ValueError, match="at least 1 simulation"):
        tree.search(constant_rewards([0, 0], 1), n_simulations=0, batch=1)
    with pytest.raises(ValueError, match="non-finite"):
        tree.search(lambda p: np.full((len(p), 1), np.nan), n_simulations=2, batch=1)
    with pytest.raises(ValueError, match="shape"):
        tree.search(lambda p: np.zeros((len(p), 5)), n_simulations=2, batch=1)
    with pytest.raises(ValueError, match="depth >= 1"):
        SearchTree(n_actions=2, depth=0, period=1, gamma=1.0, exploration=0.5)


def test_search_refuses_empty_shapes_by_name():
    def tree(**changes):
        args = dict(n_actions=2, depth=1, period=1, gamma=1.0, exploration=0.5) | changes
        return SearchTree(**args)

    with pytest.raises(ValueError, match="at least one action"):
        tree(n_actions=0)
    with pytest.raises(ValueError, match=r"depth >= 1 and period >= 1, got 1, 0"):
        tree(period=0)
    with pytest.raises(ValueError, match=r"tail must be >= 0 steps, got -1"):
        tree(tail=-1)
    tree(n_actions=1, tail=0)  # the smallest valid tree
    with pytest.raises(ValueError, match=r"batch must be >= 1, got 0"):
        tree().search(constant_rewards([0, 0], 1), n_simulations=2, batch=0)


def test_a_tree_past_its_capacity_grows_and_searches_as_one_with_room():
    """Capacity 2 nodes (it must grow several times) against 1,024, the same deterministic
    rewards (the deep-search bandit above): the same statistics node by node, and the same
    result."""

    def run(max_nodes):
        tree = SearchTree(2, 2, 1, 1.0, 0.3, max_nodes=max_nodes)
        return tree, tree.search(deep_bandit_rewards, n_simulations=60, batch=4)

    small, small_result = run(2)
    roomy, roomy_result = run(1024)
    assert small.n_nodes == roomy.n_nodes == 7  # the root, 2 children, 4 grandchildren
    n = roomy.n_nodes
    for name in ("visits", "value_sum", "children"):
        np.testing.assert_array_equal(getattr(small, name)[:n], getattr(roomy, name)[:n])
    assert len(small.visits) >= n and (small.children[n:] == -1).all()
    assert (small.visits[n:] == 0).all() and (small.value_sum[n:] == 0).all()
    assert small_result.action == roomy_result.action == 0
    np.testing.assert_array_equal(small_result.visits, roomy_result.visits)


def test_the_root_choice_is_the_most_visited_then_the_higher_mean():
    tree = SearchTree(n_actions=3, depth=1, period=1, gamma=1.0, exploration=0.5)
    tree.visits[0] = [2.0, 2.0, 1.0]
    tree.value_sum[0] = [0.2, 0.8, 0.9]  # means 0.1, 0.4, 0.9
    result = tree.result()
    assert result.action == 1  # the tie on visits goes to the higher mean, not to 2's 0.9
    np.testing.assert_allclose(result.values, [0.1, 0.4, 0.9])
    tree.visits[0] = [0.0, 3.0, 1.0]
    tree.value_sum[0] = [0.0, -0.3, 0.9]
    result = tree.result()
    assert result.action == 1 and np.isnan(result.values[0])  # never tried: no mean
    tree.reset()
    assert tree.result(default_action=2).action == 2  # no visit at all: the fallback


def test_best_path_sends_the_first_action_of_the_best_path_where_visits_send_the_safe_one():
    """Two actions, two levels of one step, gamma 1 (a level-0 return is the mean of the two
    steps' rewards). Action 0 pays +1 at the second step only if followed by action 0 (return
    0.5), -1 otherwise (-0.5, also under the default continuation); action 1 pays 0.2 whatever
    follows (0.1). UCT's visits go to action 1, the higher mean; the best path simulated is
    (0, 0), so ``best_path`` sends 0. The search itself is the same under both choices."""

    def evaluate(paths):
        second = np.where(paths[:, 0] == 0, np.where(paths[:, 1] == 0, 1.0, -1.0), 0.2)
        return np.column_stack((np.zeros(len(paths)), second))

    results = {}
    for final in ("visits", "best_path"):
        tree = SearchTree(n_actions=2, depth=2, period=1, gamma=1.0, exploration=0.5, final=final)
        results[final] = tree.search(evaluate, n_simulations=12, batch=1)
        assert tree.children[0, 0] >= 0 and tree.visits[tree.children[0, 0], 0] >= 1
        np.testing.assert_allclose(tree.best_return, [0.5, 0.1])
    np.testing.assert_array_equal(results["visits"].visits, results["best_path"].visits)
    assert results["visits"].visits[1] > results["visits"].visits[0]
    assert results["visits"].action == 1 and results["best_path"].action == 0
    with pytest.raises(ValueError, match="final choice must be one of"):
        SearchTree(n_actions=2, depth=1, period=1, gamma=1.0, exploration=1.0, final="max")


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"final": "mean"}, "mcts final must be one of"),
        ({"n_simulations": 0}, "n_simulations"),
        ({"depth": 0}, "depth"),
        ({"ahead": ()}, "non-empty goal set"),
        ({"lateral": ()}, "non-empty goal set"),
        ({"gamma": 0.0}, "gamma"),
        ({"replan_every": 1.5}, "replan_every"),
        ({"time_budget_s": 0.0}, "time_budget_s"),
        ({"obstacle_contact": "bounce"}, "obstacle_contact"),
        (
            {"leaf_goal": "keep"},
            "^mcts leaf_goal must be one of \\('default', 'hold'\\), got 'keep'$",
        ),
        ({"zone_bonus": -0.1}, "zone_bonus"),
        ({"zone_bonus": float("nan")}, "zone_bonus"),
        ({"nonsense": 1}, "unknown mcts settings"),
    ],
)
def test_bad_settings_name_the_problem(settings, message):
    with pytest.raises(ConfigError, match=message):
        MCTSConfig().with_overrides(**settings)


def test_missing_person_model_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match="missing.pt"):
        make_policy("mcts-hinn", GOAL, checkpoint=str(tmp_path / "missing.pt"))
    with pytest.raises(CheckpointError, match="missing.pt"):
        make_policy("mcts", GOAL, checkpoint=str(tmp_path / "missing.pt"))


def test_goals_beyond_the_goal_range_are_refused():
    with pytest.raises(ConfigError, match="goal_range"):
        make_policy("mcts-cv", GOAL, ahead=[1.0, 6.0])


# -- the reward on arrays ----------------------------------------------------------------
def test_reward_array_matches_the_lbgp_formula_written_out_again():
    rng = np.random.default_rng(0)
    d = np.concatenate((rng.uniform(0, 7, 400), [0.49, 0.5, 1.0, 1.5, 2.0, 2.01]))
    b = rng.uniform(-180, 180, len(d))
    hit = rng.random(len(d)) < 0.2
    obstacle = rng.random(len(d)) < 0.1
    got = robot_reward_array(d, b, hit, obstacle)
    want = [-1.0 if o else ref_lbgp(di, bi, h) for di, bi, h, o in zip(d, b, hit, obstacle)]
    np.testing.assert_allclose(got, want, atol=1e-12)


# -- the planning model ------------------------------------------------------------------
def test_robot_model_accelerates_at_its_limit_toward_a_far_goal_ahead():
    cfg = GOAL
    model = RobotModel(cfg)
    state = np.zeros((1, 5))
    goal = np.array([[10.0, 0.0]])
    xs = []
    for _ in range(8):
        model.step(state, goal, goal)
        xs.append(state[0, 0])
    a, dt, vmax = cfg.robot.max_accel, cfg.dt, cfg.robot.max_speed
    speeds = np.minimum(a * dt * np.arange(1, 9), vmax)  # 0.15, 0.30, ... capped at 0.8
    np.testing.assert_allclose(xs, np.cumsum(speeds * dt), atol=1e-12)
    assert state[0, 1] == 0.0 and state[0, 2] == 0.0


def test_robot_model_turns_toward_the_goal_within_its_limits():
    cfg = GOAL
    model = RobotModel(cfg, turn_gain=5.0)
    rng = np.random.default_rng(1)
    state = np.column_stack((rng.normal(size=(64, 3)), rng.uniform(0, 0.8, 64), np.zeros(64)))
    goal = rng.normal(scale=3.0, size=(64, 2))
    for _ in range(30):
        before = state.copy()
        model.step(state, goal, goal)
        assert np.all(np.abs(state[:, 4]) <= cfg.robot.max_turn_rate + 1e-12)
        assert np.all((state[:, 3] >= -1e-12) & (state[:, 3] <= cfg.robot.max_speed + 1e-12))
        assert np.all(np.abs(state[:, 3] - before[:, 3]) <= cfg.robot.max_accel * cfg.dt + 1e-12)
    left = RobotModel(cfg)
    one = np.zeros((1, 5))
    left.step(one, np.array([[0.0, 2.0]]), np.array([[0.0, 2.0]]))  # goal on the left
    assert one[0, 4] > 0  # counter-clockwise


def test_robot_model_step_by_hand_for_robots_anywhere():
    """One step of 200 robots anywhere (away from the origin, any heading, moving and turning)
    toward moving goals, recomputed here one robot at a time: aim at the goal extrapolated
    ``lead_time`` ahead; speed min(v_max, goal speed + sqrt(a_max d)) times max(cos bearing,
    0); turn rate gain x bearing within the turn limit; both slewed by the acceleration
    limits; then the exact unicycle arc (the sine-difference form, not the chord). The upper
    clip of cos(bearing) at 1 cannot act (mutants that drop it are equivalent)."""
    lim, dt = GOAL.robot, GOAL.dt
    gain, lead = 0.8, 1.5
    model = RobotModel(GOAL, turn_gain=gain, lead_time=lead)
    rng = np.random.default_rng(7)
    n = 200
    state = np.column_stack(
        (
            rng.uniform(-8, 8, n),
            rng.uniform(-8, 8, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(0, lim.max_speed, n),
            rng.uniform(-lim.max_turn_rate, lim.max_turn_rate, n),
        )
    )
    # half the goals far, half within about 0.3 m (where the speed stays under its limit)
    goal = state[:, :2] + rng.normal(size=(n, 2)) * np.repeat([2.0, 0.15], n // 2)[:, None]
    goal_next = goal + rng.normal(scale=0.05, size=(n, 2))
    # cases: v slewed, w slewed, w at its limit, goal behind, speed under its limit
    want, cases = [], np.zeros(5, int)
    for (x, y, th, v, w), g, g_next in zip(state, goal, goal_next, strict=True):
        aim_x, aim_y = g + (g_next - g) * (lead / dt)
        bearing = (math.atan2(aim_y - y, aim_x - x) - th + math.pi) % (2 * math.pi) - math.pi
        goal_speed = math.hypot(*(g_next - g)) / dt
        speed = min(lim.max_speed, goal_speed + math.sqrt(lim.max_accel * math.dist(g, (x, y))))
        v_target = speed * max(math.cos(bearing), 0.0)
        w_target = min(max(gain * bearing, -lim.max_turn_rate), lim.max_turn_rate)
        v1 = min(max(v_target, v - lim.max_accel * dt), v + lim.max_accel * dt)
        w1 = min(max(w_target, w - lim.max_turn_accel * dt), w + lim.max_turn_accel * dt)
        capped = abs(gain * bearing) > lim.max_turn_rate
        behind = math.cos(bearing) < 0
        cases += (v1 != v_target, w1 != w_target, capped, behind, speed < lim.max_speed)
        th1 = th + w1 * dt
        if abs(w1) > 1e-9:
            x1 = x + v1 / w1 * (math.sin(th1) - math.sin(th))
            y1 = y - v1 / w1 * (math.cos(th1) - math.cos(th))
        else:
            x1, y1 = x + v1 * dt * math.cos(th), y + v1 * dt * math.sin(th)
        want.append((x1, y1, th1, v1, w1))
    model.step(state, goal, goal_next)
    np.testing.assert_allclose(state, np.array(want), rtol=0, atol=1e-9)
    assert (cases >= 10).all(), cases  # each limit binds, or does not, in some


#: a non-default best distance, obstacle reward and contact distance (0.6 m > LBGP's 0.5 m,
#: so a contact's -1 shows in the reward), for the rollout tests by hand
WALKING_CFG = GOAL.with_overrides(
    {"best_distance": 1.8, "obstacle_collision_reward": -0.7, "person_collision_distance": 0.6}
)
#: goal offsets (ahead, left) in the person's frame: ahead, at the person, ahead-left, far
#: away behind-left, behind-right, and the rollout policy's default (distinct from all)
WALKING_GOALS = np.array(
    [[1.8, 0.0], [0.0, 0.0], [1.5, 1.0], [-2.9, 8.5], [3.0, -2.5], [1.2, -0.3]]
)


def walking_forecast(horizon: int) -> np.ndarray:
    """(H + 1, 3) poses of a person walking at 0.5 m/s from (4, -2), heading 0.7 rad and
    turning at 0.3 rad/s."""
    dt = WALKING_CFG.dt
    heading = 0.7 + 0.3 * np.arange(horizon + 1) * dt
    step_x, step_y = 0.5 * dt * np.cos(heading[:-1]), 0.5 * dt * np.sin(heading[:-1])
    x, y = 4.0 + np.r_[0, np.cumsum(step_x)], -2.0 + np.r_[0, np.cumsum(step_y)]
    return np.column_stack((x, y, heading))


def walking_rollout(robot, cylinder, horizon=50, bonus=0.5, margin=0.05):
    obstacles = ObstacleGeometry(np.array([cylinder]), np.zeros((0, 4)))
    cfg, goals = WALKING_CFG, WALKING_GOALS
    model = RobotModel(cfg)
    forecast = walking_forecast(horizon)
    return Rollout(
        cfg, np.asarray(robot), forecast, obstacles, goals, 5, model, margin, "end", bonus
    )


@pytest.mark.parametrize(
    "robot, cylinder, expect",
    [
        ((1.5, -0.5, -0.3, 0.3, 0.1), (4.0, 1.0, 0.4), ("person", "lost", "obstacle")),
        ((5.3, -0.7, 0.7, 0.5, 0.0), (4.0, 1.0, 0.4), ("zone",)),
    ],
    ids=["behind: every kind of end", "ahead: many steps in the zone"],
)
def test_rollout_by_hand_for_a_walking_turning_person(robot, cylinder, expect):
    """``Rollout.simulate`` against a step-by-step recomputation, on a person walking and
    turning away from the origin (so a sign or an index slip in the person frame shows),
    with a non-default best distance, obstacle reward and contact distance, a cylinder, a
    zone bonus and goal sequences that end episodes by person contact, by losing the person
    and by obstacle contact: each step's goal is the goal offset in the forecast pose of that
    step (moving to the next one's during the step), the robot moves as ``RobotModel``
    (checked by hand above), the reward is LBGP's on the distance and bearing from the
    forecast pose after the step, the obstacle reward on contact, the bonus in the zone of
    the configured best distance, and -1 after an end."""
    cfg, goals, horizon, margin, bonus = WALKING_CFG, WALKING_GOALS, 50, 0.05, 0.5
    rollout = walking_rollout(robot, cylinder, horizon, bonus, margin)
    forecast = rollout.forecast
    rng = np.random.default_rng(3)
    per_step = np.vstack(
        [np.full(horizon, a) for a in range(len(goals))]
        + [rng.integers(0, len(goals), horizon) for _ in range(6)]
    )
    rewards, states = rollout.simulate(per_step)
    contact = max(cfg.person_collision_distance, cfg.robot.radius + cfg.person.radius)
    model = RobotModel(cfg)
    seen = {"person": 0, "lost": 0, "obstacle": 0, "zone": 0}
    for b, actions in enumerate(per_step):
        state, ended = np.array([robot], float), False
        for k, a in enumerate(actions):
            goal = in_world_frame(goals[a], forecast[k])
            goal_next = in_world_frame(goals[a], forecast[k + 1])
            model.step(state, goal[None], goal_next[None])
            np.testing.assert_allclose(states[b, k], state[0], atol=1e-12)
            d, bearing = relative((state[0], forecast[k + 1]))
            hit_person = d < contact
            hit_obstacle = circle_distance(state[0], cylinder) < cfg.robot.radius + margin
            if hit_obstacle:
                want = cfg.obstacle_collision_reward
            else:
                want = ref_lbgp(d, bearing, hit_person, best=cfg.best_distance)
                if abs(d - cfg.best_distance) < 0.5 and abs(bearing) < 25:
                    want += bonus
                    seen["zone"] += not ended
            if ended:
                want = -1.0
            assert rewards[b, k] == pytest.approx(want, abs=1e-9), (b, k)
            kinds = (("person", hit_person), ("lost", d > cfg.lost_distance))
            kinds += (("obstacle", hit_obstacle),)
            reason = next((name for name, hit in kinds if hit), None)
            if reason and not ended:
                seen[reason] += 1
                ended = True
    assert all(seen[kind] for kind in expect), seen
    if "zone" in expect:
        assert seen["zone"] > 100, seen


def test_rollout_evaluate_holds_each_level_goal_for_a_period_then_the_default():
    """``evaluate(paths)`` scores what ``simulate`` (checked by hand above) scores for the
    per-step goals built here: each level's goal held ``period`` steps, the default goal
    (the last row) below a path's last level (-1) and through the tail."""
    rollout = walking_rollout((5.3, -0.7, 0.7, 0.5, 0.0), (4.0, 1.0, 0.4), horizon=23)
    paths = np.array([[0, 2, 4], [1, -1, -1], [4, 4, -1], [2, 0, 3], [-1, -1, -1]])
    default = len(WALKING_GOALS) - 1
    per_step = np.full((len(paths), 23), default)
    for b, path in enumerate(paths):
        for level, a in enumerate(path):
            per_step[b, level * 5 : (level + 1) * 5] = default if a < 0 else a
    want, _ = rollout.simulate(per_step)
    np.testing.assert_array_equal(rollout.evaluate(paths), want)


def test_a_lead_goal_is_its_offset_around_the_forecast_pose_its_lead_later():
    """``leads``: goal ``a`` at step ``k`` is its offset around forecast pose ``k + lead``
    (the last pose past the horizon), moving to ``k + 1 + lead``'s during the step: the
    robot's states recomputed step by step with ``RobotModel`` on those goals."""
    horizon, leads = 30, np.array([0, 7, 0, 12, 40, 0])
    rollout = walking_rollout((5.3, -0.7, 0.7, 0.5, 0.0), (4.0, 1.0, 0.4), horizon)
    leading = Rollout(
        WALKING_CFG,
        rollout.robot_state,
        rollout.forecast,
        rollout.obstacles,
        WALKING_GOALS,
        5,
        RobotModel(WALKING_CFG),
        0.05,
        "end",
        0.5,
        leads=leads,
    )
    forecast, model = rollout.forecast, RobotModel(WALKING_CFG)
    per_step = np.array([np.full(horizon, a) for a in (1, 3, 4)])
    _, states = leading.simulate(per_step)
    for b, a in enumerate((1, 3, 4)):
        state = rollout.robot_state[None].copy()
        for k in range(horizon):
            goal = in_world_frame(WALKING_GOALS[a], forecast[min(k + leads[a], horizon)])
            after = in_world_frame(WALKING_GOALS[a], forecast[min(k + 1 + leads[a], horizon)])
            model.step(state, goal[None], after[None])
            np.testing.assert_allclose(states[b, k], state[0], atol=1e-12)
    # Without leads the same goal sequence drives elsewhere: the lead is what moved it.
    _, plain = rollout.simulate(per_step[:1])
    assert np.abs(plain[0, -1, :2] - states[0, -1, :2]).max() > 0.1
    with pytest.raises(ValueError, match="^leads must be 6 step counts >= 0, got \\[0, -1\\]$"):
        Rollout(
            WALKING_CFG,
            rollout.robot_state,
            forecast,
            rollout.obstacles,
            WALKING_GOALS,
            5,
            model,
            leads=[0, -1],
        )


def test_rollout_evaluate_with_leaf_goal_hold_keeps_the_last_goal_to_the_trees_depth():
    """``leaf_goal="hold"``: below a path's last level its last goal is held to the tree's
    depth (here 3 levels of 5 steps), then the default goal through the tail (8 steps)."""
    cfg, goals = WALKING_CFG, WALKING_GOALS
    obstacles = ObstacleGeometry(np.array([(4.0, 1.0, 0.4)]), np.zeros((0, 4)))
    rollout = Rollout(
        cfg,
        np.array([5.3, -0.7, 0.7, 0.5, 0.0]),
        walking_forecast(23),
        obstacles,
        goals,
        5,
        RobotModel(cfg),
        leaf_goal="hold",
    )
    paths = np.array([[0, 2, 4], [1, -1, -1], [4, 3, -1], [-1, -1, -1]])
    d = len(goals) - 1
    want_goals = [
        [0] * 5 + [2] * 5 + [4] * 5 + [d] * 8,
        [1] * 15 + [d] * 8,
        [4] * 5 + [3] * 10 + [d] * 8,
        [d] * 23,
    ]
    want, _ = rollout.simulate(np.array(want_goals))
    np.testing.assert_array_equal(rollout.evaluate(paths), want)
    assert not np.array_equal(want[1], rollout.simulate(np.array([[1] * 5 + [d] * 18]))[0][0])
    with pytest.raises(ValueError, match="^leaf_goal must be one of"):
        Rollout(
            cfg,
            np.zeros(5),
            walking_forecast(3),
            obstacles,
            goals,
            5,
            RobotModel(cfg),
            leaf_goal="keep",
        )


def in_world_frame(offset, pose):
    """A person-frame offset (ahead, left) as a world point, for the person pose (x, y, th)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array(
        [pose[0] + c * offset[0] - s * offset[1], pose[1] + s * offset[0] + c * offset[1]]
    )


def static_rollout(obstacles, goals, horizon=20, period=5, **options):
    """The robot at the origin facing +x, the person standing at (3, 0) facing -x: a goal
    (ahead, left) in the person's frame is the world point (3 - ahead, -left). ``options``
    go to ``Rollout`` (``obstacle_contact``, ``zone_bonus``)."""
    forecast = np.tile([3.0, 0.0, math.pi], (horizon + 1, 1))
    return Rollout(
        GOAL,
        np.zeros(5),
        forecast,
        obstacles,
        np.asarray(goals, float),
        period,
        RobotModel(GOAL),
        **options,
    )


def static_person_frame(x, y):
    """Distance (m) and bearing (degrees) of the world point (x, y) from ``static_rollout``'s
    person, at (3, 0) facing -x."""
    bearing = math.degrees(math.atan2(y, x - 3.0) - math.pi)
    return math.hypot(x - 3.0, y), (bearing + 180) % 360 - 180


def test_rollout_scores_a_predicted_obstacle_collision_and_every_later_step_as_minus_one():
    wall_point = ObstacleGeometry(np.array([[0.6, 0.0, 0.0]]), np.zeros((0, 4)))
    rollout = static_rollout(wall_point, [(1.5, 0.0), (1.5, 0.0)])
    rewards = rollout.evaluate(np.zeros((1, 4), dtype=int))[0]
    _, states = rollout.simulate(np.zeros((1, 20), dtype=int))
    # The model drives straight along +x; it touches the point once x > 0.6 - 0.25 - 0.05.
    first = int(np.argmax(states[0, :, 0] > 0.6 - GOAL.robot.radius - 0.05))
    assert first > 0
    assert rewards[first] == GOAL.obstacle_collision_reward
    assert np.all(rewards[first + 1 :] == -1.0)
    assert np.all(rewards[:first] > -1.0)


def test_with_obstacle_penalty_a_contact_scores_its_steps_and_the_robot_drives_on():
    """The same point 0.6 m ahead: in contact while the robot's centre is within 0.3 m of
    it; those steps score the obstacle reward, the steps after it the reward of the
    predicted state (as far as the robot then is from the person), never -1 for ever."""
    wall_point = ObstacleGeometry(np.array([[0.6, 0.0, 0.0]]), np.zeros((0, 4)))
    goals = [(1.5, 0.0), (1.5, 0.0)]
    rollout = static_rollout(wall_point, goals, obstacle_contact="penalty")
    rewards, states = rollout.simulate(np.zeros((1, 20), dtype=int))
    contact = np.abs(states[0, :, 0] - 0.6) < GOAL.robot.radius + 0.05
    assert contact.any() and not contact[-1]  # it drove through
    assert np.all(rewards[0, contact] == GOAL.obstacle_collision_reward)
    after = np.flatnonzero(~contact & (np.arange(20) > np.flatnonzero(contact)[-1]))
    for t in after:
        d = 3.0 - states[0, t, 0]
        assert rewards[0, t] == pytest.approx(ref_lbgp(d, 0.0, d < 0.45), abs=1e-6)
    with pytest.raises(ValueError, match="obstacle_contact"):
        static_rollout(wall_point, goals, obstacle_contact="x")


def test_rollout_rewards_match_the_reward_of_the_predicted_states():
    free = ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4)))
    rollout = static_rollout(free, [(1.5, 0.5), (1.5, 0.0)])
    rewards, states = rollout.simulate(np.zeros((1, 20), dtype=int))
    for t in (0, 9, 19):
        d, bearing = static_person_frame(*states[0, t, :2])
        assert rewards[0, t] == pytest.approx(ref_lbgp(d, bearing, d < 0.45))


def test_zone_bonus_adds_its_weight_on_the_predicted_steps_in_the_front_zone():
    free = ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4)))
    rollout = static_rollout(free, [(1.5, 0.2), (1.5, 0.0)], zone_bonus=0.4)
    rewards, states = rollout.simulate(np.zeros((1, 20), dtype=int))
    in_zone = []
    for t in range(20):
        d, bearing = static_person_frame(*states[0, t, :2])
        zone = abs(d - 1.5) < 0.5 and abs(bearing) < 25.0
        in_zone.append(zone)
        assert rewards[0, t] == pytest.approx(ref_lbgp(d, bearing, d < 0.45) + 0.4 * zone)
    assert any(in_zone) and not all(in_zone)  # both cases were checked


def test_cv_forecast_is_a_straight_line_at_the_measured_speed():
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(5.0, 5.0, 0.7), robot_start=(7.0, 6.0, 0.7))
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    human = ScriptedHuman(GOAL)
    for _ in range(10):
        obs, *_ = env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: human(obs[HUMAN_AGENT])})
    x, y, th = env.world.poses()[1]
    v = env.world.velocity[1][0]
    forecast = PersonForecaster("cv", GOAL)(env, 20)
    assert forecast.shape == (21, 3)  # poses (x, y, theta), now to the horizon
    t = GOAL.dt * np.arange(21)
    np.testing.assert_allclose(forecast[:, 0], x + v * t * math.cos(th), atol=1e-12)
    np.testing.assert_allclose(forecast[:, 1], y + v * t * math.sin(th), atol=1e-12)
    np.testing.assert_allclose(forecast[:, 2], th)


class RecordingTrackModel:
    """A stand-in track model: records the track it is given, forecasts a fixed walk in the
    person's frame (0.5 m ahead, 0.1 m left, turned 0.3 rad left after 1 s, linear before)."""

    horizons = np.array([0.5, 1.0])

    class spec:
        n_past = 3

        @staticmethod
        def stride(dt):
            return 2

    def __init__(self):
        self.tracks, self.robot_tracks = [], []

    def predict(self, track, velocity, dt, robot=None):
        self.tracks.append(np.array(track))
        self.robot_tracks.append(np.array(robot))
        return np.array([[0.25, 0.05, 0.15], [0.5, 0.1, 0.3]])


def test_track_forecast_turns_with_the_model_and_reads_each_pose_once():
    """The world forecast is the model's person-frame walk put in the person's frame now (the
    heading turned by the model's turn, to the left); the track the model reads ends with
    the current pose exactly once, whether or not this step was observed already, and the
    robot's poses it gets are those of the same steps."""
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(5.0, 5.0, 0.7), robot_start=(7.0, 6.0, 0.7))
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    model = RecordingTrackModel()
    forecaster = PersonForecaster("track", GOAL, track_model=model)
    human = ScriptedHuman(GOAL)
    poses, robot_poses = [], []
    for _ in range(3):
        forecaster.observe(env)
        poses.append(env.world.poses()[1].copy())
        robot_poses.append(env.world.poses()[0].copy())
        obs, *_ = env.step(
            {ROBOT_AGENT: np.array([1.0, 0.5]), HUMAN_AGENT: human(obs[HUMAN_AGENT])}
        )
    person, robot = env.world.poses()[1], env.world.poses()[0]
    forecast = forecaster(env, 10)  # this step not observed: the current pose is added
    np.testing.assert_array_equal(model.tracks[-1], np.array(poses + [person]))
    np.testing.assert_array_equal(model.robot_tracks[-1], np.array(robot_poses + [robot]))
    forecaster.observe(env)
    forecaster(env, 10)  # observed: not added twice
    np.testing.assert_array_equal(model.tracks[-1], np.array(poses + [person]))
    np.testing.assert_array_equal(model.robot_tracks[-1], np.array(robot_poses + [robot]))
    assert np.ptp(model.robot_tracks[-1][:, 0]) > 0  # the robot moved: its poses are its own
    x, y, th = person
    c, s = math.cos(th), math.sin(th)
    np.testing.assert_allclose(
        forecast[10], [x + 0.5 * c - 0.1 * s, y + 0.5 * s + 0.1 * c, th + 0.3]
    )
    np.testing.assert_allclose(
        forecast[5], [x + 0.25 * c - 0.05 * s, y + 0.25 * s + 0.05 * c, th + 0.15]
    )
    np.testing.assert_allclose(forecast[0], person)


def test_interpolated_track_passes_through_its_knots_and_extrapolates_the_last_segment():
    poses = np.array([[0.25, 0.0, 0.1], [0.5, 0.1, 0.2], [1.0, 0.4, 0.3]])
    out = interpolate_track(poses, np.array([0.5, 1.0, 2.0]), np.array([0.0, 0.5, 0.75, 2.0, 3.0]))
    np.testing.assert_allclose(out[0], 0.0)
    np.testing.assert_allclose(out[1], poses[0])
    np.testing.assert_allclose(out[2], (poses[0] + poses[1]) / 2)
    np.testing.assert_allclose(out[3], poses[2])
    # 1 s more at the last segment's velocity, the heading held
    np.testing.assert_allclose(out[4], [1.5, 0.7, 0.3])


def test_rebuilt_scan_sees_the_robot_body_and_nothing_else_in_an_empty_arena():
    """Person at the arena's centre facing +x, robot 2 m to its left; no obstacles and the
    walls 10 m away (beyond the 6 m range): the only point is the robot's near side, 2 - 0.25
    m away at +90 degrees, in the bin holding the person's ray nearest +90 degrees."""
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(10.0, 10.0, 0.0), robot_start=(10.0, 12.0, 0.0))
    env.reset(seed=0, options={"scenario": scenario})
    bins = rebuilt_person_bins(env, 20)
    angles = env.ray_angles
    ray = int(np.argmin(np.abs(angles - math.pi / 2)))
    edges = np.linspace(0, len(angles), 21).round().astype(int)
    expected_bin = int(np.searchsorted(edges, ray, side="right") - 1)
    want = np.ones(20)
    want[expected_bin] = (2.0 - GOAL.robot.radius) / GOAL.lidar_range
    np.testing.assert_allclose(bins, want, atol=1e-9)


# -- the policies in episodes --------------------------------------------------------------
SHORT = GOAL.with_overrides({"max_steps": 12})
CHEAP = {"n_simulations": 24, "batch": 8}


def episode(policy, seed=3, config=SHORT, record=None):
    """Run one short hand-built episode; returns the robot's actions and both poses."""
    env = FollowAheadEnv(config)
    scenario = make_scenario(
        person_start=(6.0, 6.0, 0.3),
        robot_start=(7.2, 6.6, 0.3),
        circles=[(9.0, 8.5, 0.4)],
        seed=seed,
    )
    obs, _ = env.reset(seed=seed, options={"scenario": scenario})
    human = ScriptedHuman(config)
    if policy is not None:
        policy.reset(seed)
    actions, poses = [], [env.world.poses().copy()]
    while env.agents:
        if policy is not None:
            action = policy.act(obs[ROBOT_AGENT], env)
            if record is not None:
                record.append(policy.last_search)
        else:
            action = record.pop(0)
        actions.append(action)
        obs, *_ = env.step({ROBOT_AGENT: action, HUMAN_AGENT: human(obs[HUMAN_AGENT])})
        poses.append(env.world.poses().copy())
    return actions, np.array(poses)


def test_oracle_search_leaves_the_real_episode_unchanged():
    """The same actions replayed without any search give the same trajectory, exactly."""
    policy = make_policy("mcts-oracle", SHORT, **CHEAP)
    actions, with_search = episode(policy)
    _, without = episode(None, record=list(actions))
    np.testing.assert_array_equal(with_search, without)


def test_search_is_deterministic_and_runs_every_replan_steps():
    searches: list = []
    policy = make_policy("mcts-cv", SHORT, replan_every=3, final="visits", **CHEAP)
    first, _ = episode(policy, record=searches)
    second, _ = episode(make_policy("mcts-cv", SHORT, replan_every=3, final="visits", **CHEAP))
    np.testing.assert_array_equal(np.array(first), np.array(second))
    steps = sorted({s["step"] for s in searches if s is not None})
    assert steps == [0, 3, 6, 9]
    for s in searches:
        assert s["visits"].sum() == CHEAP["n_simulations"]
        assert s["chosen"] == int(np.argmax(s["visits"])) or s["visits"][s["chosen"]] == max(
            s["visits"]
        )


def test_the_policy_sends_the_chosen_goal_of_the_set():
    policy = make_policy("mcts-cv", SHORT, **CHEAP)
    actions, _ = episode(policy)
    goals = policy.goal_offsets[:-1] / SHORT.goal_range
    for a in actions:
        assert np.min(np.abs(goals - a).sum(1)) < 1e-12


def test_the_policy_argument_final_reaches_the_search():
    """``--policy-arg final=best_path`` must change the tree's choice, not only the config
    (a tuning run of an argument that never reached the search would tie by construction)."""
    assert make_policy("mcts-cv", SHORT, **CHEAP).tree.final == "best_path"  # the default
    assert make_policy("mcts-cv", SHORT, **CHEAP, final="visits").tree.final == "visits"


def test_a_chosen_lead_goal_is_sent_as_its_offset_from_the_person_now():
    """A constant-velocity person: the default goal (1.5 m ahead) around its pose 2 s later
    is 1.5 m plus the 2 s walked ahead of it now (the only other goal, 1 m behind the
    person, loses every search)."""
    policy = make_policy("mcts-cv", SHORT, ahead=[-1.0], lateral=[0.0], lead_s=[2.0], **CHEAP)
    searches: list = []
    actions, poses = episode(policy, record=searches)
    walked = 0.0
    for k, (action, search) in enumerate(zip(actions, searches)):
        if k % 2 == 0:  # a search at this step: the person's speed is its last step's
            step = poses[k, 1, :2] - poses[max(k - 1, 0), 1, :2]
            walked = 2.0 * np.hypot(*step) / SHORT.dt
            assert search["chosen"] == 1
        want = np.array([1.5 + walked, 0.0]) / SHORT.goal_range
        np.testing.assert_allclose(action, want, atol=0.02)
    assert actions[-1][0] * SHORT.goal_range > 2.0


def test_a_search_out_of_time_sends_the_default_goal():
    policy = make_policy("mcts-cv", SHORT, time_budget_s=1e-9, **CHEAP)
    actions, _ = episode(policy)
    want = np.array([1.5, 0.0]) / SHORT.goal_range  # the heuristic's goal
    assert policy.last_search["simulations"] == 0
    np.testing.assert_allclose(actions[0], want)


def test_search_log_is_written_per_episode(tmp_path):
    import json

    policy = make_policy("mcts-cv", SHORT, log_search=str(tmp_path), **CHEAP)
    episode(policy, seed=5)
    rows = [json.loads(line) for line in (tmp_path / "search-5.jsonl").open()]
    assert [r["step"] for r in rows] == list(range(0, 12, 2))
    assert all(sum(r["visits"]) == CHEAP["n_simulations"] for r in rows)


def test_the_learned_variant_runs_on_the_shipped_hinn_and_its_forecast_starts_at_the_person():
    policy = make_policy("mcts-hinn", SHORT, **CHEAP)
    searches: list = []
    episode(policy, record=searches)
    forecast = searches[0]["forecast"]
    np.testing.assert_allclose(forecast[0], [6.0, 6.0, 0.3], atol=1e-9)
    assert policy.describe()["hinn"]["manifest"] is not None


def test_candidate_goals_are_drawn_shaded_by_value():
    from fa_marl.envs.colours import CANDIDATE_RAMP

    env = FollowAheadEnv(
        GOAL, render_mode="rgb_array", render_options={"scale": 40.0, "show_lidar": False}
    )
    scenario = make_scenario(person_start=(10.0, 10.0, 0.0), robot_start=(12.0, 10.0, 0.0))
    env.reset(seed=0, options={"scenario": scenario})
    plain = env.render()
    env.annotations["goal_candidates"] = np.array([[3.0, 3.0, 1.0], [5.0, 4.0, 0.0]])
    frame = env.render()
    # World (x, y) m -> pixel (row, column) = ((20 - y) * 40, x * 40), independently.
    assert tuple(frame[680, 120]) == CANDIDATE_RAMP[-1]  # the best candidate
    assert tuple(frame[640, 200]) == CANDIDATE_RAMP[0]  # the worst
    assert tuple(plain[680, 120]) != CANDIDATE_RAMP[-1]
    env.reset(seed=0, options={"scenario": scenario})
    assert env.annotations == {}  # a new episode starts without the last one's marks
    env.close()


def test_the_bench_times_every_registered_mcts_policy(monkeypatch):
    from fa_marl.algos.mcts import bench
    from fa_marl.algos.policies import policy_names

    timed: list[str] = []

    def fake_time(name, searches, repeats, **policy_args):
        timed.append(name)
        if policy_args == {"robot_model": "unicycle"}:
            return 3.0, 256
        if policy_args == {"robot_checkpoint": bench.SECTORS}:
            return 4.0, 256
        return 7.0, 256

    monkeypatch.setattr(bench, "time_decisions", fake_time)
    figures = {f.name: f.value for f in bench.bench_mcts(steps=500, repeats=1)}
    wanted = sorted(n for n in policy_names() if n.startswith("mcts"))
    assert sorted(timed) == sorted(wanted + ["mcts", "mcts"])  # again: unicycle, sectors
    for name in wanted:
        assert figures[name.replace("-", "_") + "_decisions_per_s"] == 7.0
    assert figures["mcts_unicycle_decisions_per_s"] == 3.0
    assert figures["mcts_sectors_decisions_per_s"] == 4.0
    assert figures["mcts_required_decisions_per_s"] == 5.0
    assert figures["mcts_simulations_per_decision"] == 256


def test_the_policy_hands_widening_and_leaf_goal_to_its_search():
    """``widening`` reaches the tree with the goal set's nearest-first order; ``leaf_goal``
    the rollout: a search holding the leaf goal differs from the default one."""
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(10.0, 10.0, 0.0), robot_start=(8.5, 10.0, 0.0))
    env.reset(seed=0, options={"scenario": scenario})
    plain = make_policy("mcts-cv", GOAL)
    widened = make_policy("mcts-cv", GOAL, widening=0.5)
    held = make_policy("mcts-cv", GOAL, leaf_goal="hold")
    assert plain.tree.widening is None and held.tree.widening is None
    assert widened.tree.widening == 0.5
    np.testing.assert_array_equal(widened.tree.child_order, widened.settings.widening_order())
    results = []
    for policy in (plain, widened, held):
        policy.forecaster.observe(env)
        results.append(policy.search(env))
    assert not np.allclose(results[0].values, results[2].values)
    assert widened.tree.n_nodes == results[1].simulations + 1 == 257
    env.close()
