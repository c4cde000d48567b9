"""Where dreams start (``WorldModelConfig.dream_start_every``) and the new dream options on
the command line; the real/real ceiling of the ranking script."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.data import Episodes
from fa_marl.algos.world_model.train import start_latents
from fa_marl.algos.world_model.vae import VAE
from fa_marl.config import ConfigError
from tests.test_world_model import tiny_config
from tests.test_world_model_scaled_m import command_line_config


class _Identity(VAE):
    """A V whose latent of a scan is the scan's first value (mean = x[:, :1])."""

    def __init__(self) -> None:
        super().__init__(2, 1, 4)

    def encode(self, x):
        return x[:, :1], torch.zeros_like(x[:, :1])


def _episodes(lengths) -> Episodes:
    """Episodes whose observation t of episode e is (100 e + t, then zeros): the
    observation's first value says where it came from. The scan is the last two values."""
    obs = [
        np.stack([[100.0 * e + t, 0.0, 0.0] for t in range(n)]).astype(np.float32)
        for e, n in enumerate(lengths)
    ]
    n_eps = len(lengths)
    return Episodes(
        obs,
        [np.zeros((len(o) - 1, 2), np.float32) for o in obs],
        [np.zeros(len(o) - 1, np.float32) for o in obs],
        [False] * n_eps,
        ["random"] * n_eps,
        list(range(n_eps)),
    )


def _origins(z: torch.Tensor) -> list[int]:
    """The (episode, step) codes of the observations a batch of latents came from: z is
    [V's latent, the relative state]; the state's first value is the code."""
    return [int(round(v)) for v in z[:, 1].tolist()]


@pytest.mark.parametrize(
    "every, expected",
    [
        (0, [0, 100, 200]),
        (1, [0, 1, 2, 3, 4, 100, 101, 200, 201, 202, 203, 204, 205, 206]),
        (3, [0, 3, 100, 200, 203, 206]),
        (20, [0, 100, 200]),
    ],
)
def test_dreams_start_from_the_first_or_every_nth_observation(every, expected):
    vae = _Identity()
    lidar = slice(1, 3)  # the relative state first (1 value), the scan after it
    z = start_latents(vae, _episodes([5, 2, 7]), lidar, every)
    assert z.shape == (len(expected), 2)
    assert _origins(z) == expected
    # V's part is its mean of each scan (all zeros here), not a sample
    assert torch.equal(z[:, 0], torch.zeros(len(expected)))


def test_a_negative_start_spacing_is_refused():
    message = "dream_start_every must be >= 0, got -1"
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        WorldModelConfig(dream_start_every=-1)


