"""MCTS's learned robot model with obstacle sectors: the sectors of hand-placed points and a
person's disc worked out by hand, the stack's points (the robot's lidar, off the person's
body) against the true geometry, the refusals, the checkpoint's round trip, the rollout
handing the model the points and the forecast person at every step, and the shipped
``robot_mlp_v2.pt`` and ``robot_mlp_v3.pt`` against the real navigation stack beside an
obstacle."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from fa_marl.algos.mcts.models import Rollout, stack_points
from fa_marl.algos.mcts.robot_mlp import (
    DEFAULT_CHECKPOINT,
    SECTOR_RANGE,
    LearnedRobotModel,
    StackMLP,
    load_robot_mlp,
    obstacle_sectors,
    save_robot_mlp,
)
from fa_marl.algos.policies import make_policy
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.geometry import ObstacleGeometry
from tests.contract_helpers import make_scenario

GOAL = EnvConfig(robot_action="goal")
SHIPPED_WITH_SECTORS = ("robot_mlp_v2.pt", "robot_mlp_v3.pt")
FAR = np.array([100.0, 100.0])  # a person out of every sector's range


def test_sectors_of_hand_placed_points_around_a_robot_facing_up():
    # The robot at (1, 1) facing +y; four sectors of 90 degrees: 0 ahead (+y), 1 to its
    # left (-x), 2 behind (-y), 3 to its right (+x). Proximity 1 - d / 2 m.
    state = np.array([[1.0, 1.0, math.pi / 2, 0.3, 0.0]])
    points = np.array(
        [
            [1.0, 2.0],  # ahead, 1 m: 0.5
            [1.0, 1.5],  # ahead, 0.5 m: 0.75, the nearer one counts
            [0.0, 1.0],  # left, 1 m: 0.5
            [1.0, 0.2],  # behind, 0.8 m: 0.6
            [5.0, 1.0],  # right, 4 m: beyond the range, 0
        ]
    )
    got = obstacle_sectors(state, points, FAR, 0.3, 4)
    np.testing.assert_allclose(got, [[0.75, 0.5, 0.6, 0.0]], atol=1e-12)
    # The person's disc counts from its edge: 1.5 m to the right, radius 0.3 -> 1 - 1.2 / 2.
    got = obstacle_sectors(state, points[:1], np.array([2.5, 1.0]), 0.3, 4)
    np.testing.assert_allclose(got, [[0.5, 0.0, 0.0, 0.4]], atol=1e-12)
    assert SECTOR_RANGE == 2.0


def test_sector_edges_and_a_batch_of_robots():
    # Eight sectors of 45 degrees: sector 0 spans (-22.5, 22.5) degrees of bearing. A point
    # 1 m away at 20 degrees is in sector 0, at 25 degrees in sector 1, at -25 in sector 7,
    # at 180 in sector 4. A second robot facing -x sees the same points turned by 180.
    def at(deg):
        return [math.cos(math.radians(deg)), math.sin(math.radians(deg))]

    points = np.array([at(20.0), at(25.0), at(-25.0), at(180.0)])
    points[1:] *= [[1.5], [1.5], [1.5]]  # 1.5 m away: proximity 0.25; the first 1 m: 0.5
    states = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.pi, 0.0, 0.0]])
    got = obstacle_sectors(states, points, FAR, 0.3, 8)
    want = np.zeros((2, 8))
    want[0, [0, 1, 7, 4]] = [0.5, 0.25, 0.25, 0.25]
    # facing 180: the points are at 20 - 180 = -160 (sector 4), -155 (5), 155 (3), 0 (0)
    want[1, [4, 5, 3, 0]] = [0.5, 0.25, 0.25, 0.25]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_stack_points_are_the_robots_lidar_off_the_persons_body():
    # A cylinder 2 m ahead of the robot and the person 1.5 m to the robot's left, walls out
    # of range: every point lies on the cylinder's surface, none on the person's.
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(
        person_start=(10.0, 11.5, 0.0), robot_start=(10.0, 10.0, 0.0), circles=[(12.0, 10.0, 0.4)]
    )
    env.reset(seed=0, options={"scenario": scenario})
    points = stack_points(env)
    assert len(points) >= 3
    np.testing.assert_allclose(np.hypot(*(points - [12.0, 10.0]).T), 0.4, atol=0.02)
    # The robot's lidar does see the person; those points are the ones left out.
    from fa_marl.algos.mcts.models import robot_obstacles

    seen = robot_obstacles(env).circles[:, :2]
    on_person = np.hypot(*(seen - [10.0, 11.5]).T) < GOAL.person.radius + 0.05
    assert on_person.sum() >= 1 and len(seen) == len(points) + on_person.sum()


def sector_net(seed: int = 0, sectors: int = 8) -> StackMLP:
    torch.manual_seed(seed)
    n = 9 + sectors
    return StackMLP(torch.randn(n), torch.rand(n) + 0.5, torch.tensor([0.1, 0.3]), (8,)).eval()


def test_a_model_with_sectors_reads_them_and_needs_them():
    net = sector_net()
    model = LearnedRobotModel(net, GOAL)
    assert model.n_sectors == 8 and model.weights[0].shape == (17, 8)
    goal = np.array([[2.0, 0.0]])
    state = np.zeros((1, 5))
    with pytest.raises(ValueError, match="reads 8 obstacle sectors: step\\(\\) needs"):
        model.step(state, goal, goal)
    clear, blocked = np.zeros((1, 5)), np.zeros((1, 5))
    model.step(clear, goal, goal, np.zeros((0, 2)), FAR)
    model.step(blocked, goal, goal, np.array([[0.5, 0.0]]), FAR)
    assert not np.array_equal(clear, blocked)  # a point ahead changes the prediction


def test_a_saved_sector_model_loads_to_the_same_predictions_and_a_mismatch_is_refused(tmp_path):
    net = sector_net(3)
    path = tmp_path / "robot.pt"
    save_robot_mlp(net, path)
    features = np.random.default_rng(0).normal(size=(5, 17))
    loaded = load_robot_mlp(GOAL, path)
    assert loaded.n_sectors == 8
    np.testing.assert_array_equal(
        loaded.change(features), LearnedRobotModel(net, GOAL).change(features)
    )
    payload = torch.load(path, weights_only=True)
    assert payload["obstacle_sectors"] == 8 and payload["sector_range_m"] == SECTOR_RANGE
    torch.save({**payload, "obstacle_sectors": 4}, tmp_path / "four.pt")
    with pytest.raises(
        CheckpointError, match="records 4 obstacle sectors of 2.0 m, its weights read 8"
    ):
        load_robot_mlp(GOAL, tmp_path / "four.pt")
    torch.save({**payload, "sector_range_m": 3.0}, tmp_path / "wide.pt")
    with pytest.raises(CheckpointError, match="of 3.0 m, .* this version 2.0 m"):
        load_robot_mlp(GOAL, tmp_path / "wide.pt")
    # A model without sectors is saved as before they existed: no sector keys.
    save_robot_mlp(sector_net(sectors=0), tmp_path / "plain.pt")
    assert "obstacle_sectors" not in torch.load(tmp_path / "plain.pt", weights_only=True)


class Recorder:
    """A robot model that stands still and records what each step is given."""

    def __init__(self):
        self.calls = []

    def step(self, state, goal, goal_next, points=None, person=None):
        self.calls.append((points, None if person is None else np.array(person)))


def test_the_rollout_gives_the_model_its_points_and_the_forecast_person_at_every_step():
    horizon = 6
    forecast = np.column_stack(
        (np.arange(horizon + 1) * 0.1, np.ones(horizon + 1), np.zeros(horizon + 1))
    )
    points = np.array([[3.0, 3.0], [4.0, 1.0]])
    model = Recorder()
    rollout = Rollout(
        GOAL,
        np.array([0.0, 0.0, 0.0, 0.0, 0.0]),
        forecast,
        ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4))),
        np.array([[1.5, 0.0], [1.0, 0.5]]),
        3,
        model,
        stack_points=points,
    )
    rollout.evaluate(np.array([[0, 1]]))
    assert len(model.calls) == horizon
    for t, (given, person) in enumerate(model.calls):
        assert given is points
        np.testing.assert_array_equal(person, [0.1 * t, 1.0])  # the pose at the step's start


def test_the_policy_hands_a_sector_model_the_stack_points(tmp_path):
    path = tmp_path / "sectors.pt"
    save_robot_mlp(sector_net(), path)
    policy = make_policy("mcts-cv", GOAL, robot_checkpoint=str(path), n_simulations=16, batch=8)
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(
        person_start=(6.0, 6.0, 0.3), robot_start=(7.2, 6.6, 0.3), circles=[(9.0, 8.5, 0.4)]
    )
    obs, _ = env.reset(seed=1, options={"scenario": scenario})
    policy.reset(1)
    action = policy.act(obs[ROBOT_AGENT], env)  # a model without its points would raise
    assert np.isfinite(action).all() and policy.last_search["simulations"] == 16


def to_world(pose, offset):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[0] + c * offset[0] - s * offset[1], pose[1] + s * offset[0] + c * offset[1]


@pytest.mark.parametrize("name", SHIPPED_WITH_SECTORS)
def test_a_shipped_sector_model_tracks_the_stack_around_an_obstacle_better_than_v1(name):
    # The robot 0.5 m behind and 1 m left of the person, who walks +x at 0.5 m/s; the goal
    # 2.5 m ahead and 1 m left of the person; a cylinder (radius 0.35 m) on the robot's way,
    # at nine places. The real stack drives around it for 2 s; each model drives from the
    # same start to the same goals around the person's real poses.
    walk, offset = np.array([0.5, 0.0]), np.array([2.5, 1.0])
    models = {
        "v1": load_robot_mlp(GOAL, DEFAULT_CHECKPOINT.parent / "robot_mlp_v1.pt"),
        "sectors": load_robot_mlp(GOAL, DEFAULT_CHECKPOINT.parent / name),
    }
    errors = {model: [] for model in models}
    for cx in (6.6, 7.0, 7.4):
        for cy in (6.8, 7.1, 7.4):
            env = FollowAheadEnv(GOAL)
            scenario = make_scenario(
                person_start=(5.0, 6.0, 0.0),
                robot_start=(5.5, 7.0, 0.0),
                circles=[(cx, cy, 0.35)],
                seed=2,
            )
            env.reset(seed=2, options={"scenario": scenario})
            sim = copy.deepcopy(env)
            person = [sim.world.poses()[1].copy()]
            for _ in range(20):
                sim.step({ROBOT_AGENT: offset / GOAL.goal_range, HUMAN_AGENT: walk})
                person.append(sim.world.poses()[1].copy())
            robot = sim.world.poses()[0]
            points = stack_points(env)
            for label, model in models.items():
                state = np.concatenate((env.world.poses()[0], env.world.command[0]))[None]
                for t in range(20):
                    goal = np.array([to_world(person[t], offset)])
                    goal_next = np.array([to_world(person[t + 1], offset)])
                    model.step(state, goal, goal_next, points, person[t][:2])
                errors[label].append(float(np.hypot(*(state[0, :2] - robot[:2]))))
    v1, sectors = np.mean(errors["v1"]), np.mean(errors["sectors"])
    assert sectors < 0.3 and sectors < 0.7 * v1, errors
