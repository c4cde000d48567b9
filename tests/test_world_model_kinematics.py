"""The dream's rebuilt geometry (``LatentKinematics``): z_{t+1}'s pose histories, relative
heading and previous action from z_t, the action and the velocities.

Checked against a hand-built step of two agents on circular arcs (the relative state
computed here from their world poses, not by the env's code), against the env's own
observations over real goal-mode episodes, and inside ``DreamEnv``, ``predict`` and
``dream_fitness`` (a rigged M whose draw moves the robot, which the rebuild overrides).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.dream import DreamEnv, population_returns, predict
from fa_marl.algos.world_model.kinematics import LatentKinematics, UnicycleRobot, dream_kinematics
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import robot_env
from tests.test_world_model import tiny_config
from tests.test_world_model_latent_reward import _m_moving_the_robot, latent_with_robot_at
from tests.test_world_model_scaled_m import command_line_config

SCAN = 3  #: scan-latent values in front of the relative state in these tests
CONFIG = EnvConfig()
K = 10  #: history samples (README's layout table: robot_history 0:20, person_history 20:40)
ROBOT_V, PERSON_V, HEADING, ACTION = 40, 42, 44, 45  #: offsets in the relative state
DT, SCALE = 0.1, 6.0


def _arc(x, y, heading, v, w, steps):
    """Poses [steps + 1, 3] of a unicycle at constant v (m/s) and w (rad/s), every DT."""
    poses = [(x, y, heading)]
    for _ in range(steps):
        x, y, heading = poses[-1]
        new = heading + w * DT
        if abs(w) > 1e-12:
            x, y = (
                x + v / w * (math.sin(new) - math.sin(heading)),
                y - v / w * (math.cos(new) - math.cos(heading)),
            )
        poses.append((x, y, new))
    return np.array(poses)


def _relative_state(robot, person, v_w, action):
    """robot_0's relative state (47 values) from the last K poses of each agent, computed
    from the layout table: positions in the person's newest frame / 6 m, oldest first."""
    px, py, ph = person[-1]
    c, s = math.cos(ph), math.sin(ph)
    out = []
    for poses in (robot, person):
        for x, y, _ in poses[-K:]:
            dx, dy = x - px, y - py
            out += [(c * dx + s * dy) / SCALE, (-s * dx + c * dy) / SCALE]
    out += list(v_w)
    out.append(((robot[-1, 2] - ph + math.pi) % (2 * math.pi) - math.pi) / math.pi)
    out += list(action)
    return torch.tensor(out, dtype=torch.float32)


def test_a_hand_built_step_of_two_agents_on_arcs_is_rebuilt():
    # the robot 1.2 m ahead-left, turning right at 0.7 m/s; the person turning left
    robot = _arc(1.0, 0.7, 0.3, 0.7, -1.5, K)
    person = _arc(0.0, 0.0, 0.2, 0.5, 0.8, K)
    velocities = (0.7 / 0.8, -1.5 / 1.8, 0.5 / 0.6, 0.8 / 1.0)
    before = _relative_state(robot[:K], person[:K], velocities, (0.1, -0.2))
    after = _relative_state(robot[1:], person[1:], velocities, (0.4, 1.0))
    z = torch.cat([torch.full((SCAN,), 0.3), before])[None]
    drawn = torch.cat([torch.full((SCAN,), -0.7), torch.full((47,), 5.0)])[None]
    drawn[0, SCAN + ROBOT_V : SCAN + HEADING] = after[ROBOT_V:HEADING]
    action = torch.tensor([[0.4, 1.7]])  # clipped to 1.0, as the env records it
    rebuilt = LatentKinematics(CONFIG, SCAN)(z, drawn, action)[0]
    # an arc's chord is shorter than v dt by under 1e-4 m here: 2e-5 latent units
    torch.testing.assert_close(rebuilt[SCAN:], after, atol=2e-5, rtol=0)
    torch.testing.assert_close(rebuilt[:SCAN], torch.full((SCAN,), -0.7))  # V's: the draw's


