"""MCTS's learned robot model: its features on hand-placed robots and goals, the unicycle
step against the exact circular arc, the numpy forward pass against torch's, the limits
every prediction is held to, the shipped model's behaviour toward goals ahead, to the left
and behind and its open-loop error against the real navigation stack, its checkpoint's
round trip and every refusal, and its wiring into the policy."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from fa_marl.algos.mcts.models import RobotModel, advance_unicycle
from fa_marl.algos.mcts.robot_mlp import (
    DEFAULT_CHECKPOINT,
    LearnedRobotModel,
    StackMLP,
    load_robot_mlp,
    save_robot_mlp,
    stack_features,
)
from fa_marl.algos.policies import make_policy
from fa_marl.common.manifest import CheckpointError, ManifestError, write_manifest
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from tests.contract_helpers import make_scenario
from tests.helpers import exactly

GOAL = EnvConfig(robot_action="goal")
DT = GOAL.dt


def test_features_of_a_hand_placed_robot_and_moving_goal():
    # Robot at (1, 2) facing +y (pi/2), driving 0.4 m/s while turning 0.3 rad/s; the goal
    # 2 m along +y (straight ahead), moving +x in the world at 1 m/s: to the robot's right.
    state = np.array([[1.0, 2.0, math.pi / 2, 0.4, 0.3]])
    goal = np.array([[1.0, 4.0]])
    f = stack_features(state, goal, goal + [[1.0 * DT, 0.0]], DT)[0]
    np.testing.assert_allclose(f, [2.0, 0.0, 2.0, 1.0, 0.0, 0.0, -1.0, 0.4, 0.3], atol=1e-12)
    # A goal behind and to the left of a robot facing +x: bearing 135 degrees.
    state = np.array([[0.0, 0.0, 0.0, 0.0, 0.0]])
    f = stack_features(state, np.array([[-1.0, 1.0]]), np.array([[-1.0, 1.0]]), DT)[0]
    np.testing.assert_allclose(f[:5], [-1.0, 1.0, math.sqrt(2), -math.sqrt(0.5), math.sqrt(0.5)])
    np.testing.assert_allclose(f[5:7], [0.0, 0.0])
    # Facing 30 degrees, the goal moving (1, 2) m/s in the world: rotated by -30 degrees.
    th = math.radians(30.0)
    state = np.array([[0.0, 0.0, th, 0.0, 0.0]])
    goal = np.array([[1.0, 0.0]])
    f = stack_features(state, goal, goal + [[1.0 * DT, 2.0 * DT]], DT)[0]
    c, s = math.cos(th), math.sin(th)
    np.testing.assert_allclose(f[:2], [c, -s], atol=1e-12)
    np.testing.assert_allclose(f[5:7], [c + 2 * s, -s + 2 * c], atol=1e-9)


def test_the_unicycle_step_follows_the_exact_arc():
    # At constant v and w the chord step is exact: the robot stays on the circle of radius
    # v / w around its starting centre, its heading advancing by w dt per step.
    v, w, theta0 = 0.6, 0.9, 0.4
    state = np.array([[2.0, -1.0, theta0, 0.0, 0.0]])
    centre = state[0, :2] + v / w * np.array([-math.sin(theta0), math.cos(theta0)])
    for k in range(1, 31):
        advance_unicycle(state, np.array([v]), np.array([w]), DT)
        theta = theta0 + w * DT * k
        expected = centre + v / w * np.array([math.sin(theta), -math.cos(theta)])
        np.testing.assert_allclose(state[0, :2], expected, atol=1e-9)
        assert state[0, 2] == pytest.approx(theta)
    np.testing.assert_array_equal(state[0, 3:], [v, w])
    straight = np.array([[0.0, 0.0, math.pi, 0.0, 0.0]])
    advance_unicycle(straight, np.array([0.5]), np.array([0.0]), DT)
    np.testing.assert_allclose(straight[0, :3], [-0.05, 0.0, math.pi], atol=1e-12)


def random_net(seed: int = 0, hidden=(8, 8)) -> StackMLP:
    torch.manual_seed(seed)
    mean, scale = torch.randn(9), torch.rand(9) + 0.5
    return StackMLP(mean, scale, torch.tensor([0.1, 0.3]), hidden).eval()


def test_a_net_built_from_float64_statistics_runs_in_float32():
    # The training script passes numpy (float64) statistics; the buffers must be float32 like
    # the weights, or the forward pass mixes dtypes.
    rng = np.random.default_rng(0)
    net = StackMLP(rng.normal(size=9), rng.random(9) + 0.5, np.array([0.1, 0.3]), (8,))
    assert {b.dtype for b in net.buffers()} == {torch.float32}
    assert net(torch.zeros(3, 9)).dtype == torch.float32


def test_the_numpy_forward_pass_is_torchs():
    net = random_net(hidden=(16, 8))
    features = np.random.default_rng(1).normal(size=(50, 9))
    with torch.no_grad():
        expected = net(torch.as_tensor(features, dtype=torch.float32)).double().numpy()
    got = LearnedRobotModel(net, GOAL).change(features)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_every_prediction_is_held_to_the_robots_limits(sign):
    lim = GOAL.robot
    net = random_net()
    with torch.no_grad():  # a net that asks for a huge change of v and w
        net.net[-1].weight.zero_()
        net.net[-1].bias.fill_(sign * 1e3)
    model = LearnedRobotModel(net, GOAL)
    state = np.array([[0.0, 0.0, 0.0, 0.1, 0.2]])
    model.step(state, np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]))
    assert state[0, 3] == pytest.approx(0.1 + sign * lim.max_accel * DT)
    assert state[0, 4] == pytest.approx(0.2 + sign * lim.max_turn_accel * DT)
    for _ in range(50):
        model.step(state, np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]))
    top = lim.max_speed if sign > 0 else -lim.max_reverse_speed
    assert state[0, 3] == pytest.approx(top)
    assert state[0, 4] == pytest.approx(sign * lim.max_turn_rate)


def shipped() -> LearnedRobotModel:
    return load_robot_mlp(GOAL)


def drive(model, goal_in_robot_frame, steps=10, v0=0.0):
    """The robot's state after ``steps`` toward a fixed goal given in its starting frame."""
    state = np.array([[0.0, 0.0, 0.0, v0, 0.0]])
    goal = np.array([goal_in_robot_frame], float)
    for _ in range(steps):
        model.step(state, goal, goal)
    return state[0]


