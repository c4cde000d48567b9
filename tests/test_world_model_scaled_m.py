"""M's two options for small changes and nonlinear action effects: changes modelled in units
of each dimension's spread (``delta_scale``), and a hidden layer in the mixture head.

The scaled likelihood is checked against ``torch.distributions`` on the unscaled Gaussian it
stands for, the scale against a hand-computed std, and both options through a payload.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from torch.distributions import Normal

from fa_marl.algos.world_model.agent import parts_from_payload, to_payload
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.mdn_rnn import MDNRNN, pad_episodes, train_mdn_rnn
from fa_marl.algos.world_model.vae import VAE
from fa_marl.config import ConfigError


def _single_gaussian_m(mean: list[float], log_std: list[float]) -> MDNRNN:
    """An M (2 dims, 1 component) whose head outputs fixed means and log stds."""
    m = MDNRNN(2, 2, 4, 1)
    with torch.no_grad():
        m.mixture.mdn.weight.zero_()
        bias = m.mixture.mdn.bias.view(2, 1, 3)
        bias[:, 0, 1] = torch.tensor(mean)
        bias[:, 0, 2] = torch.tensor(log_std)
    return m.eval()


def _one_step(m: MDNRNN):
    h, c = m.initial_state(1)
    return m.step(torch.zeros(1, 2), torch.zeros(1, 2), h, c)


def test_a_scaled_change_is_a_gaussian_in_latent_units():
    m = _single_gaussian_m([0.5, -2.0], [-1.0, 0.3])
    m.delta_scale.copy_(torch.tensor([0.01, 3.0]))
    out = _one_step(m)
    # in latent units: N(0.005, 0.01 e^-1) and N(-6, 3 e^0.3)
    torch.testing.assert_close(m.expected_delta(out), torch.tensor([[0.005, -6.0]]))
    delta = torch.tensor([[0.004, -5.0]])
    expected = Normal(0.005, 0.01 * math.exp(-1.0)).log_prob(torch.tensor(0.004)) + Normal(
        -6.0, 3.0 * math.exp(0.3)
    ).log_prob(torch.tensor(-5.0))
    assert m.delta_log_prob(out, delta).item() == pytest.approx(expected.item(), abs=1e-4)
    draws = torch.cat(
        [m.sample_delta(out, 1.0, torch.Generator().manual_seed(s)) for s in range(2000)]
    )
    assert draws.mean(0).tolist() == pytest.approx([0.005, -6.0], abs=0.05 * 3.0 * math.exp(0.3))
    assert draws[:, 0].std().item() == pytest.approx(0.01 * math.exp(-1.0), rel=0.1)


def test_the_scale_is_each_dimensions_std_over_the_valid_steps():
    # episode 0 moves dim 0 by 1, 3 (pad step ignored); episode 1 by 2; dim 1 never moves
    batch = pad_episodes(
        [
            np.array([[0, 5], [1, 5], [4, 5]], np.float32),
            np.array([[0, 5], [2, 5]], np.float32),
        ],
        [np.zeros((2, 2), np.float32), np.zeros((1, 2), np.float32)],
        [np.zeros(2, np.float32), np.zeros(1, np.float32)],
        [False, False],
    )
    m = MDNRNN(2, 2, 4, 1)
    m.set_delta_scale(batch)
    # changes 1, 3, 2: sample std 1; dim 1 at the floor
    torch.testing.assert_close(m.delta_scale, torch.tensor([1.0, 1e-4]))
    m.set_delta_scale(batch, floor=0.5)
    torch.testing.assert_close(m.delta_scale, torch.tensor([1.0, 0.5]))


def test_an_m_saved_without_a_scale_loads_with_ones():
    m = MDNRNN(3, 2, 4, 2)
    state = {k: v for k, v in m.state_dict().items() if k != "delta_scale"}
    other = MDNRNN(3, 2, 4, 2)
    other.delta_scale.fill_(7.0)
    other.load_state_dict(state)
    torch.testing.assert_close(other.delta_scale, torch.ones(3))


def test_the_head_width_and_the_scale_travel_in_a_payload():
    vae = VAE(8, 2, 8)
    m = MDNRNN(2 + 47, 2, 4, 2, head_width=16)
    assert [type(x).__name__ for x in m.mixture.mdn] == ["Linear", "ReLU", "Linear"]
    assert m.mixture.mdn[0].out_features == 16
    m.delta_scale.copy_(torch.linspace(0.1, 2.0, 49))
    payload = to_payload(
        "goal", vae, m, ControllerShape(49, 4), torch.zeros(ControllerShape(49, 4).size)
    )
    _, loaded, _, _ = parts_from_payload(payload)
    assert loaded.head_width == 16
    torch.testing.assert_close(loaded.delta_scale, m.delta_scale)
    out_a, out_b = _one_step_wide(m), _one_step_wide(loaded)
    torch.testing.assert_close(m.expected_delta(out_a), loaded.expected_delta(out_b))
    # a file from before the option: a linear head
    old = {**payload, "mdn": {k: v for k, v in payload["mdn"].items() if k != "head_width"}}
    linear = MDNRNN(49, 2, 4, 2)
    old["mdn"]["state"] = linear.state_dict()
    assert parts_from_payload(old)[1].head_width == 0


def _one_step_wide(m: MDNRNN):
    h, c = m.initial_state(1)
    z = torch.linspace(-1, 1, m.latent)[None]
    return m.step(z, torch.tensor([[0.3, -0.2]]), h, c)


def test_a_wide_head_learns_a_nonlinear_action_effect_a_linear_one_cannot():
    """The change is |a_0| - 0.5: zero-mean and even in a, invisible to a linear map of
    (z, a) and to the LSTM's first step; the hidden layer fits it."""
    rng = np.random.default_rng(0)

    def world(episodes: int):
        zs, acts = [], []
        for _ in range(episodes):
            a = rng.uniform(-1, 1, (10, 2)).astype(np.float32)
            z = np.zeros((11, 1), np.float32)
            z[1:, 0] = np.cumsum(np.abs(a[:, 0]) - 0.5)
            zs.append(z)
            acts.append(a)
        return pad_episodes(zs, acts, [np.zeros(10, np.float32)] * episodes, [False] * episodes)

    train, val = world(64), world(16)
    errors = {}
    for width in (0, 32):
        torch.manual_seed(0)
        m = MDNRNN(1, 2, 8, 1, head_width=width)
        train_mdn_rnn(
            m, train, val, epochs=40, patience=40, batch_size=16, learning_rate=1e-2, seed=0
        )
        with torch.no_grad():
            out = m.sequences(val["latent"], val["action"])
            error = m.expected_delta(out) - (val["next_latent"] - val["latent"])
        errors[width] = error.pow(2).mean().item()
    truth = (val["next_latent"] - val["latent"]).pow(2).mean().item()  # copying's error
    assert errors[32] < 0.2 * truth
    assert errors[32] < 0.3 * errors[0]