def test_with_drawn_newest_poses_only_the_older_samples_are_carried_on():
    """``newest="drawn"``: M's newest robot sample, the person's previous position in its
    new frame and the relative heading are kept; the older samples follow them exactly (no
    chord: the frame's step is given)."""
    robot = _arc(1.0, 0.7, 0.3, 0.7, -1.5, K)
    person = _arc(0.0, 0.0, 0.2, 0.5, 0.8, K)
    velocities = (0.7 / 0.8, -1.5 / 1.8, 0.5 / 0.6, 0.8 / 1.0)
    before = _relative_state(robot[:K], person[:K], velocities, (0.1, -0.2))
    after = _relative_state(robot[1:], person[1:], velocities, (0.4, 1.0))
    drawn = torch.full((47,), 5.0)
    for kept in (slice(18, 20), slice(36, 38), slice(ROBOT_V, HEADING + 1)):
        drawn[kept] = after[kept]
    kinematics = LatentKinematics(CONFIG, 0, newest="drawn")
    rebuilt = kinematics(before[None], drawn[None], torch.tensor([[0.4, 1.0]]))[0]
    torch.testing.assert_close(rebuilt, after, atol=1e-6, rtol=0)
    drawn[18] += 0.01  # the robot's newest sample is M's, whatever the velocities say
    rebuilt = kinematics(before[None], drawn[None], torch.tensor([[0.4, 1.0]]))[0]
    assert rebuilt[18].item() == pytest.approx(after[18].item() + 0.01, abs=1e-6)


def test_an_unknown_source_of_the_newest_poses_is_refused():
    message = "newest must be one of ('velocities', 'drawn'), got 'both'"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        LatentKinematics(CONFIG, SCAN, newest="both")


def test_steps_of_real_goal_mode_episodes_are_rebuilt():
    """The env's consecutive observations: the person's history to 1e-4 latent units (0.6
    mm), the robot's to 1 cm where it pushes something, 1.5 mm on average; headings and
    previous actions exact; with the newest poses given (``drawn``), everything exact."""
    env = robot_env(CONFIG.replace(robot_action="goal"))
    kinematics = LatentKinematics(CONFIG, 0)
    rng = np.random.default_rng(1)
    before, after, actions = [], [], []
    for episode in range(3):
        obs, _ = env.reset(seed=300 + episode)
        for _ in range(120):
            action = rng.uniform(-1.2, 1.2, 2).astype(np.float32)  # some outside [-1, 1]
            new, _, terminated, truncated, _ = env.step(action)
            before.append(obs[:47]), after.append(new[:47]), actions.append(action)
            obs = new
            if terminated or truncated:
                break
    z, nxt = torch.as_tensor(np.array(before)), torch.as_tensor(np.array(after))
    rebuilt = kinematics(z, nxt, torch.as_tensor(np.array(actions)))
    unsaturated = (z[:, :40].abs() < 0.99).all(1) & (nxt[:, :40].abs() < 0.99).all(1)
    assert unsaturated.sum() > 200
    error = (rebuilt - nxt)[unsaturated].abs()
    assert error[:, 20:40].max() < 1e-4
    assert error[:, :20].max() < 0.01 / SCALE and error[:, :20].mean() < 0.0015 / SCALE
    assert error[:, HEADING].max() < 1e-5
    assert torch.equal(rebuilt[:, ACTION:], nxt[:, ACTION:])
    assert torch.equal(rebuilt[:, ROBOT_V:HEADING], nxt[:, ROBOT_V:HEADING])
    # with the newest poses given, the older samples are exact (float32)
    carried = LatentKinematics(CONFIG, 0, newest="drawn")(
        z, nxt, torch.as_tensor(np.array(actions))
    )
    assert (carried - nxt)[unsaturated].abs().max() < 1e-6