def test_the_trainer_dreams_from_the_configured_starts(tmp_path, monkeypatch):
    from fa_marl.algos.world_model import cmaes
    from fa_marl.algos.world_model.train import train

    counts = []
    real = cmaes.dream_fitness

    def recording(m, starts, *args, **kwargs):
        counts.append(len(starts))
        return real(m, starts, *args, **kwargs)

    monkeypatch.setattr(cmaes, "dream_fitness", recording)
    lengths = {}
    for every in (0, 7):
        cfg = tiny_config(rounds=1, generations=1, dream_start_every=every)
        out = tmp_path / str(every)
        train(cfg, out, progress=False, log=lambda _: None)
        eps = Episodes.load(out / "data" / "round_00.npz")
        lengths[every] = [len(o) for o in eps.observations]
    assert counts[0] == len(lengths[0])  # one start per episode
    assert counts[1] == sum(-(-n // 7) for n in lengths[7])  # ceil(n / 7) per episode


def test_the_dream_options_reach_the_config(monkeypatch, tmp_path):
    options = ["--dream-steps", "50", "--dream-start-every", "20"]
    options += ["--correlation-episodes", "12"]
    assert command_line_config(monkeypatch, tmp_path, *options) == (
        0,
        WorldModelConfig(dream_steps=50, dream_start_every=20, correlation_episodes=12),
    )


def test_the_real_returns_ceiling():
    from fa_marl.algos.world_model.cmaes import real_ceiling, split_half_spearman

    # every scenario ranks the candidates the same way: halves agree perfectly
    ordered = np.arange(6.0)[:, None] + np.zeros((6, 8))
    assert split_half_spearman(ordered) == (1.0, 1.0)
    # noise alone: the halves agree by chance only (on average over many draws of it)
    halves = [
        split_half_spearman(np.random.default_rng(seed).normal(size=(16, 12)), draws=50)
        for seed in range(20)
    ]
    assert abs(np.mean([h for h, _ in halves])) < 0.2
    for half, whole in halves:
        assert whole == pytest.approx(2 * half / (1 + half))
    # a real difference between the candidates, under the same noise: the halves agree more
    signal = np.arange(16.0)[:, None] / 4 + np.random.default_rng(0).normal(size=(16, 12))
    assert split_half_spearman(signal, draws=50)[0] > 0.6
    # the trainer's ceiling: 1 for scenarios that agree, 0 where halves disagree, none from one
    assert real_ceiling(ordered) == 1.0
    opposed = np.stack([np.arange(6.0), -np.arange(6.0)], axis=1)  # two scenarios, reversed
    assert split_half_spearman(opposed) == (-1.0, -1.0) and real_ceiling(opposed) == 0.0
    assert np.isnan(real_ceiling(ordered[:, :1]))


def test_the_ranking_summary_of_a_hand_built_file(tmp_path):
    import json

    from experiments.world_model.ranking_summary import summary

    real = (np.arange(4.0)[:, None] + np.zeros((4, 6))).tolist()  # halves agree: ceiling 1
    settings = [{"spearman": r} for r in (0.6, -0.2, 0.1, 0.7)]
    path = tmp_path / "ranking.json"
    data = {"run": "runs/x", "temperature": 0.5, "real_returns": real, "settings": settings}
    path.write_text(json.dumps(data))
    s = summary(path)
    assert s["mean"] == pytest.approx(0.3)
    assert (s["positive"], s["at_least_0.6"], s["settings"]) == (3, 2, 4)
    assert s["real_ceiling"] == 1.0 and s["rollouts"] is None and s["temperature"] == 0.5
    assert s["kinematics"] == "off"  # a file from before --kinematics
    path.write_text(json.dumps({**data, "kinematics": "unicycle"}))
    assert summary(path)["kinematics"] == "unicycle"
    path.write_text(json.dumps({**data, "kinematics": "learned", "person": "constant"}))
    assert summary(path)["kinematics"] == "learned + constant person"


def test_the_speed_probes_count_of_data_moments_on_a_hand_built_episode():
    from experiments.world_model.speed_probe import data_speed_changes
    from fa_marl.envs.observation import robot_layout

    cfg = WorldModelConfig()
    config = cfg.env_config()
    slices = robot_layout(config).slices
    speed, x = slices["robot_velocity"].start, slices["robot_history"].stop - 2
    obs = np.zeros((6, robot_layout(config).size), np.float32)
    obs[:, speed] = [0.9, 0.9, 0.75, 0.9, 0.9, 0.5]  # changes 0, -0.15, +0.15, 0, -0.4
    obs[:, x] = 1.0 / config.position_scale  # the robot 1 m ahead of the person
    behind, ahead = [-0.4, 0.0], [0.3, 0.0]
    # a goal behind begins at steps 1 (at speed 0.9: counted) and 3 (at 0.9: counted), not 4
    actions = np.asarray([ahead, behind, ahead, behind, behind], np.float32)
    eps = Episodes([obs], [actions], [np.zeros(5, np.float32)], [False], ["random"], [0])
    d = data_speed_changes(cfg, eps)
    assert d["steps"] == 5 and d["zero_share"] == pytest.approx(0.4)
    assert d["common"][0] == (0.0, 2)
    assert d["switch_moments"] == 2
    obs[:, x] = -1.0 / config.position_scale  # 1 m behind the person: none counted
    assert data_speed_changes(cfg, eps)["switch_moments"] == 0