def test_the_config_refuses_a_negative_head_width():
    with pytest.raises(ConfigError, match="^rnn_head_width must be >= 0, got -1$"):
        WorldModelConfig(rnn_head_width=-1)


def _episodes(n: int, steps: int, size: int, seed: int):
    from fa_marl.algos.world_model.data import Episodes

    rng = np.random.default_rng(seed)
    return Episodes(
        [rng.uniform(0, 1, (steps + 1, size)).astype(np.float32) for _ in range(n)],
        [rng.uniform(-1, 1, (steps, 2)).astype(np.float32) for _ in range(n)],
        [np.zeros(steps, np.float32) for _ in range(n)],
        [False] * n,
        ["random"] * n,
        list(range(n)),
    )


@pytest.mark.parametrize("scale", [True, False])
def test_round_0_sets_the_scale_and_later_rounds_keep_it(scale):
    from fa_marl.algos.world_model.train import fit_m
    from fa_marl.algos.world_model.vae import lidar_slice

    cfg = WorldModelConfig(
        rnn_scale_changes=scale, latent_size=2, rnn_epochs=1, rnn_hidden=4, mixtures=1
    )
    lidar = lidar_slice(cfg.env_config())
    vae = VAE(lidar.stop - lidar.start, 2, 8).eval()
    m = MDNRNN(2 + lidar.start, 2, 4, 1)
    rounds = [_episodes(5, 6, lidar.stop, 0)]
    fit_m(cfg, m, vae, rounds, lidar, 0)
    # uniform observations: the relative state's changes have std sqrt(2 / 12) = 0.41
    relative = m.delta_scale[2:]
    if scale:
        assert relative.mean().item() == pytest.approx(math.sqrt(2 / 12), rel=0.15)
    else:
        torch.testing.assert_close(m.delta_scale, torch.ones(m.latent))
    kept = m.delta_scale.clone()
    fit_m(cfg, m, vae, [*rounds, _episodes(5, 6, lidar.stop, 1)], lidar, 1)
    torch.testing.assert_close(m.delta_scale, kept)


