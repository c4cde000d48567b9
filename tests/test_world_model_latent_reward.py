"""The dream's state reward (``LatentReward``): the env's reward function read off a latent.

Checked against hand-computed LBGP rewards on hand-placed robots, against the env's own
reward and ends over real episodes (the env computes them from the simulator's geometry, the
state reward from robot_0's observation), and inside ``DreamEnv``.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.dream import DreamEnv, population_returns
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.mdn_rnn import MDNRNN
from fa_marl.config import EnvConfig
from fa_marl.envs import robot_env

SCAN = 3  #: scan-latent values in front of the relative state in these tests
CONFIG = EnvConfig()
RELATIVE = 47  #: robot_0's relative state at the defaults (README's layout table)
NEWEST_X = SCAN + 18  #: robot_history is 10 (x, y) samples, oldest first, at 0:20


def latent_with_robot_at(*xy: tuple[float, float]) -> torch.Tensor:
    """Latents [N, SCAN + 47] with the robot's newest position (m, person's frame) set."""
    z = torch.zeros(len(xy), SCAN + RELATIVE)
    for i, (x, y) in enumerate(xy):
        z[i, NEWEST_X] = x / 6.0  # position_scale 6 m
        z[i, NEWEST_X + 1] = y / 6.0
        z[i, SCAN : SCAN + 18] = 9.0  # older samples: must not be read
    return z


def test_hand_placed_robots_get_lbgp_rewards():
    reward, ended = LatentReward(CONFIG, SCAN)(
        latent_with_robot_at(
            (1.5, 0.0), (0.0, 2.0), (1.8, 0.0), (0.2, 0.0), (-1.0, -1.2), (5.1, 0.0)
        )
    )
    expected = [
        # at the best point: 0.5 * 0.5 (distance) + 0.5 (bearing 0) + 0.25 (zone) = 1.0
        1.0,
        # 2 m to the left: distance term 0 (error 0.5, -0.25 * (2.0 - 2.0)), bearing 90 deg:
        # -0.25 * 90 / 180
        -0.125,
        # 1.8 m ahead: 0.5 * (0.5 - 0.3) + 0.5 + 0.25
        0.85,
        # 0.2 m: closer than 0.5 m sets -1.3 (over the collision's -1), then + 0.5 (bearing 0)
        -0.8,
        # 1.56 m behind-right: in the distance band, bearing 180 - 50.2 deg, no zone bonus
        0.5 * (0.5 - abs(math.hypot(1.0, 1.2) - 1.5))
        - 0.25 * (180.0 - math.degrees(math.atan2(1.2, 1.0))) / 180.0,
        # 5.1 m ahead: -0.25 * (5.1 - 2.0) + 0.5
        -0.275,
    ]
    np.testing.assert_allclose(reward[:, 0].numpy(), expected, atol=1e-5)
    # the person hit (0.2 m < 0.3 m) and lost (> 5 m) end the episode; the others do not
    assert ended[:, 0].tolist() == [False, False, False, True, False, True]
    assert reward.dtype == torch.float32 and reward.shape == (6, 1)


def test_the_robot_position_is_the_newest_history_sample_in_metres():
    z = latent_with_robot_at((1.5, -0.3), (-2.4, 4.8))
    z[:, NEWEST_X + 2 :] = 7.0  # the person's history and the rest: not read
    position = LatentReward(CONFIG, SCAN).robot_position(z)
    torch.testing.assert_close(position, torch.tensor([[1.5, -0.3], [-2.4, 4.8]]))


def test_ends_follow_the_env_switches():
    quiet = CONFIG.replace(terminate_on_lost=False, terminate_on_person_collision=False)
    _, ended = LatentReward(quiet, SCAN)(latent_with_robot_at((0.2, 0.0), (6.0, 0.0)))
    assert not ended.any()


def test_a_latent_of_another_size_is_refused():
    with pytest.raises(ValueError, match=re.escape("latents must have 50 values, got 49")):
        LatentReward(CONFIG, SCAN)(torch.zeros(2, 49))


def test_the_state_reward_is_the_envs_over_real_episodes():
    """Velocity actions that first follow, then back away until the person is lost: every
    step's reward and end, read off the observation, are the env's."""
    env = robot_env(CONFIG)  # velocity actions (the default)
    reward_model = LatentReward(CONFIG, SCAN)
    rng = np.random.default_rng(0)
    checked, ends = 0, 0
    for episode in range(3):
        env.reset(seed=100 + episode)
        for t in range(400):
            action = rng.uniform(-1, 1, 2) if t < 30 else np.array([-1.0, 0.0])
            obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
            z = torch.cat([torch.zeros(SCAN), torch.as_tensor(obs[:RELATIVE])])[None]
            predicted, ended = reward_model(z)
            if not info["robot_obstacle_collision"]:  # the term the state reward leaves out
                assert predicted.item() == pytest.approx(reward, abs=1e-5)
                assert bool(ended.item()) == terminated
                checked += 1
            if terminated or truncated:
                ends += int(terminated)
                break
    assert checked > 100 and ends == 3  # each episode ended by losing the person


def _m_moving_the_robot(step_m: float) -> MDNRNN:
    """An M whose mixture moves the robot's newest x by ``step_m`` per step, nothing else,
    and whose heads say reward 0.5 and no episode end."""
    m = MDNRNN(SCAN + RELATIVE, 2, 4, 1)
    with torch.no_grad():
        for p in [*m.mixture.parameters(), *m.outcome_head.parameters()]:
            p.zero_()
        bias = m.mixture.mdn.bias.view(SCAN + RELATIVE, 1, 3)
        bias[NEWEST_X, 0, 1] = step_m / 6.0  # the mean change
        bias[..., 2] = -7.0  # log stds: clamped to the floor
        last = m.outcome_head.net[-1].bias
        last[0] = math.atanh(0.5)
        last[1] = -20.0
    return m.eval()


def test_the_dream_scores_and_ends_rollouts_with_the_state_reward():
    """From the best point, the robot moves 0.8 m further ahead per step: 2.3, 3.1, 3.9, 4.7,
    5.5 m. Rewards -0.25 * (d - 2) + 0.5 (bearing 0, no zone) = 0.425, 0.225, 0.025, -0.175,
    -0.375, and the rollout ends at 5.5 m (lost); M's reward head (0.5 a step) is not read."""
    m = _m_moving_the_robot(0.8)
    start = latent_with_robot_at((1.5, 0.0))
    start[:, SCAN : SCAN + 18] = 0.0
    shape = ControllerShape(SCAN + RELATIVE, 4)
    params = torch.zeros(1, shape.size)
    # a temperature near 0: the mixture's draws are its means (its std floor is 4 cm a step)
    env = DreamEnv(m, start, 1, temperature=1e-8, reward_model=LatentReward(CONFIG, SCAN))
    returns = population_returns(env, shape, params, rollouts=1, steps=10)
    assert returns.item() == pytest.approx(0.425 + 0.225 + 0.025 - 0.175 - 0.375, abs=1e-2)
    head = DreamEnv(m, start, 1, temperature=1e-8)
    assert population_returns(head, shape, params, 1, 10).item() == pytest.approx(5.0, abs=1e-3)


def test_dream_fitness_passes_the_state_reward_on():
    m = _m_moving_the_robot(0.8)
    start = latent_with_robot_at((1.5, 0.0))
    shape = ControllerShape(SCAN + RELATIVE, 4)
    returns = cmaes.dream_fitness(
        m,
        start,
        shape,
        np.zeros((2, shape.size)),
        3,
        10,
        1e-8,  # the temperature: the mixture's means
        0.5,
        seed=0,
        reward_model=LatentReward(CONFIG, SCAN),
    )
    np.testing.assert_allclose(returns, 0.125, atol=1e-2)  # as the dream test above


def test_a_reward_model_for_other_latents_is_refused():
    m = _m_moving_the_robot(1.0)
    with pytest.raises(ValueError, match="reward_model reads 51-value latents, M models 50"):
        DreamEnv(m, torch.zeros(1, 50), 1, reward_model=LatentReward(CONFIG, SCAN + 1))