def test_the_shipped_model_drives_toward_a_goal_ahead_and_turns_toward_one_aside():
    model = shipped()
    ahead = drive(model, (3.0, 0.0))
    assert ahead[3] > 0.4 and ahead[0] > 0.2 and abs(ahead[1]) < 0.1
    left = drive(model, (1.0, 1.5))
    right = drive(model, (1.0, -1.5))
    assert left[4] > 0.2 and left[2] > 0.2 and left[1] > 0.0
    assert right[4] < -0.2 and right[2] < -0.2 and right[1] < 0.0


def test_under_a_goal_behind_it_the_shipped_model_turns_at_speed_as_the_real_stack_does():
    # The real stack, cruising at full speed when its goal jumps 2 m behind it (the person
    # standing), keeps its speed and turns toward the goal's side up to the turn-rate limit
    # (a U-turn at 0.8 m/s); the unicycle brakes instead.
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(8.5, 6.0, 0.0), robot_start=(6.0, 6.0, 0.0), seed=1)
    env.reset(seed=1, options={"scenario": scenario})
    stand = np.zeros(2)
    for _ in range(8):  # toward a goal 2 m ahead: full speed
        env.step({ROBOT_AGENT: np.array([-0.5, 0.0]) / GOAL.goal_range, HUMAN_AGENT: stand})
    assert env.world.command[0][0] == pytest.approx(GOAL.robot.max_speed)
    offset = np.array([-4.0, 0.3])  # 2 m behind the robot, a little to its left
    goal = np.array([to_world(env.world.poses()[1], offset)])
    models = {"mlp": shipped(), "unicycle": RobotModel(GOAL)}
    states = {
        name: np.concatenate((env.world.poses()[0], env.world.command[0]))[None] for name in models
    }
    real, predicted = [], {name: [] for name in models}
    for _ in range(6):
        env.step({ROBOT_AGENT: offset / GOAL.goal_range, HUMAN_AGENT: stand})
        real.append(env.world.command[0].copy())
        for name, model in models.items():
            model.step(states[name], goal, goal)
            predicted[name].append(states[name][0, 3:].copy())
    real = np.array(real)
    assert (real[:, 0] > 0.6).all() and real[-1, 1] > 1.5  # what the test relies on
    mlp, unicycle = np.array(predicted["mlp"]), np.array(predicted["unicycle"])
    assert (mlp[:, 0] > 0.6).all() and mlp[-1, 1] > 1.2
    assert np.abs(mlp - real).mean() < np.abs(unicycle - real).mean()