def command_line_config(monkeypatch, tmp_path, *options: str):
    """(exit status, the WorldModelConfig ``train`` was handed, or None) of ``fa-marl train
    world-model --out TMP --no-progress OPTIONS``, with ``train`` replaced by a recorder."""
    import argparse

    import fa_marl.algos.world_model.train as train_module
    from fa_marl.algos.world_model import cli

    seen = {}

    def recording(cfg, out, **_):
        seen["cfg"] = cfg
        steps = {"data": 0, "controller": 0, "diagnostic": 0}
        return {"steps": steps, "round": 0, "phase": "data", "wall_time_s": 0.0}

    monkeypatch.setattr(train_module, "train", recording)
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    args = parser.parse_args(
        ["train", "world-model", "--out", str(tmp_path), "--no-progress", *options]
    )
    return args.func(args), seen.get("cfg")


def test_the_new_options_reach_the_config_from_the_command_line(monkeypatch, tmp_path):
    assert command_line_config(monkeypatch, tmp_path) == (0, WorldModelConfig())
    options = ["--dream-reward", "state", "--rnn-head-width", "64", "--rnn-scale-changes"]
    options += ["--random-hold-steps", "30", "--rnn-wrap-heading"]
    assert command_line_config(monkeypatch, tmp_path, *options) == (
        0,
        WorldModelConfig(
            dream_reward="state",
            rnn_head_width=64,
            rnn_scale_changes=True,
            random_hold_steps=30,
            rnn_wrap_heading=True,
        ),
    )


def test_the_config_refuses_an_unknown_dream_reward():
    message = "dream_reward must be one of ('head', 'state'), got 'env'"
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        WorldModelConfig(dream_reward="env")


def test_a_run_with_the_new_options_dreams_with_the_state_reward_and_ships_its_m(
    tmp_path, monkeypatch
):
    from fa_marl.algos.world_model import cmaes
    from fa_marl.algos.world_model.agent import load_run_parts
    from fa_marl.algos.world_model.latent_reward import LatentReward
    from fa_marl.algos.world_model.train import load_run_models, train
    from tests.test_world_model import tiny_config

    seen = []
    real = cmaes.dream_fitness

    def recording(*args, **kwargs):
        seen.append(kwargs.get("reward_model"))
        return real(*args, **kwargs)

    monkeypatch.setattr(cmaes, "dream_fitness", recording)
    for dream_reward in ("head", "state"):
        cfg = tiny_config(
            rounds=1, dream_reward=dream_reward, rnn_head_width=8, rnn_scale_changes=True
        )
        train(cfg, tmp_path / dream_reward, progress=False, log=lambda _: None)
    assert len(seen) == 2 * 2  # two generations per run
    assert seen[:2] == [None, None]
    assert all(isinstance(r, LatentReward) for r in seen[2:])
    _, m, _, _ = load_run_parts(tmp_path / "state")
    assert seen[2].latent_size == m.latent
    assert m.head_width == 8 and not torch.equal(m.delta_scale, torch.ones(m.latent))
    # the last checkpoint, as the experiment scripts read a run, holds the same M
    cfg, _, last, state = load_run_models(tmp_path / "state")
    assert cfg.dream_reward == "state" and state["mean"] is not None
    for key, value in m.state_dict().items():
        torch.testing.assert_close(last.state_dict()[key], value)


def test_a_run_without_m_yet_is_refused_by_the_scripts_loader(tmp_path):
    from fa_marl.algos.world_model.train import load_run_models, train
    from tests.test_world_model import tiny_config

    train(tiny_config(), tmp_path, progress=False, max_phases=1, log=lambda _: None)
    message = f"{tmp_path}'s last checkpoint has no V and M yet: train it further"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        load_run_models(tmp_path)