def test_drawn_velocities_are_clipped_to_the_envs_range():
    z = torch.zeros(2, SCAN + 47)
    drawn = z.clone()
    drawn[:, SCAN + ROBOT_V : SCAN + HEADING] = torch.tensor(
        [[1.4, 0.0, 1.5, 0.0], [0.2, -3.0, 0.5, -2.0]]
    )
    out = LatentKinematics(CONFIG, SCAN)(z, drawn, torch.zeros(2, 2))
    velocities = out[:, SCAN + ROBOT_V : SCAN + HEADING]
    torch.testing.assert_close(
        velocities, torch.tensor([[1.0, 0.0, 1.0, 0.0], [0.2, -1.0, 0.5, -1.0]])
    )
    # straight on at full speed: the robot 0.08 m, the person 0.06 m along the person's heading
    assert out[0, SCAN + 18].item() == pytest.approx((0.08 - 0.06) / SCALE, abs=1e-7)


def test_histories_that_do_not_advance_a_sample_a_step_are_refused():
    message = "the histories must advance one sample a step: history_dt 0.2 s, dt 0.1 s"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        LatentKinematics(CONFIG.replace(history_dt=0.2), SCAN)


def test_latents_of_another_size_are_refused():
    kinematics = LatentKinematics(CONFIG, SCAN)
    message = "latents must be [..., 50] and alike, got (2, 49) and (2, 49)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        kinematics(torch.zeros(2, 49), torch.zeros(2, 49), torch.zeros(2, 2))


def test_the_dream_keeps_the_robot_where_its_velocities_put_it():
    """M's draw moves the robot 0.8 m ahead a step (the state reward then loses it after 4
    steps, as in the state-reward test); its velocities are 0, so the rebuilt robot stays at
    the best point: 1.0 a step for 10 steps."""
    m = _m_moving_the_robot(0.8)
    start = latent_with_robot_at((1.5, 0.0))
    start[:, SCAN : SCAN + 18] = 0.0
    shape = ControllerShape(SCAN + 47, 4)
    params = torch.zeros(1, shape.size)
    reward_model = LatentReward(CONFIG, SCAN)
    kinematics = LatentKinematics(CONFIG, SCAN)
    env = DreamEnv(m, start, 1, 1e-8, reward_model=reward_model, kinematics=kinematics)
    assert population_returns(env, shape, params, 1, 10).item() == pytest.approx(10.0, abs=1e-4)
    returns = cmaes.dream_fitness(
        m, start, shape, np.zeros((2, shape.size)), 3, 10, 1e-8, 0.5, seed=0,
        reward_model=reward_model, kinematics=kinematics,
    )  # fmt: skip
    np.testing.assert_allclose(returns, 10.0, atol=1e-4)
    plain = DreamEnv(m, start, 1, 1e-8, reward_model=reward_model)
    assert population_returns(plain, shape, params, 1, 10).item() < 1.0


def test_predict_rebuilds_each_step():
    m = _m_moving_the_robot(0.8)
    start = latent_with_robot_at((1.5, 0.0), (0.5, -1.0))
    start[:, SCAN : SCAN + 18] = 0.0
    actions = torch.tensor([[0.5, -0.5], [1.5, 0.2], [0.0, 0.0]]).expand(2, 3, 2)
    kinematics = LatentKinematics(CONFIG, SCAN)
    out = predict(m, start, actions, kinematics=kinematics)["latents"]
    raw = predict(m, start, actions)["latents"]
    assert out.shape == raw.shape == (2, 3, SCAN + 47)
    # nobody moves (no velocity): after 3 steps the robot's last 4 samples are its position,
    # the one before them the start's zeros
    history = out[:, -1, SCAN : SCAN + 20].unflatten(-1, (K, 2))
    torch.testing.assert_close(
        history[:, 6:], start[:, None, SCAN + 18 : SCAN + 20].expand(2, 4, 2)
    )
    assert (history[:, :6] == 0).all()
    assert torch.equal(out[:, :, SCAN + ACTION :], actions.clamp(-1, 1))
    assert (raw[:, -1, SCAN + 18] - start[:, SCAN + 18] > 0.3).all()  # M's own: 3 x 0.8 m