def test_the_shipped_model_tracks_the_real_navigation_stack_better_than_the_unicycle():
    # Real goal-mode rollouts from a hand-placed start: every 10 steps of the robot driving
    # to the heuristic's goal, a copy of the env is driven 2 s to one of five goals (person
    # frame) while the person walks on at 0.3 m/s, turning gently; each model drives its
    # robot to the same goals around the person's real poses from the same start.
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(5.0, 6.0, 0.0), robot_start=(5.5, 7.0, -0.5), seed=2)
    env.reset(seed=2, options={"scenario": scenario})
    walk = np.array([0.5, 0.1])
    offsets = [(0.75, 1.0), (2.25, -1.0), (1.25, 0.0), (1.75, 0.5), (0.75, -0.5)]
    errors = {"mlp": [], "unicycle": []}
    models = {"mlp": shipped(), "unicycle": RobotModel(GOAL)}
    for k in range(10):
        for _ in range(10):
            env.step({ROBOT_AGENT: np.array([1.5, 0.0]) / GOAL.goal_range, HUMAN_AGENT: walk})
        sim = copy.deepcopy(env)
        offset = np.array(offsets[k % len(offsets)])
        person, robot = [sim.world.poses()[1].copy()], []
        for _ in range(20):
            sim.step({ROBOT_AGENT: offset / GOAL.goal_range, HUMAN_AGENT: walk})
            person.append(sim.world.poses()[1].copy())
            robot.append(sim.world.poses()[0].copy())
        for name, model in models.items():
            state = np.concatenate((env.world.poses()[0], env.world.command[0]))[None]
            for t in range(20):
                goal = np.array([to_world(person[t], offset)])
                model.step(state, goal, np.array([to_world(person[t + 1], offset)]))
            errors[name].append(float(np.hypot(*(state[0, :2] - robot[-1][:2]))))
    mlp, unicycle = np.mean(errors["mlp"]), np.mean(errors["unicycle"])
    assert mlp < 0.15 and mlp < 0.6 * unicycle, errors


def to_world(pose, offset):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[0] + c * offset[0] - s * offset[1], pose[1] + s * offset[0] + c * offset[1]


def test_a_saved_model_loads_to_the_same_predictions(tmp_path):
    net = random_net(3)
    path = tmp_path / "robot.pt"
    save_robot_mlp(net, path)
    features = np.random.default_rng(0).normal(size=(5, 9))
    expected = LearnedRobotModel(net, GOAL).change(features)
    np.testing.assert_array_equal(load_robot_mlp(GOAL, path).change(features), expected)


def test_missing_foreign_corrupt_and_mismatched_checkpoints_are_refused(tmp_path):
    missing = tmp_path / "missing.pt"
    with pytest.raises(CheckpointError, match="missing.pt not found: train one with"):
        load_robot_mlp(GOAL, missing)
    foreign = tmp_path / "foreign.pt"
    torch.save({"format": "something else"}, foreign)
    with pytest.raises(CheckpointError, match="is not a fa_marl.robot_mlp.v1 checkpoint"):
        load_robot_mlp(GOAL, foreign)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file")
    with pytest.raises(CheckpointError, match="^robot model .*garbage.pt is corrupt"):
        load_robot_mlp(GOAL, garbage)
    bad = random_net()
    with torch.no_grad():
        bad.net[0].weight[0, 0] = float("nan")
    save_robot_mlp(bad, tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="nan.pt is corrupt: non-finite weights"):
        load_robot_mlp(GOAL, tmp_path / "nan.pt")
    payload = torch.load(tmp_path / "nan.pt", weights_only=True)
    del payload["state_dict"]["out_scale"]
    torch.save(payload, tmp_path / "short.pt")
    with pytest.raises(CheckpointError, match="short.pt does not load"):
        load_robot_mlp(GOAL, tmp_path / "short.pt")
    payload = torch.load(tmp_path / "nan.pt", weights_only=True)
    payload["state_dict"]["extra"] = torch.zeros(1)
    torch.save(payload, tmp_path / "long.pt")
    with pytest.raises(CheckpointError, match="long.pt does not load"):
        load_robot_mlp(GOAL, tmp_path / "long.pt")
    good = tmp_path / "good.pt"
    save_robot_mlp(random_net(), good)
    write_manifest(good, method="mcts_robot_model", command="test", seed=0, env_config={},
                   env_steps=0, wall_time_s=0.0)  # fmt: skip
    save_robot_mlp(random_net(5), good)  # the file changed after its manifest was written
    with pytest.raises(ManifestError):
        load_robot_mlp(GOAL, good)