def test_sequences_equal_steps_from_the_zero_state():
    """Recurrent mode over whole sequences gives what stepping one by one from the zero
    state gives: the LSTM starts fresh at t = 0 only and carries its memory after."""
    torch.manual_seed(0)
    m = MDNRNN(3, 2, 5, 2, head_width=4).eval()
    z, a = torch.randn(2, 6, 3), torch.randn(2, 6, 2)
    with torch.no_grad():
        whole = m.sequences(z, a)
        h, c = m.initial_state(2)
        for t in range(6):
            out = m.step(z[:, t], a[:, t], h, c)
            h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
            torch.testing.assert_close(whole["hidden"][:, t], out["hidden"])
            torch.testing.assert_close(whole["mdn_mean"][:, t], out["mdn_mean"])


def test_loading_stays_strict_about_every_key_but_the_scale():
    m = MDNRNN(3, 2, 4, 2)
    state = dict(m.state_dict())
    with pytest.raises(RuntimeError, match="Unexpected key"):
        MDNRNN(3, 2, 4, 2).load_state_dict({**state, "stray": torch.zeros(1)})
    state.pop("outcome_head.net.0.bias")
    with pytest.raises(RuntimeError, match="Missing key"):
        MDNRNN(3, 2, 4, 2).load_state_dict(state)


def test_loading_copies_the_weights_it_is_given():
    source = MDNRNN(3, 2, 4, 2).state_dict()
    m = MDNRNN(3, 2, 4, 2)
    m.load_state_dict(source)
    before = m.outcome_head.net[0].bias.clone()
    source["outcome_head.net.0.bias"].add_(1.0)  # the caller's tensors stay the caller's
    torch.testing.assert_close(m.outcome_head.net[0].bias, before)


# -- the relative heading as an angle --------------------------------------------------------
def test_half_turns_wrap_into_minus_one_to_one():
    from fa_marl.algos.world_model.mdn_rnn import wrap_half_turns

    x = torch.tensor([0.5, 1.1, -1.0, 1.0, 3.0, -1.3, 0.0])
    torch.testing.assert_close(
        wrap_half_turns(x), torch.tensor([0.5, -0.9, -1.0, -1.0, -1.0, 0.7, 0.0])
    )


def test_an_angle_dimension_changes_the_short_way_round():
    m = MDNRNN(2, 2, 4, 1)
    m.angle_mask[1] = True
    z, z_next = torch.tensor([[0.95, 0.95]]), torch.tensor([[-0.95, -0.95]])
    # dim 0 is a plain value: -1.9; dim 1 an angle / pi: +0.1 through +-1 (180 degrees)
    torch.testing.assert_close(m.change(z, z_next), torch.tensor([[-1.9, 0.1]]))
    torch.testing.assert_close(
        m.advance(z, torch.tensor([[0.1, 0.1]])), torch.tensor([[1.05, -0.95]])
    )


def test_the_wrapped_change_is_what_m_is_scored_on():
    """A transition through 180 degrees: an M that predicts +0.1 on the angle is right with
    the mask (a small NLL) and far off without it."""
    from fa_marl.algos.world_model.mdn_rnn import sequence_loss

    batch = pad_episodes(
        [np.array([[0.95], [-0.95]], np.float32)],
        [np.zeros((1, 2), np.float32)],
        [np.zeros(1, np.float32)],
        [False],
    )
    nll = {}
    for masked in (False, True):
        m = MDNRNN(1, 2, 4, 1)
        with torch.no_grad():
            m.mixture.mdn.weight.zero_()
            m.mixture.mdn.bias.copy_(torch.tensor([0.0, 0.1, -3.0]))  # logit, mean, log std
        m.angle_mask[0] = masked
        nll[masked] = sequence_loss(m, batch)[1]["nll"].item()
    # N(0.1; 0.1, e^-3) against N(-1.9; 0.1, e^-3): 0.5 * (2 / e^-3)^2 more
    assert nll[True] == pytest.approx(-3.0 + 0.5 * math.log(2 * math.pi), abs=1e-4)
    assert nll[False] - nll[True] == pytest.approx(0.5 * (2.0 / math.exp(-3.0)) ** 2, rel=1e-4)


