"""The World Model: V, M, C, the dream, CMA-ES, the episode file, the run folder, the policy.

Each contract is checked against an independent derivation: torch.distributions for the
mixture density, hand-ranked lists for Spearman, hand-built models for the dream's episode
ends, a counting env for the resets.
"""

from __future__ import annotations

import io
import json
import math
import os

import numpy as np
import pytest
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import (
    WorldModelAgent,
    WorldModelMismatchError,
    load_run_parts,
    parts_from_payload,
    to_payload,
)
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.data import EpisodeFileError, Episodes, Job, run_jobs
from fa_marl.algos.world_model.dream import DreamEnv, population_returns, predict
from fa_marl.algos.world_model.mdn_rnn import (
    MDNRNN,
    chunk_sequences,
    mixture_log_prob,
    open_loop_loss,
    open_loop_report,
    pad_episodes,
    sample_mixture,
    sequence_loss,
    train_mdn_rnn,
)
from fa_marl.algos.world_model.vae import (
    VAE,
    lidar_slice,
    pca_reconstruction_error,
    reconstruction_error,
    train_vae,
)
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import ConfigError, EnvConfig

SHORT = {"max_steps": 40}


def tiny_config(**changes) -> WorldModelConfig:
    base = dict(
        random_episodes=2,
        noisy_heuristic_episodes=2,
        controller_episodes=2,
        vae_epochs=2,
        rnn_epochs=2,
        popsize=6,
        rollouts=2,
        generations=2,
        rounds=2,
        dream_steps=20,
        correlation_candidates=3,
        correlation_episodes=1,
        eval_episodes=1,
        eval_overrides=SHORT,
        train_overrides=SHORT,
        real_rollout_workers=1,
        latent_size=4,
        rnn_hidden=8,
        vae_hidden=16,
    )
    base.update(changes)
    return WorldModelConfig(**base)