def test_a_model_fitted_to_another_robot_or_control_step_is_refused(tmp_path):
    """The manifest's env config is compared with the env's: another speed limit or control
    step is refused with both values named; another mass (contacts only) is not."""
    from dataclasses import replace

    path = tmp_path / "fast.pt"
    save_robot_mlp(random_net(), path)
    fast = GOAL.replace(robot=replace(GOAL.robot, max_speed=1.0), dt=0.05)
    write_manifest(path, method="mcts_robot_model", command="test", seed=0,
                   env_config=fast.to_dict(), env_steps=0, wall_time_s=0.0)  # fmt: skip
    with pytest.raises(CheckpointError) as refused:
        load_robot_mlp(GOAL, path)
    message = str(refused.value)
    assert "fast.pt was fitted to another robot" in message
    assert "dt 0.05 (this env: 0.1)" in message
    assert "robot.max_speed 1.0 (this env: 0.8)" in message
    assert "max_turn_rate" not in message  # the limits that agree are not named
    assert message.endswith("or plan with robot_model=unicycle")
    load_robot_mlp(fast, path)  # the env it was fitted to loads it
    heavier = GOAL.replace(robot=replace(GOAL.robot, mass=GOAL.robot.mass + 10))
    write_manifest(path, method="mcts_robot_model", command="test", seed=0,
                   env_config=heavier.to_dict(), env_steps=0, wall_time_s=0.0)  # fmt: skip
    load_robot_mlp(GOAL, path)
    slower = GOAL.replace(robot=replace(GOAL.robot, max_accel=1.0))
    with pytest.raises(CheckpointError, match=r"robot.max_accel 1.5 \(this env: 1.0\)"):
        load_robot_mlp(slower)  # the shipped model, fitted to the default robot


def test_the_policy_plans_with_the_model_it_is_given(tmp_path):
    cheap = {"n_simulations": 16, "batch": 8}
    mlp = make_policy("mcts-cv", GOAL, **cheap)  # the default
    assert isinstance(mlp.robot_model, LearnedRobotModel)
    assert mlp.describe()["robot_checkpoint"] == "fa_marl/checkpoints/robot_mlp_v1.pt"
    assert mlp.describe()["settings"]["robot_model"] == "mlp"
    unicycle = make_policy("mcts-cv", GOAL, robot_model="unicycle", **cheap)
    assert isinstance(unicycle.robot_model, RobotModel)
    assert "robot_checkpoint" not in unicycle.describe()
    other = tmp_path / "other.pt"
    save_robot_mlp(random_net(), other)
    chosen = make_policy("mcts-cv", GOAL, robot_model="mlp", robot_checkpoint=str(other), **cheap)
    assert chosen.robot_model.weights[0].shape == (9, 8)  # the file given, not the default
    message = "robot_checkpoint is the mlp robot model's; robot_model=unicycle takes none"
    with pytest.raises(ConfigError, match=exactly(message)):
        make_policy("mcts-cv", GOAL, robot_model="unicycle", robot_checkpoint=str(other), **cheap)
    message = "mcts robot_model must be one of ('unicycle', 'mlp'), got 'stack'"
    with pytest.raises(ConfigError, match=exactly(message)):
        make_policy("mcts-cv", GOAL, robot_model="stack", **cheap)
    assert DEFAULT_CHECKPOINT.with_suffix(".json").is_file()  # shipped with its manifest