def test_the_config_marks_the_relative_heading_and_old_files_mark_nothing():
    from fa_marl.algos.world_model.train import build_parts

    vae, m, _ = build_parts(WorldModelConfig(rnn_wrap_heading=True, latent_size=4))
    # robot_0's relative heading is field 44 of its observation (README's layout table)
    assert m.angle_mask.nonzero().flatten().tolist() == [4 + 44]
    assert not build_parts(WorldModelConfig())[1].angle_mask.any()
    state = {k: v for k, v in m.state_dict().items() if k != "angle_mask"}
    m.load_state_dict(state)
    assert not m.angle_mask.any()


def test_the_dream_steps_an_angle_the_short_way_round():
    from fa_marl.algos.world_model.dream import DreamEnv, predict

    m = MDNRNN(2, 2, 4, 1)
    with torch.no_grad():
        for p in [*m.mixture.parameters(), *m.outcome_head.parameters()]:
            p.zero_()
        bias = m.mixture.mdn.bias.view(2, 1, 3)
        bias[:, 0, 1] = 0.1
        bias[:, 0, 2] = -5.0
        m.outcome_head.net[-1].bias[1] = -20.0  # no episode end
    m.angle_mask[1] = True
    start = torch.tensor([[0.95, 0.95]])
    out = predict(m.eval(), start, torch.zeros(1, 2, 2))
    torch.testing.assert_close(out["latents"][0], torch.tensor([[1.05, -0.95], [1.15, -0.85]]))
    env = DreamEnv(m, start, 1, temperature=1e-8)
    td = env.rollout(1, break_when_any_done=False)
    torch.testing.assert_close(td["next", "latent"][0], torch.tensor([[1.05, -0.95]]))


def test_the_sequence_loss_parts_by_hand_on_a_padded_batch():
    """Two episodes, 2 and 1 steps (one padded step): each part is the mean over the 3 real
    steps, computed here from the rigged heads' constants."""
    from fa_marl.algos.world_model.mdn_rnn import sequence_loss

    m = MDNRNN(1, 2, 4, 1)
    with torch.no_grad():
        m.mixture.mdn.weight.zero_()
        m.mixture.mdn.bias.copy_(torch.tensor([0.0, 0.1, -3.0]))  # logit, mean, log std
        m.outcome_head.net[-1].weight.zero_()
        m.outcome_head.net[-1].bias.copy_(torch.tensor([math.atanh(0.5), 1.0]))
    batch = pad_episodes(
        [np.array([[0.0], [0.1], [0.4]], np.float32), np.array([[1.0], [0.9]], np.float32)],
        [np.zeros((2, 2), np.float32), np.zeros((1, 2), np.float32)],
        [np.array([1.0, 0.0], np.float32), np.array([0.5], np.float32)],
        [True, False],
    )
    total, info = sequence_loss(m, batch)
    sigma = math.exp(-3.0)
    nll = [
        -3.0 + 0.5 * math.log(2 * math.pi) + 0.5 * ((d - 0.1) / sigma) ** 2
        for d in (0.1, 0.3, -0.1)
    ]
    reward = [(0.5 - r) ** 2 for r in (1.0, 0.0, 0.5)]
    # BCE of logit l against target t: softplus(l) - t * l, here l = 1; the first episode
    # ends on its 2nd step
    done = [math.log1p(math.exp(1.0)) - 1.0 * t for t in (0.0, 1.0, 0.0)]
    assert set(info) == {"nll", "reward_mse", "done_bce"}
    assert info["nll"].item() == pytest.approx(np.mean(nll), rel=1e-5)
    assert info["reward_mse"].item() == pytest.approx(np.mean(reward), rel=1e-5)
    assert info["done_bce"].item() == pytest.approx(np.mean(done), rel=1e-5)
    assert total.item() == pytest.approx(np.mean(nll) + np.mean(reward) + np.mean(done), rel=1e-5)


def test_the_open_loop_loss_of_one_step_is_that_steps_error():
    from fa_marl.algos.world_model.mdn_rnn import open_loop_loss

    m = MDNRNN(2, 2, 4, 1)
    with torch.no_grad():
        for p in m.mixture.parameters():
            p.zero_()  # no change predicted
    batch = pad_episodes(
        [np.array([[0.0, 0.0], [1.0, 3.0]], np.float32)],
        [np.zeros((1, 2), np.float32)],
        [np.zeros(1, np.float32)],
        [False],
    )
    assert open_loop_loss(m, batch).item() == pytest.approx((1.0 + 9.0) / 2)