def test_a_kinematics_for_other_latents_is_refused():
    m = _m_moving_the_robot(1.0)
    message = "kinematics reads 51-value latents, M models 50"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        DreamEnv(m, torch.zeros(1, 50), 1, kinematics=LatentKinematics(CONFIG, SCAN + 1))


def _robot_latent(x: float, y: float, heading: float, v: float) -> torch.Tensor:
    """A relative state with the robot at (x, y) m in the person's frame, heading (rad) and
    speed (m/s); the person at rest; every history sample at the newest pose."""
    z = torch.zeros(1, 47)
    z[0, 0:20] = torch.tensor([x / SCALE, y / SCALE]).repeat(K)
    z[0, ROBOT_V] = v / 0.8
    z[0, HEADING] = heading / math.pi
    return z


def test_the_unicycle_robot_accelerates_toward_a_goal_ahead_within_its_limit():
    """At rest 1.5 m ahead of a still person, goal 1 m further on: full speed wanted, 1.5
    m/s^2 x 0.1 s = 0.15 m/s reached, 0.015 m moved; M's drawn robot ignored."""
    config = CONFIG.replace(robot_action="goal")
    z = _robot_latent(1.5, 0.0, 0.0, 0.0)
    drawn = z.clone()
    drawn[0, ROBOT_V : ROBOT_V + 2] = torch.tensor([-0.9, 0.7])  # M's: replaced
    drawn[0, 18] = 3.0  # M's newest position: replaced too
    action = torch.tensor([[2.5 / 5.0, 0.0]])  # goal x 2.5 m (goal_range 5 m)
    out = UnicycleRobot(config, 0)(z, drawn, action)
    assert out[0, ROBOT_V].item() == pytest.approx(0.15 / 0.8, abs=1e-6)
    assert out[0, ROBOT_V + 1].item() == pytest.approx(0.0, abs=1e-9)
    assert out[0, 18].item() * SCALE == pytest.approx(1.515, abs=1e-6)
    assert out[0, 19].item() == pytest.approx(0.0, abs=1e-9)


def test_the_unicycle_robot_brakes_and_turns_toward_a_goal_behind():
    """Moving at 0.5 m/s away from a goal behind it, slightly to its left: no forward speed
    wanted (|bearing| > 90 deg), 0.15 m/s shed; the turn rate rises by its 4 rad/s^2 x 0.1 s
    limit, toward the left."""
    config = CONFIG.replace(robot_action="goal")
    z = _robot_latent(1.5, 0.0, 0.0, 0.5)
    action = torch.tensor([[-1.5 / 5.0, 0.2 / 5.0]])
    out = UnicycleRobot(config, 0)(z, z.clone(), action)
    assert out[0, ROBOT_V].item() == pytest.approx(0.35 / 0.8, abs=1e-6)
    assert out[0, ROBOT_V + 1].item() == pytest.approx(0.4 / 1.8, abs=1e-6)