# -- the mixture density --------------------------------------------------------------------
def test_mixture_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    logits, mean, log_std = (torch.randn(7, 3, 5, generator=g) for _ in range(3))
    x = torch.randn(7, 3, generator=g)
    ours = mixture_log_prob(logits, mean, log_std, x)
    mix = torch.distributions.MixtureSameFamily(
        torch.distributions.Categorical(logits=logits),
        torch.distributions.Normal(mean, log_std.exp()),
    )
    reference = mix.log_prob(x).sum(-1)  # independent mixtures per dimension
    torch.testing.assert_close(ours, reference, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("temperature", [1.0, 2.0])
def test_sample_mixture_component_frequencies_and_spread(temperature):
    n = 200_000
    w = torch.tensor([0.1, 0.2, 0.7])
    logits = torch.log(w).expand(n, 1, 3)
    mean = torch.tensor([0.0, 10.0, 20.0]).expand(n, 1, 3)
    log_std = torch.full((n, 1, 3), math.log(0.5))
    x = sample_mixture(logits, mean, log_std, temperature, torch.Generator().manual_seed(1))
    tempered = torch.softmax(torch.log(w) / temperature, 0)
    for k, centre in enumerate((0.0, 10.0, 20.0)):
        near = (x - centre).abs() < 4.0
        assert near.float().mean().item() == pytest.approx(tempered[k].item(), abs=0.01)
        assert x[near].std().item() == pytest.approx(0.5 * math.sqrt(temperature), rel=0.03)


# -- V ------------------------------------------------------------------------------------
def _scans(n: int, seed: int) -> np.ndarray:
    """Scans of a robot between two walls at random distances: 2 degrees of freedom."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-np.pi, np.pi, 32, endpoint=False)
    left, right = rng.uniform(0.5, 3.0, (2, n, 1))
    with np.errstate(divide="ignore"):
        dist = np.where(
            np.sin(angles) > 0, left / np.abs(np.sin(angles)), right / np.abs(np.sin(angles))
        )
    return np.clip(dist / 6.0, 0.0, 1.0).astype(np.float32)


def test_vae_training_reduces_held_out_reconstruction():
    torch.manual_seed(0)
    train, val = _scans(600, 0), _scans(200, 1)
    vae = VAE(32, 4, 32)
    before = reconstruction_error(vae, val)
    rows = train_vae(
        vae, train, val, epochs=30, batch_size=64, learning_rate=3e-3, kl_weight=0.01, seed=0
    )
    after = reconstruction_error(vae, val)
    assert after < 0.2 * before
    assert rows[-1]["val_loss"] < rows[0]["val_loss"]
    # a 4-value PCA of a 2-parameter family is close to exact, and the VAE should land in
    # the same range (not orders of magnitude worse)
    assert pca_reconstruction_error(train, val, 4) < before


def test_pca_baseline_is_exact_on_a_low_rank_set():
    rng = np.random.default_rng(0)
    basis = rng.normal(size=(3, 20))
    train = rng.normal(size=(100, 3)) @ basis
    val = rng.normal(size=(30, 3)) @ basis
    assert pca_reconstruction_error(train, val, 3) < 1e-20
    assert pca_reconstruction_error(train, val, 1) > 1.0


# -- M ------------------------------------------------------------------------------------
def _linear_world(episodes: int, steps: int, seed: int):
    """z_{t+1} = z_t + 0.1 * [a, -a] (two dims), reward = z_0 after the step; the last
    step of every other episode terminates."""
    rng = np.random.default_rng(seed)
    zs, acts, rews, terms = [], [], [], []
    for e in range(episodes):
        z = [rng.uniform(-1, 1, 2)]
        a = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
        for t in range(steps):
            z.append(z[-1] + 0.1 * np.array([a[t, 0], -a[t, 1]]))
        z = np.array(z, dtype=np.float32)
        zs.append(z)
        acts.append(a)
        rews.append(z[1:, 0].astype(np.float32))
        terms.append(e % 2 == 0)
    return pad_episodes(zs, acts, rews, terms)


def _fit(m, train, val, epochs, batch_size, learning_rate, patience=None, **options):
    """``train_mdn_rnn`` with seed 0 and, unless given, patience = epochs (no early stop)."""
    return train_mdn_rnn(
        m,
        train,
        val,
        epochs=epochs,
        patience=epochs if patience is None else patience,
        batch_size=batch_size,
        learning_rate=learning_rate,
        seed=0,
        **options,
    )


def test_mdn_rnn_learns_a_linear_world_better_than_copying():
    torch.manual_seed(0)
    train, val = _linear_world(48, 20, 0), _linear_world(12, 20, 1)
    m = MDNRNN(2, 2, 32, 3)
    with torch.no_grad():
        before, _ = sequence_loss(m, val)
    rows = _fit(m, train, val, epochs=60, batch_size=16, learning_rate=3e-3)
    with torch.no_grad():
        after, _ = sequence_loss(m, val)
    assert after.item() < before.item() - 1.0
    assert rows[-1]["train_loss"] < rows[0]["train_loss"]
    report = open_loop_report(m, val, horizons=(1, 5), every=2)
    # the world moves; copying the last latent is wrong by the moves, M should do better
    assert report["k5_mse"] < 0.5 * report["k5_copy_mse"]
    assert report["reward_rmse"] < report["reward_rmse_mean"]


def test_open_loop_loss_of_a_model_that_predicts_no_change_is_the_drift_from_the_start():
    """An M whose mixture means are all zero keeps z at the window's first latent, so the
    loss is the mean squared distance of every later real latent from that first one."""
    m = MDNRNN(2, 2, 8, 2)
    with torch.no_grad():
        for p in m.mixture.parameters():
            p.zero_()
    batch = pad_episodes(
        [
            np.array([[0, 0], [1, 0], [1, 2], [3, 1]], np.float32),
            np.array([[1, 1], [2, 1]], np.float32),
        ],
        [np.zeros((3, 2), np.float32), np.zeros((1, 2), np.float32)],
        [np.zeros(3, np.float32), np.zeros(1, np.float32)],
        [False, False],
    )
    # episode 0: (1 + 0) / 2, (1 + 4) / 2, (9 + 1) / 2; episode 1: (1 + 0) / 2; 4 valid steps
    expected = (0.5 + 2.5 + 5.0 + 0.5) / 4
    assert open_loop_loss(m, batch).item() == pytest.approx(expected)


def test_the_open_loop_term_is_trained_and_reported():
    torch.manual_seed(0)
    train, val = _linear_world(16, 20, 0), _linear_world(4, 20, 1)
    m = MDNRNN(2, 2, 16, 2)
    rows = _fit(
        m, train, val, epochs=15, batch_size=8, learning_rate=3e-3, open_loop_weight=1.0,
        open_loop_steps=5,
    )  # fmt: skip
    assert rows[-1]["val_open_loop_mse"] < 0.5 * rows[0]["val_open_loop_mse"]
    assert rows[-1]["train_open_loop_mse"] < rows[0]["train_open_loop_mse"]
    assert "open_loop_mse" not in str(
        _fit(MDNRNN(2, 2, 8, 2), train, val, epochs=1, batch_size=8, learning_rate=1e-3)
    )


def test_every_open_loop_window_is_trained_on_once_per_epoch(monkeypatch):
    """More windows than updates and fewer: each training window lands in exactly one
    update of the epoch, and an update left without one adds no open-loop term."""
    import fa_marl.algos.world_model.mdn_rnn as mdn_rnn

    train, val = _linear_world(12, 20, 0), _linear_world(2, 20, 1)
    real = mdn_rnn.open_loop_loss
    # (chunk steps, open-loop steps, updates): 24 windows over 12 updates; 12 over 48
    for chunk, steps, updates in ((None, 10, 12), (5, 20, 48)):
        seen = []

        def recording(m, batch, seen=seen):
            seen.append(batch["latent"][:, 0].clone())
            return real(m, batch)

        monkeypatch.setattr(mdn_rnn, "open_loop_loss", recording)
        _fit(
            MDNRNN(2, 2, 8, 2), train, val, epochs=1, batch_size=1, learning_rate=1e-3,
            chunk_steps=chunk, open_loop_weight=1.0, open_loop_steps=steps,
        )  # fmt: skip
        windows = chunk_sequences(train, steps)["latent"][:, 0]
        trained = torch.cat(seen[:-1])  # the last call scores the validation windows
        assert sorted(map(tuple, trained.tolist())) == sorted(map(tuple, windows.tolist()))
        assert len(seen) - 1 == min(len(windows), updates)  # the calls that had windows


def test_mdn_rnn_early_stopping_keeps_the_best_epoch():
    torch.manual_seed(0)
    train, val = _linear_world(8, 10, 0), _linear_world(4, 10, 1)
    m = MDNRNN(2, 2, 8, 2)
    rows = _fit(m, train, val, epochs=200, patience=3, batch_size=4, learning_rate=5e-2)
    best = min(r["val_loss"] for r in rows)
    with torch.no_grad():
        kept, _ = sequence_loss(m, val)
    assert kept.item() == pytest.approx(best, rel=1e-5)
    best_epoch = min(range(len(rows)), key=lambda i: rows[i]["val_loss"])
    assert len(rows) <= best_epoch + 1 + 3  # stopped within `patience` epochs of the best


def test_padding_masks_steps_after_an_episode_end():
    batch = pad_episodes(
        [np.zeros((4, 2), np.float32), np.ones((2, 2), np.float32)],
        [np.zeros((3, 2), np.float32), np.zeros((1, 2), np.float32)],
        [np.ones(3, np.float32), np.ones(1, np.float32)],
        [True, False],
    )
    assert batch["mask"].tolist() == [[1, 1, 1], [1, 0, 0]]
    assert batch["terminal"].tolist() == [[0, 0, 1], [0, 0, 0]]


def test_chunking_keeps_every_step_once_and_drops_empty_windows():
    from fa_marl.algos.world_model.mdn_rnn import chunk_sequences

    batch = pad_episodes(
        [np.arange(6, dtype=np.float32).reshape(6, 1), np.zeros((3, 1), np.float32)],
        [np.arange(5, dtype=np.float32).reshape(5, 1).repeat(2, 1), np.ones((2, 2), np.float32)],
        [np.arange(5, dtype=np.float32), np.ones(2, np.float32)],
        [True, False],
    )
    chunks = chunk_sequences(batch, 2)
    # episode 0: 5 steps -> windows [0,1], [2,3], [4,pad]; episode 1: 2 steps -> [0,1], [pad]
    # (dropped: no real step)
    assert chunks["mask"].tolist() == [[1, 1], [1, 1], [1, 0], [1, 1]]
    assert chunks["reward"][:3].flatten().tolist() == [0, 1, 2, 3, 4, 0]
    assert chunks["terminal"].tolist() == [[0, 0], [0, 0], [1, 0], [0, 0]]
    torch.testing.assert_close(chunks["next_latent"][1, :, 0], torch.tensor([3.0, 4.0]))


def test_m_learns_that_the_next_latent_is_its_action():
    """The observation's previous-action field after a step is the step's action: M must
    predict it from its action input (it once could not, and ignored its actions)."""
    rng = np.random.default_rng(0)

    def episodes(n):
        """Half held for 5 steps (random goals), half new every step (noisy heuristic)."""
        acts = []
        for e in range(n):
            hold = 5 if e % 2 else 1
            acts.append(np.repeat(rng.uniform(-1, 1, (50 // hold, 1, 2)), hold, 1).reshape(50, 2))
        zs = [np.concatenate([np.zeros((1, 2)), a]).astype(np.float32) for a in acts]
        rewards = [np.zeros(50, np.float32)] * n
        return pad_episodes(zs, [a.astype(np.float32) for a in acts], rewards, [False] * n)

    train, val = episodes(60), episodes(10)
    torch.manual_seed(0)
    m = MDNRNN(2, 2, 16, 3)
    _fit(m, train, val, epochs=30, batch_size=4, learning_rate=1e-3, chunk_steps=25)
    with torch.no_grad():
        out = m.sequences(val["latent"], val["action"])
        pred = val["latent"] + m.expected_delta(out)
    keep = val["mask"].bool()
    mse = ((pred - val["next_latent"]) ** 2)[keep].mean()
    copy = ((val["latent"] - val["next_latent"]) ** 2)[keep].mean()
    assert mse < 0.2 * copy


# -- C ------------------------------------------------------------------------------------
def test_linear_controller_is_tanh_of_an_affine_map():
    shape = ControllerShape(latent=3, hidden=2, actions=2)
    assert shape.size == 5 * 2 + 2
    params = torch.arange(shape.size, dtype=torch.float32) / 10
    z, h = torch.tensor([0.1, -0.2, 0.3]), torch.tensor([0.5, -0.5])
    w = params[:10].reshape(5, 2)
    b = params[10:]
    expected = torch.tanh(torch.cat([z, h]) @ w + b)
    torch.testing.assert_close(shape.act_one(params, z, h), expected)


def test_controller_with_a_hidden_layer_acts_per_candidate_by_hand():
    """Two candidates, three rollouts each, one hidden tanh layer: every candidate's action
    is its own two-layer map of each rollout's [z, h], worked out candidate by candidate."""
    shape = ControllerShape(latent=2, hidden=1, actions=2, width=3)
    assert shape.size == 3 * 3 + 3 + 3 * 2 + 2
    g = torch.Generator().manual_seed(0)
    params = torch.randn(2, shape.size, generator=g)
    z, h = torch.randn(2, 3, 2, generator=g), torch.randn(2, 3, 1, generator=g)
    out = shape.act(params, z, h)
    assert out.shape == (2, 3, 2)
    for c in range(2):
        w1, b1 = params[c, :9].reshape(3, 3), params[c, 9:12]
        w2, b2 = params[c, 12:18].reshape(3, 2), params[c, 18:]
        expected = torch.tanh(torch.tanh(torch.cat([z[c], h[c]], -1) @ w1 + b1) @ w2 + b2)
        torch.testing.assert_close(out[c], expected)
    with pytest.raises(ValueError, match=f"expects {shape.size} parameters, got 5"):
        shape.act(torch.zeros(2, 5), z, h)


def test_a_box_may_reach_the_action_limits_but_not_beyond():
    ControllerShape(3, 2, box=([-1.0, -1.0], [1.0, 1.0]))  # the whole range is a box
    for low, high in (
        ([-1.5, 0.0], [1.0, 1.0]),
        ([-1.0, 0.0], [1.5, 1.0]),
        ([0.2, 0.0], [0.2, 1.0]),  # empty
        ([-0.5], [0.5, 0.5]),  # one bound for two actions
    ):
        with pytest.raises(ValueError, match="ordered ranges"):
            ControllerShape(3, 2, box=(low, high))


def test_a_boxed_controller_spans_its_goal_box_and_starts_at_the_heuristics_goal():
    """With ``goal_box`` (-1, 4, -2.5, 2.5) m, all-zero C sends the heuristic's own action
    (its constant goal 1.5 m ahead), saturated C reaches the box's corners (m / goal_range,
    by hand), the box survives the payload, and a bad box is refused."""
    from fa_marl.algos.policies import make_policy

    cfg = WorldModelConfig(goal_box=(-1.0, 4.0, -2.5, 2.5))
    config = EnvConfig(robot_action="goal")
    assert cfg.controller_box() == ([-0.2, -0.5], [0.8, 0.5])  # (-1, -2.5) / 5, (4, 2.5) / 5
    lidar = lidar_slice(config)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(4 + lidar.start, 2, 8, 2)
    shape = ControllerShape(m.latent, 8, box=cfg.controller_box())
    agent = WorldModelAgent(config, vae, m, shape, torch.zeros(shape.size))
    heuristic = make_policy("heuristic", config)
    obs = np.random.default_rng(0).uniform(0, 1, lidar.stop).astype(np.float32)
    for _ in range(3):  # h changes from step to step; all-zero C ignores it
        np.testing.assert_allclose(agent.act(obs), heuristic.act(obs), atol=1e-6)
    z, h = torch.ones(m.latent), torch.ones(8)
    bias_up = torch.zeros(shape.size)
    bias_up[-2:] = torch.tensor([50.0, -50.0])  # tanh -> (+1, -1)
    torch.testing.assert_close(shape.act_one(bias_up, z, h), torch.tensor([0.8, -0.5]))
    torch.testing.assert_close(shape.act_one(-bias_up, z, h), torch.tensor([-0.2, 0.5]))
    payload = to_payload("goal", vae, m, shape, bias_up)
    assert parts_from_payload(payload)[2].box == shape.box
    with pytest.raises(ValueError, match="ordered ranges"):
        ControllerShape(3, 2, box=([0.5, 0.0], [0.2, 1.0]))
    with pytest.raises(ConfigError, match="mode 'goal'"):
        WorldModelConfig(mode="velocity", goal_box=(-1.0, 4.0, -2.5, 2.5))
    with pytest.raises(ConfigError, match="within"):
        WorldModelConfig(goal_box=(-1.0, 9.0, -2.5, 2.5))
    assert WorldModelConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_the_shipped_world_model_has_the_box_its_manifest_records():
    """The shipped ``world-model`` loads by name; C's box is its training config's goal box
    divided by the goal range, and its real env steps add up to the manifest's total."""
    from fa_marl.algos.policies import make_policy
    from fa_marl.algos.world_model.policy import WorldModelPolicy

    ok, why = WorldModelPolicy.available()
    if not ok:
        pytest.skip(why)
    policy = make_policy("world-model", EnvConfig(robot_action="goal"))
    manifest = policy.manifest
    ahead_min, ahead_max, left_min, left_max = manifest["train_config"]["goal_box"]
    reach = EnvConfig().goal_range
    low, high = policy.agent.shape.box
    np.testing.assert_allclose(low, [ahead_min / reach, left_min / reach])
    np.testing.assert_allclose(high, [ahead_max / reach, left_max / reach])
    steps = manifest["evaluation"]["smoke_during_training"]["real_env_steps"]
    assert steps["data"] + steps["controller"] == manifest["env_steps"]


def test_controller_reads_the_hidden_state():
    shape = ControllerShape(latent=3, hidden=4, actions=2)
    params = torch.randn(shape.size, generator=torch.Generator().manual_seed(0))
    z = torch.zeros(3)
    a0 = shape.act_one(params, z, torch.zeros(4))
    a1 = shape.act_one(params, z, torch.tensor([0.0, 0.5, 0.0, 0.0]))
    assert not torch.allclose(a0, a1)


def test_agent_action_depends_on_its_history_through_h():
    """The same observation after different histories gives different actions: the agent's
    controller reads M's hidden state (the seed study's controller never did)."""
    config = EnvConfig(robot_action="goal")
    lidar = lidar_slice(config)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(4 + lidar.start, 2, 8, 2)
    shape = ControllerShape(m.latent, 8)
    params = torch.randn(shape.size, generator=torch.Generator().manual_seed(0))
    agent = WorldModelAgent(config, vae, m, shape, params)
    obs = np.full(lidar.stop, 0.5, np.float32)
    first = agent.act(obs)
    assert agent.hidden().abs().sum() > 0
    second = agent.act(obs)
    assert not np.allclose(first, second)
    agent.reset()
    np.testing.assert_allclose(agent.act(obs), first, rtol=1e-6)


def test_mismatched_parts_are_refused_with_both_sides_named():
    config = EnvConfig(robot_action="goal")
    lidar = lidar_slice(config)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(5 + lidar.start, 2, 8, 2)  # M models a 5-value scan latent, V gives 4
    shape = ControllerShape(m.latent, 8)
    with pytest.raises(WorldModelMismatchError, match=r"V's latent \(4\).*M models"):
        WorldModelAgent(config, vae, m, shape, torch.zeros(shape.size))
    m_ok = MDNRNN(4 + lidar.start, 2, 8, 2)
    with pytest.raises(WorldModelMismatchError, match="C reads a 16-unit h, M's LSTM has 8"):
        WorldModelAgent(config, vae, m_ok, ControllerShape(m_ok.latent, 16), torch.zeros(10))
    other = EnvConfig(robot_action="goal", lidar_rays=32)
    with pytest.raises(WorldModelMismatchError, match="V reads 64 lidar rays, the env has 32"):
        WorldModelAgent(
            other,
            vae,
            m_ok,
            ControllerShape(m_ok.latent, 8),
            torch.zeros(ControllerShape(m_ok.latent, 8).size),
        )


def test_payload_round_trip_and_corrupt_payloads(tmp_path):
    config = EnvConfig(robot_action="goal")
    lidar = lidar_slice(config)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(4 + lidar.start, 2, 8, 2)
    shape = ControllerShape(m.latent, 8)
    params = torch.randn(shape.size)
    payload = to_payload("goal", vae, m, shape, params)
    vae2, m2, shape2, params2 = parts_from_payload(payload)
    obs = np.random.default_rng(0).uniform(0, 1, lidar.stop).astype(np.float32)
    a = WorldModelAgent(config, vae, m, shape, params).act(obs)
    b = WorldModelAgent(config, vae2, m2, shape2, params2).act(obs)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(CheckpointError, match="not a World Model checkpoint"):
        parts_from_payload({"format": "something else"})
    broken = dict(payload, mdn={**payload["mdn"], "hidden": 16})
    with pytest.raises(CheckpointError, match="weights do not fit"):
        parts_from_payload(broken)
    # a run folder's best.pt, as the experiment scripts read it
    with pytest.raises(CheckpointError, match="holds no checkpoints/best.pt"):
        load_run_parts(tmp_path)
    (tmp_path / "checkpoints").mkdir()
    torch.save(payload, tmp_path / "checkpoints" / "best.pt")
    c = WorldModelAgent(config, *load_run_parts(tmp_path)).act(obs)
    np.testing.assert_array_equal(a, c)
    (tmp_path / "checkpoints" / "best.pt").write_bytes(b"truncated")
    with pytest.raises(CheckpointError, match="best.pt is corrupt"):
        load_run_parts(tmp_path)


# -- the dream ----------------------------------------------------------------------------
def _rigged_m(latent: int = 3, hidden: int = 4, reward: float = 0.5, done_logit: float = -20.0):
    """An M whose heads ignore the input: constant reward and episode-end logit, and a
    mixture pinned at a change of +1 on every dimension with a tiny spread."""
    m = MDNRNN(latent, 2, hidden, 2)
    with torch.no_grad():
        for p in [*m.mixture.parameters(), *m.outcome_head.parameters()]:
            p.zero_()
        bias = m.mixture.mdn.bias.view(latent, 2, 3)
        bias[..., 1] = 1.0  # means
        bias[..., 2] = -7.0  # log stds (the clamp's floor)
        last = m.outcome_head.net[-1].bias
        last[0] = math.atanh(reward)  # the reward head ends in tanh
        last[1] = done_logit
    return m.eval()


def test_dream_env_passes_torchrl_spec_checks():
    from torchrl.envs.utils import check_env_specs

    env = DreamEnv(_rigged_m(), torch.zeros(5, 3), batch_size=4)
    check_env_specs(env)


def test_dream_follows_the_model_and_starts_from_real_latents():
    starts = torch.tensor([[1.0, 2.0, 3.0]])
    out = predict(_rigged_m(), starts, torch.zeros(1, 4, 2))
    expected = starts + torch.arange(1, 5).float()[:, None]  # +1 per step on every dim
    torch.testing.assert_close(out["latents"][0], expected, atol=1e-2, rtol=0)
    torch.testing.assert_close(out["rewards"], torch.full((1, 4), 0.5))


def test_population_returns_count_each_rollout_until_its_first_end():
    shape = ControllerShape(3, 4)
    params = torch.zeros(2, shape.size)
    env = DreamEnv(_rigged_m(reward=0.5), torch.zeros(1, 3), batch_size=4)
    returns = population_returns(env, shape, params, rollouts=2, steps=10)
    torch.testing.assert_close(returns, torch.full((2, 2), 5.0))  # 10 steps x 0.5, no end
    ending = DreamEnv(_rigged_m(reward=0.5, done_logit=20.0), torch.zeros(1, 3), batch_size=4)
    returns = population_returns(ending, shape, params, rollouts=2, steps=10)
    # every rollout ends on its first step: one reward counted, the auto-reset's not
    torch.testing.assert_close(returns, torch.full((2, 2), 0.5))


def test_dream_fitness_gives_every_candidate_the_same_starts():
    m = _rigged_m()
    shape = ControllerShape(3, 4)
    starts = torch.randn(50, 3, generator=torch.Generator().manual_seed(0))
    solutions = np.zeros((3, shape.size))
    returns = cmaes.dream_fitness(m, starts, shape, solutions, 4, 5, 1.0, 0.5, seed=3)
    # identical candidates meet identical dreams (the rigged M is nearly deterministic)
    np.testing.assert_allclose(returns[0], returns[1], atol=1e-4)
    np.testing.assert_allclose(returns[1], returns[2], atol=1e-4)


# -- CMA-ES -------------------------------------------------------------------------------
def test_spearman_on_hand_ranked_lists():
    assert cmaes.spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert cmaes.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # ranks [1,2,3,4,5] vs [2,1,4,3,5]: d^2 = 1+1+1+1+0 = 4, rho = 1 - 6*4/(5*24) = 0.8
    assert cmaes.spearman([1, 2, 3, 4, 5], [0.2, 0.1, 0.4, 0.3, 0.5]) == pytest.approx(0.8)
    # ties take their mean rank: [1, 2.5, 2.5, 4] vs [1, 2, 3, 4]
    r = np.corrcoef([1, 2.5, 2.5, 4], [1, 2, 3, 4])[0, 1]
    assert cmaes.spearman([1, 5, 5, 9], [1, 2, 3, 4]) == pytest.approx(r)
    assert cmaes.spearman([1, 2], [3, 4]) == pytest.approx(1.0)  # two candidates
    assert math.isnan(cmaes.spearman([1, 1, 1], [1, 2, 3]))  # no ranking: undefined


def test_cmaes_is_seeded_takes_its_population_and_prints_nothing(capsys):
    # (cma seeds numpy's global generator when it is made: each one asks right after)
    first = cmaes.make_es(np.zeros(4), 0.5, popsize=5, seed=7)
    xs = first.ask()
    assert len(xs) == 5  # not cma's default for 4 dimensions (8)
    assert np.array_equal(xs, cmaes.make_es(np.zeros(4), 0.5, popsize=5, seed=7).ask())
    assert not np.array_equal(xs, cmaes.make_es(np.zeros(4), 0.5, popsize=5, seed=8).ask())
    first.tell(xs, [float(np.sum(np.asarray(x) ** 2)) for x in xs])
    assert capsys.readouterr().out == ""


def test_dream_fitness_is_seeded_and_ends_at_the_threshold():
    """The rigged M's episode-end probability is about 0.73 (logit 1): a threshold of 0.5
    ends every dream on its first step, one reward counted, 0.9 none. With an untrained M,
    whose dreams scatter: the same seed gives the same returns, and the seed alone (one
    start latent for all) moves them."""
    shape = ControllerShape(3, 4)
    starts = torch.randn(50, 3, generator=torch.Generator().manual_seed(0))
    solutions = np.zeros((2, shape.size))
    m = _rigged_m(reward=0.5, done_logit=1.0)
    returns = cmaes.dream_fitness(m, starts, shape, solutions, 3, 6, 1.0, 0.5, seed=3)
    np.testing.assert_allclose(returns, 0.5, atol=1e-5)
    never = cmaes.dream_fitness(m, starts, shape, solutions, 3, 6, 1.0, 0.9, seed=3)
    np.testing.assert_allclose(never, 6 * 0.5, atol=1e-4)  # p 0.73 < 0.9: no end in 6 steps
    torch.manual_seed(0)
    wide = MDNRNN(3, 2, 4, 2).eval()  # untrained, its own fixed draw of weights
    a = cmaes.dream_fitness(wide, starts, shape, solutions, 3, 6, 1.5, 0.5, seed=4)
    b = cmaes.dream_fitness(wide, starts, shape, solutions, 3, 6, 1.5, 0.5, seed=4)
    np.testing.assert_array_equal(a, b)
    # one start latent for all: the seed alone moves the dreams (M's sampling)
    one = starts[:1].repeat(50, 1)
    c = cmaes.dream_fitness(wide, one, shape, solutions, 3, 6, 1.5, 0.5, seed=4)
    d = cmaes.dream_fitness(wide, one, shape, solutions, 3, 6, 1.5, 0.5, seed=5)
    assert np.abs(c - d).max() > 0.01
    # nearly no sampling noise: identical candidates meet the same starts, rollout by
    # rollout, so they score the same (the rollouts' starts differ: so do their returns)
    calm = cmaes.dream_fitness(wide, starts, shape, solutions, 3, 6, 1e-6, 0.5, seed=4)
    np.testing.assert_allclose(calm[0], calm[1], atol=0.01)
    assert np.ptp(calm[0]) > 0.1


def test_cmaes_writes_no_files_and_minimises(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    es = cmaes.make_es(np.zeros(4), 0.5, popsize=8, seed=0)
    target = np.array([1.0, -1.0, 0.5, 0.0])
    for _ in range(60):
        xs = es.ask()
        es.tell(xs, [float(((np.asarray(x) - target) ** 2).sum()) for x in xs])
    assert np.allclose(es.result.xfavorite, target, atol=0.05)
    es2 = cmaes.es_from_bytes(cmaes.es_to_bytes(es))
    assert np.array_equal(es2.ask(), es.ask())  # the pickled state continues identically
    assert list(tmp_path.iterdir()) == []  # no outcmaes/ in the working directory


def test_weight_penalty_is_the_mean_square():
    np.testing.assert_allclose(
        cmaes.weight_penalty(np.array([[1.0, 3.0], [0.0, 0.0]]), 0.01), [0.05, 0.0]
    )


# -- real rollouts ------------------------------------------------------------------------
def _small_payload(config: EnvConfig):
    lidar = lidar_slice(config)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(4 + lidar.start, 2, 8, 2)
    shape = ControllerShape(m.latent, 8)
    return to_payload(config.robot_action, vae, m, shape, torch.zeros(shape.size)), shape


def test_real_fitness_runs_whole_episodes_with_one_reset_each():
    config = EnvConfig(robot_action="goal").with_overrides(SHORT)
    payload, shape = _small_payload(config)
    solutions = np.random.default_rng(0).normal(0, 0.3, (3, shape.size))
    seeds = [11, 12]
    returns, steps, resets = cmaes.real_fitness(config, payload, solutions, seeds, workers=1)
    assert returns.shape == (3, 2)
    assert resets == [2, 2, 2]  # one reset per episode, none mid-rollout
    assert steps <= 3 * 2 * 40 and steps >= 3 * 2 * 1
    # each candidate plays its own parameters: alone, it scores what it scored beside the others
    alone, _, _ = cmaes.real_fitness(config, payload, solutions[2:], seeds, workers=1)
    np.testing.assert_array_equal(alone[0], returns[2])
    assert not np.array_equal(returns[0], returns[2])


def test_real_fitness_hands_the_workers_and_backend_to_the_job_runner(monkeypatch):
    """Where the episodes run is the caller's: workers, progress bar, backend and Ray
    address reach ``run_jobs`` (no test here runs Ray or two workers for it)."""
    seen = {}

    def fake_run_jobs(env_config, jobs, **kwargs):
        seen.update(kwargs)
        empty = {"rewards": np.zeros(1), "actions": np.zeros((1, 2)), "resets": 1}
        return [empty for _ in jobs]

    monkeypatch.setattr(cmaes, "run_jobs", fake_run_jobs)
    progress = object()
    cmaes.real_fitness(
        EnvConfig(), {}, np.zeros((2, 3)), [1], 7, progress, backend="ray", ray_address="h:1"
    )
    assert (seen["workers"], seen["progress"], seen["backend"], seen["ray_address"]) == (
        7,
        progress,
        "ray",
        "h:1",
    )
    assert len(seen["params"]) == 2


def test_collection_is_the_same_with_one_or_two_workers():
    config = EnvConfig(robot_action="goal").with_overrides(SHORT)
    jobs = [Job(5, "random"), Job(6, "noisy-heuristic", 0.2), Job(7, "random")]
    one = run_jobs(config, jobs, workers=1)
    two = run_jobs(config, jobs, workers=2)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a["observations"], b["observations"])
        np.testing.assert_array_equal(a["rewards"], b["rewards"])
    assert [len(r["actions"]) + 1 for r in one] == [len(r["observations"]) for r in one]


def test_episode_file_round_trip_and_corruption(tmp_path):
    rng = np.random.default_rng(0)
    eps = Episodes(
        [rng.normal(size=(4, 5)).astype(np.float32), rng.normal(size=(2, 5)).astype(np.float32)],
        [np.zeros((3, 2), np.float32), np.zeros((1, 2), np.float32)],
        [np.ones(3, np.float32), np.ones(1, np.float32)],
        [True, False],
        ["random", "controller"],
        [1, 2],
    )
    path = tmp_path / "eps.npz"
    eps.save(path)
    back = Episodes.load(path, observation_size=5)
    assert back.steps == 4 and back.terminated == [True, False]
    np.testing.assert_array_equal(back.observations[1], eps.observations[1])
    with pytest.raises(EpisodeFileError, match="the env gives 7"):
        Episodes.load(path, observation_size=7)
    path.write_bytes(b"not a zip file")
    with pytest.raises(EpisodeFileError, match="cannot be read"):
        Episodes.load(path)
    bad = Episodes(
        [np.full((2, 5), np.nan, np.float32)],
        [np.zeros((1, 2), np.float32)],
        [np.zeros(1, np.float32)],
        [False],
        ["random"],
        [0],
    )
    bad.save(path)
    with pytest.raises(EpisodeFileError, match="NaN"):
        Episodes.load(path)


def test_episode_split_is_by_whole_episodes():
    eps = Episodes(
        [np.zeros((2, 1))] * 10,
        [np.zeros((1, 2))] * 10,
        [np.zeros(1)] * 10,
        [False] * 10,
        ["random"] * 10,
        list(range(10)),
    )
    train, val = eps.split(0.2, seed=0)
    assert len(val) == 2 and len(train) == 8
    assert set(train.seeds).isdisjoint(val.seeds) and set(train.seeds) | set(val.seeds) == set(
        range(10)
    )


# -- config -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "changes, message",
    [
        ({"popsize": 1}, "popsize"),
        ({"controller_in": "moon"}, "controller_in"),
        ({"temperature": 0.0}, "temperature"),
        ({"random_episodes": 1, "noisy_heuristic_episodes": 0}, "at least 2 episodes"),
        ({"correlation_candidates": 100}, "correlation_candidates"),
        ({"eval_every": -1}, "eval_every"),
        ({"rnn_open_loop_weight": -1.0}, "rnn_open_loop_weight"),
        ({"rnn_open_loop_weight": float("nan")}, "rnn_open_loop_weight"),
        ({"rnn_open_loop_steps": 0}, "rnn_open_loop_steps"),
        ({"train_overrides": {"no_such_field": 1}}, "no_such_field"),
    ],
)
def test_bad_configs_are_refused(changes, message):
    with pytest.raises(ConfigError, match=message):
        WorldModelConfig(**changes)


# -- the run folder -----------------------------------------------------------------------
def _tables(out) -> dict[str, str]:
    from fa_marl.algos.world_model.train import TABLES

    return {n: (out / f"{n}.csv").read_text() for n in TABLES if (out / f"{n}.csv").exists()}


def _without_timings(text: str) -> list[list[str]]:
    rows = [line.split(",") for line in text.splitlines()]
    drop = [i for i, name in enumerate(rows[0]) if name in ("seconds",)]
    return [[v for i, v in enumerate(r) if i not in drop] for r in rows]


def test_interrupted_training_resumes_to_the_same_run(tmp_path):
    from fa_marl.algos.world_model.train import train

    cfg = tiny_config(eval_every=1)  # cut inside the search too, at each evaluation
    whole = train(cfg, tmp_path / "whole", progress=False, log=lambda _: None)
    assert whole["round"] == 2
    for i in range(30):
        state = train(cfg, tmp_path / "cut", progress=False, max_phases=1, log=lambda _: None)
        if i == 0:  # as a run folder made before M's open-loop fields existed
            stored = tmp_path / "cut" / "config.json"
            record = json.loads(stored.read_text())
            for key in ("rnn_open_loop_weight", "rnn_open_loop_steps"):
                del record["train_config"][key]
            stored.write_text(json.dumps(record))
        if state["round"] == cfg.rounds:
            break
    assert state["steps"] == whole["steps"]
    a, b = _tables(tmp_path / "whole"), _tables(tmp_path / "cut")
    assert (
        a.keys()
        == b.keys()
        == {
            "vae_epochs",
            "mdn_epochs",
            "cmaes",
            "candidates",
            "candidate_episodes",
            "rounds",
            "evaluations",
        }
    )
    for name in a:
        assert _without_timings(a[name]) == _without_timings(b[name]), name
    # each candidate's real return is the mean of its scenarios' rows
    import csv

    def read(name):
        return list(csv.DictReader(io.StringIO(a[name])))

    episodes = read("candidate_episodes")
    for row in read("candidates"):
        own = [
            float(e["real_return"])
            for e in episodes
            if (e["round"], e["generation"], e["candidate"])
            == (row["round"], row["generation"], row["candidate"])
        ]
        assert len(own) == cfg.correlation_episodes
        assert float(row["real_return"]) == pytest.approx(np.mean(own))
    assert "real_ceiling" in read("cmaes")[0]