def test_the_dream_kinematics_by_name():
    goal = CONFIG.replace(robot_action="goal")
    assert dream_kinematics("off", goal, SCAN) is None
    assert isinstance(dream_kinematics("unicycle", goal, SCAN), UnicycleRobot)
    learned = dream_kinematics("learned", goal, SCAN)
    assert isinstance(learned, UnicycleRobot) and type(learned.model).__name__ == (
        "LearnedRobotModel"
    )
    for name in ("velocities", "drawn"):
        built = dream_kinematics(name, goal, SCAN)
        assert isinstance(built, LatentKinematics) and built.newest == name
    message = (
        "dream kinematics must be one of ('off', 'velocities', 'drawn', 'unicycle', 'learned'), "
        "got 'x'"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        dream_kinematics("x", goal, SCAN)
    message = "the unicycle robot drives to goals: robot_action must be 'goal', got 'velocity'"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        UnicycleRobot(CONFIG, SCAN)


def test_the_config_refuses_unknown_or_unfit_dream_kinematics():
    with pytest.raises(ConfigError, match="^dream_kinematics must be one of"):
        WorldModelConfig(dream_kinematics="yes")
    for name in ("unicycle", "learned"):
        message = f"dream_kinematics '{name}' drives to goals: it needs mode 'goal'"
        with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
            WorldModelConfig(mode="velocity", dream_kinematics=name)


def test_the_trainer_dreams_with_the_configured_kinematics(tmp_path, monkeypatch):
    from fa_marl.algos.world_model.train import train

    seen = []
    real = cmaes.dream_fitness

    def recording(*args, **kwargs):
        seen.append(kwargs["kinematics"])
        return real(*args, **kwargs)

    monkeypatch.setattr(cmaes, "dream_fitness", recording)
    cfg = tiny_config(rounds=1, generations=1, dream_kinematics="unicycle")
    train(cfg, tmp_path / "run", progress=False, log=lambda _: None)
    assert seen and all(isinstance(k, UnicycleRobot) for k in seen)


def test_the_kinematics_option_reaches_the_config(monkeypatch, tmp_path):
    assert command_line_config(monkeypatch, tmp_path, "--dream-kinematics", "drawn") == (
        0,
        WorldModelConfig(dream_kinematics="drawn"),
    )


def test_the_robot_model_scripts_features_of_a_hand_placed_robot():
    from experiments.world_model.robot_models import robot_features

    # the robot 1 m left of the person, facing the person's heading + 90 deg (left), at
    # half speed; the goal 2 m ahead of the person (action 0.4 of 5 m)
    state = torch.zeros(1, 47)
    state[0, 18], state[0, 19] = 0.0, 1.0 / SCALE
    state[0, HEADING] = 0.5  # 90 deg / 180
    state[0, ROBOT_V : ROBOT_V + 4] = torch.tensor([0.5, 0.1, 0.8, -0.2])
    features = robot_features(
        state, torch.tensor([[0.4, 0.0]]), CONFIG.replace(robot_action="goal")
    )[0]
    # in the robot's frame (x along its heading, the person's +y): the goal (2, 0) - (0, 1)
    # = (2, -1) in the person's frame is (-1, -2): 1 m behind and 2 m to its right
    expected = [-1.0, -2.0, math.sqrt(5.0), -1 / math.sqrt(5.0), -2 / math.sqrt(5.0)]
    expected += [0.5, 0.1, 0.8, -0.2, 0.0, 1.0 / SCALE, 0.0, 1.0]
    torch.testing.assert_close(features, torch.tensor(expected), atol=1e-6, rtol=0)


def test_any_batch_shape_gives_the_same_rebuild():
    g = torch.Generator().manual_seed(3)
    z = torch.rand(6, SCAN + 47, generator=g) * 0.4 - 0.2
    drawn = torch.rand(6, SCAN + 47, generator=g) * 0.4 - 0.2
    action = torch.rand(6, 2, generator=g) * 2 - 1
    for newest in ("velocities", "drawn"):
        kinematics = LatentKinematics(CONFIG, SCAN, newest=newest)
        flat = kinematics(z, drawn, action)
        shaped = kinematics(z.view(2, 3, -1), drawn.view(2, 3, -1), action.view(2, 3, 2))
        torch.testing.assert_close(shaped, flat.view(2, 3, -1))


def test_positions_past_6_m_stay_clipped_as_the_env_clips_them():
    """Every history sample at x = -6 m (clipped to -1) while the person walks on: carried
    into its new frame they fall further behind, and stay at -1."""
    z = torch.zeros(1, 47)
    z[0, 0:40:2] = -1.0
    z[0, 38] = 0.0  # the person's newest is the origin
    drawn = z.clone()
    drawn[0, PERSON_V] = 1.0  # 0.06 m a step along its heading
    out = LatentKinematics(CONFIG, 0)(z, drawn, torch.zeros(1, 2))
    assert out[0, 0:20:2].tolist() == [-1.0] * 10  # the robot stays put: 6.06 m behind
    assert out[0, 20:36:2].tolist() == [-1.0] * 8
    assert out[0, 36].item() == pytest.approx(-0.06 / SCALE)  # the person's last step


@pytest.mark.parametrize(
    "person, robot, action",
    [
        # turning toward a goal far ahead-right: the accelerations at their limits
        ((2.0, -1.0, 0.7, 0.5, 0.6), (3.1, 0.2, 1.2, 0.6, -0.4), (0.36, -0.12)),
        # 0.1 m behind a goal 1.5 m ahead, moving with the person: inside the limits
        ((2.0, -1.0, 0.7, 0.5, 0.6), "behind the goal", (0.3, 0.0)),
        # an action past -1 (the env clips it) and a drawn turn rate past -1 (likewise)
        ((0.5, 0.5, -2.0, 0.4, -1.4), (-1.0, 1.0, 0.3, 0.2, 0.3), (-1.4, 0.3)),
    ],
)
@pytest.mark.parametrize("model_name", ["unicycle", "learned"])
def test_the_unicycle_robot_is_the_stack_model_stepped_in_the_world_frame(
    person, robot, action, model_name
):
    """The stack's model (RobotModel's unicycle, or the learned robot_mlp_v1.pt) stepped in
    world coordinates (the goal the person's offset, moved with the person's chord step),
    then expressed in the person's new frame, is what UnicycleRobot computes in the
    person's old frame."""
    from fa_marl.algos.mcts.models import RobotModel
    from fa_marl.algos.mcts.robot_mlp import load_robot_mlp

    config = CONFIG.replace(robot_action="goal")
    model = RobotModel(config) if model_name == "unicycle" else load_robot_mlp(config)
    px, py, ph, pv, pw_drawn = person
    pw = max(-1.0, min(1.0, pw_drawn))  # the person's turn rate field, clipped
    offset = np.clip(np.array(action), -1, 1) * 5.0  # the goal in the person's frame, m

    def world(x, y, h, point):
        c, s = math.cos(h), math.sin(h)
        return np.array([x + c * point[0] - s * point[1], y + s * point[0] + c * point[1]])

    if robot == "behind the goal":
        gx, gy = world(px, py, ph, offset - np.array([0.1, 0.0]))
        robot = (gx, gy, ph + 0.1, 0.55, 0.5)
    rx, ry, rh, rv, rw = robot
    turn = pw * DT
    npx = px + pv * DT * math.cos(ph + turn / 2)
    npy = py + pv * DT * math.sin(ph + turn / 2)
    nph = ph + turn
    state = np.array([[rx, ry, rh, rv, rw]])
    goal, goal_next = world(px, py, ph, offset), world(npx, npy, nph, offset)
    model.step(state, goal[None], goal_next[None])
    if robot[3] == 0.55 and model_name == "unicycle":  # meant to stay inside the limits
        assert abs(state[0, 3] - rv) < 0.149 and abs(state[0, 4] - rw) < 0.399
    c, s = math.cos(nph), math.sin(nph)
    dx, dy = state[0, 0] - npx, state[0, 1] - npy
    expected_xy = (c * dx + s * dy, -s * dx + c * dy)
    # the same in the old person frame through the latents
    c0, s0 = math.cos(ph), math.sin(ph)
    z = torch.zeros(1, 47)
    z[0, 18] = (c0 * (rx - px) + s0 * (ry - py)) / SCALE
    z[0, 19] = (-s0 * (rx - px) + c0 * (ry - py)) / SCALE
    z[0, ROBOT_V : ROBOT_V + 2] = torch.tensor([rv / 0.8, rw / 1.8])
    z[0, HEADING] = ((rh - ph + math.pi) % (2 * math.pi) - math.pi) / math.pi
    drawn = z.clone()
    drawn[0, PERSON_V : PERSON_V + 2] = torch.tensor([pv / 0.6, pw_drawn / 1.0])
    kinematics = dream_kinematics(model_name, config, 0)
    out = kinematics(z, drawn, torch.tensor([action], dtype=torch.float32))
    # positions to 5e-5 m: RobotModel moves along the arc's chord, the rebuild v dt
    assert out[0, 18].item() * SCALE == pytest.approx(expected_xy[0], abs=5e-5)
    assert out[0, 19].item() * SCALE == pytest.approx(expected_xy[1], abs=5e-5)
    assert out[0, ROBOT_V].item() == pytest.approx(state[0, 3] / 0.8, abs=1e-6)
    assert out[0, ROBOT_V + 1].item() == pytest.approx(state[0, 4] / 1.8, abs=1e-6)
    relative = (state[0, 2] - nph + math.pi) % (2 * math.pi) - math.pi
    assert out[0, HEADING].item() * math.pi == pytest.approx(relative, abs=1e-5)


def test_the_constant_person_keeps_its_start_velocities_and_moves_the_frame_by_them():
    """With person='constant' M's drawn person velocities are replaced by z_t's: a person
    walking straight at 0.6 m/s stays at (1, 0) whatever M draws, so the robot (at rest
    1.5 m ahead, its goal where it stands, riding with the person) is 1.5 - 0.06 m ahead in
    the new frame, plus the 0.015 m it moves at its acceleration limit (1.5 m/s^2 x 0.1 s
    = 0.15 m/s) after the goal; with 'drawn' the person's velocities are M's."""
    config = CONFIG.replace(robot_action="goal")
    z = _robot_latent(1.5, 0.0, 0.0, 0.0)
    z[0, PERSON_V] = 1.0  # 0.6 m/s, no turn
    drawn = z.clone()
    drawn[0, PERSON_V : PERSON_V + 2] = torch.tensor([0.0, 0.8])  # M's: a still, turning person
    action = torch.tensor([[1.5 / 5.0, 0.0]])  # the goal where the robot is
    constant = dream_kinematics("unicycle", config, 0, person="constant")(z, drawn, action)
    assert constant[0, PERSON_V].item() == pytest.approx(1.0)
    assert constant[0, PERSON_V + 1].item() == pytest.approx(0.0)
    assert constant[0, 18].item() * SCALE == pytest.approx(1.5 - 0.06 + 0.015, abs=1e-6)
    assert constant[0, 19].item() == pytest.approx(0.0, abs=1e-9)
    own = dream_kinematics("unicycle", config, 0)(z, drawn, action)
    assert own[0, PERSON_V].item() == pytest.approx(0.0)
    assert own[0, PERSON_V + 1].item() == pytest.approx(0.8)
    assert drawn[0, PERSON_V].item() == 0.0  # M's draw itself is not changed
    message = (
        "the dream's person 'constant' needs dream kinematics 'unicycle' or 'learned', got 'drawn'"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        dream_kinematics("drawn", config, 0, person="constant")
    message = "the dream's person must be one of ('drawn', 'constant'), got 'x'"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        UnicycleRobot(config, 0, person="x")


def test_the_dream_robot_refuses_a_model_that_reads_obstacle_sectors():
    """The dream has no obstacle points to give a model fitted with sectors."""
    sectored = type("Sectored", (), {"n_sectors": 8})()
    message = (
        "the dream has no obstacle points: its robot model must not read obstacle sectors, "
        "this one reads 8"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        UnicycleRobot(CONFIG.replace(robot_action="goal"), 0, sectored)


def test_the_unicycle_robot_refuses_latents_that_are_not_one_batch_of_rows():
    unicycle = UnicycleRobot(CONFIG.replace(robot_action="goal"), 0)
    message = "latents must be [B, 47], got (1, 2, 47)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        unicycle(torch.zeros(1, 2, 47), torch.zeros(1, 2, 47), torch.zeros(1, 2, 2))