def test_training_end_to_end_writes_a_loadable_policy(tmp_path):
    from fa_marl.algos.policies import make_policy
    from fa_marl.algos.world_model.train import train
    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    cfg = tiny_config(rounds=1)
    state = train(cfg, tmp_path / "run", progress=False, log=lambda _: None)
    assert state["steps"]["data"] > 0 and state["steps"]["controller"] == 0
    best = tmp_path / "run" / "checkpoints" / "best.pt"
    policy = make_policy("world-model", EnvConfig(robot_action="goal"), checkpoint=str(best))
    assert policy.describe()["manifest"]["env_steps"] == state["steps"]["data"]
    suite = get_suite("smoke")
    import dataclasses

    results = evaluate(
        policy,
        dataclasses.replace(suite, episodes=suite.episodes[:1]),
        progress=False,
        env_overrides=SHORT,
    )
    assert len(results) == 1
    with pytest.raises(CheckpointError, match="velocity"):
        make_policy(
            "world-model-velocity", EnvConfig(robot_action="velocity"), checkpoint=str(best)
        )
    assert not (tmp_path / "run" / "outcmaes").exists() and not os.path.exists("outcmaes")


def test_evaluations_inside_the_search_give_the_smoke_curve_and_best_pt(tmp_path):
    """With ``eval_every``, C's mean is evaluated from generation 0: there, in the goal box,
    it is the all-zero C, which sends the heuristic's goal, so its return is the heuristic
    policy's on the same episode (separate code). Real steps grow by each generation's
    fitness episodes, and best.pt is the evaluation with the highest return."""
    import csv
    import dataclasses

    from fa_marl.algos.policies import make_policy
    from fa_marl.algos.world_model.train import train
    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    cfg = tiny_config(
        rounds=1,
        generations=3,
        eval_every=2,
        controller_in="real",
        popsize=4,
        rollouts=1,
        goal_box=(-1.0, 4.0, -2.5, 2.5),
    )
    out = tmp_path / "run"
    state = train(cfg, out, progress=False, log=lambda _: None)
    with open(out / "evaluations.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["generation"]) for r in rows] == [0, 2, 3]  # every 2, then the round's end
    steps = [int(r["env_steps"]) for r in rows]
    assert steps[0] == state["steps"]["data"]  # no fitness episode before generation 0
    assert steps[-1] == state["steps"]["data"] + state["steps"]["controller"]
    assert steps[0] < steps[1] < steps[2]

    suite = get_suite(cfg.eval_suite)
    heuristic = evaluate(
        make_policy("heuristic", EnvConfig(robot_action="goal")),
        dataclasses.replace(suite, episodes=suite.episodes[:1]),
        progress=False,
        env_overrides=SHORT,
    )
    assert float(rows[0]["return"]) == pytest.approx(heuristic[0].metrics["return"], abs=1e-9)

    returns = [float(r["return"]) for r in rows]
    best = make_policy(
        "world-model",
        EnvConfig(robot_action="goal"),
        checkpoint=str(out / "checkpoints" / "best.pt"),
    )
    assert best.describe()["manifest"]["env_steps"] == steps[int(np.argmax(returns))]


def test_a_nan_loss_stops_training_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    from fa_marl.algos.world_model import train as train_module
    from fa_marl.training import NonFiniteLossError

    cfg = tiny_config(rounds=1)
    out = tmp_path / "run"
    state = train_module.train(cfg, out, progress=False, max_phases=2, log=lambda _: None)
    assert state["phase"] == "mdn"
    monkeypatch.setattr(
        train_module, "train_mdn_rnn", lambda *a, **k: [{"epoch": 0, "train_loss": float("nan")}]
    )
    with pytest.raises(NonFiniteLossError, match="m_train_loss=nan"):
        train_module.train(cfg, out, progress=False, log=lambda _: None)
    monkeypatch.undo()
    resumed = train_module.train(cfg, out, progress=False, max_phases=1, log=lambda _: None)
    assert resumed["phase"] == "controller"  # resumed at M's phase, which then ran


def test_a_partial_reset_restarts_only_the_rollouts_that_ended():
    from torchrl.envs.utils import step_mdp

    env = DreamEnv(_rigged_m(), torch.zeros(1, 3), batch_size=3)
    td = env.reset()
    td["action"] = torch.zeros(3, 2)
    after = step_mdp(env.step(td))  # every latent moved by about +1
    after["_reset"] = torch.tensor([[True], [False], [False]])
    out = env.reset(after)
    assert out["latent"][0].abs().max() == 0  # back at the (zero) start
    torch.testing.assert_close(out["latent"][1:], after["latent"][1:])
    assert out["recurrent_state_h"][0].abs().max() == 0


def test_cli_train_world_model_parses_refuses_bad_arguments_and_reports_a_foreign_folder(
    tmp_path, capsys
):
    import argparse

    from fa_marl.algos.td3 import cli as td3_cli
    from fa_marl.algos.world_model import cli

    parser = argparse.ArgumentParser(prog="fa-marl")
    sub = parser.add_subparsers(dest="command")
    cli.register(sub)
    td3_cli.register(sub)  # both learners share the `train` group, in either order
    args = parser.parse_args(
        ["train", "world-model", "--controller-in", "real", "--popsize", "8", "--out", "x"]
    )
    assert args.func is cli.cmd_train_world_model and args.popsize == 8
    assert parser.parse_args(["train", "td3", "--out", "x"]).func is td3_cli.cmd_train_td3
    bad = parser.parse_args(["train", "world-model", "--popsize", "1", "--out", str(tmp_path)])
    assert bad.func(bad) == 2
    assert "popsize must be >= 2" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("not a run")  # a folder that is not a run folder
    foreign = parser.parse_args(["train", "world-model", "--out", str(tmp_path), "--no-progress"])
    assert foreign.func(foreign) == 1
    assert "not a training run folder" in capsys.readouterr().err


def test_controller_with_a_hidden_layer_is_two_tanh_layers():
    shape = ControllerShape(latent=2, hidden=1, actions=2, width=3)
    assert shape.size == 3 * 3 + 3 + 3 * 2 + 2
    params = torch.linspace(-1, 1, shape.size)
    z, h = torch.tensor([0.3, -0.1]), torch.tensor([0.7])
    w1, b1 = params[:9].reshape(3, 3), params[9:12]
    w2, b2 = params[12:18].reshape(3, 2), params[18:]
    expected = torch.tanh(torch.tanh(torch.cat([z, h]) @ w1 + b1) @ w2 + b2)
    torch.testing.assert_close(shape.act_one(params, z, h), expected)
    with pytest.raises(ValueError, match="expects 20 parameters"):
        shape.act_one(torch.zeros(5), z, h)


def test_a_run_folders_config_reads_back_without_fields_this_version_dropped(tmp_path):
    cfg = WorldModelConfig(seed=3, goal_box=(-1.0, 4.0, -2.5, 2.5), eval_every=2)
    record = {"train_config": {**cfg.to_dict(), "a_field_since_removed": 1}}
    (tmp_path / "config.json").write_text(json.dumps(record))
    assert WorldModelConfig.from_run(tmp_path) == cfg
    with pytest.raises(ConfigError, match="a_field_since_removed"):
        WorldModelConfig.from_dict(record["train_config"])
