"""The TD3 policies on hand-made checkpoints: the goal box and the held actions a checkpoint
carries, the actor it loads acting as the one saved, each refusal in full, held and batched
actions of a policy never reset, observations of other dtypes and shapes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fa_marl.algos.checkpointed import CheckpointError, layout_record
from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.config import TD3Config
from fa_marl.algos.td3.policy import (
    PAYLOAD_FORMAT,
    TD3Policy,
    TD3VelocityPolicy,
    policy_for_mode,
)
from fa_marl.algos.td3.train import policy_payload
from fa_marl.common.files import atomic_torch_save
from fa_marl.common.manifest import write_manifest
from tests.helpers import exactly

BOX = (-1.0, 4.0, -2.5, 2.5)


def actor_for(cfg: TD3Config, seed: int = 0):
    torch.manual_seed(seed)
    actor = F.make_actor(cfg, cfg.env_config())
    with torch.no_grad():  # large weights: outputs reach the ends of the box
        for p in actor.parameters():
            p.mul_(8.0)
    return actor


def save(path, cfg: TD3Config, payload: dict):
    atomic_torch_save(payload, path)
    config = cfg.env_config()
    write_manifest(
        path, method="td3", command="test", seed=0, env_config=config.to_dict(), env_steps=0,
        wall_time_s=0.0, layout=layout_record(config),
    )  # fmt: skip
    return path


def observations(n: int = 64, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 111)).astype(np.float32)


def test_the_loaded_actor_acts_as_the_saved_one_inside_its_goal_box(tmp_path):
    cfg = TD3Config(hidden_sizes=(16, 16), goal_box=BOX)
    actor = actor_for(cfg)
    path = save(tmp_path / "boxed.pt", cfg, policy_payload(cfg, actor))
    policy = TD3Policy(cfg.env_config(), checkpoint=path)
    obs = observations()
    actions = policy.act_batch(obs)
    with torch.no_grad():
        saved = actor(observation=torch.as_tensor(obs))
        saved = saved[actor.out_keys.index("action")].numpy()
    np.testing.assert_allclose(actions, saved, rtol=0, atol=1e-6)
    low, high = np.array([-1.0, -2.5]) / 5.0, np.array([4.0, 2.5]) / 5.0
    assert np.all(actions >= low - 1e-6) and np.all(actions <= high + 1e-6)
    assert actions[:, 0].min() < low[0] + 0.02 and actions[:, 0].max() > high[0] - 0.02
    assert actions.dtype == np.float64


def test_a_checkpoint_without_a_box_spans_the_whole_goal_range(tmp_path):
    cfg = TD3Config(hidden_sizes=(16, 16))
    path = save(tmp_path / "open.pt", cfg, policy_payload(cfg, actor_for(cfg)))
    actions = TD3Policy(cfg.env_config(), checkpoint=path).act_batch(observations())
    assert actions.min() < -0.9 and actions.max() > 0.9


def test_held_actions_come_from_the_checkpoint(tmp_path):
    cfg = TD3Config(hidden_sizes=(16, 16), action_repeat=3, eval_interval=5100)
    path = save(tmp_path / "held.pt", cfg, policy_payload(cfg, actor_for(cfg)))
    policy = TD3Policy(cfg.env_config(), checkpoint=path)
    assert policy.action_repeat == 3
    payload = policy_payload(cfg, actor_for(cfg))
    del payload["action_repeat"]  # checkpoints from before held actions: every step
    old = save(tmp_path / "old.pt", cfg, payload)
    assert TD3Policy(cfg.env_config(), checkpoint=old).action_repeat == 1


def test_a_policy_never_reset_decides_at_its_first_step():
    cfg = TD3Config(hidden_sizes=(16, 16))
    config = cfg.env_config()
    actor = actor_for(cfg)
    held = TD3Policy.from_actor(config, actor, 2)
    fresh = TD3Policy.from_actor(config, actor)
    assert fresh.action_repeat == 1
    obs = observations(4)
    got = [held.act(o) for o in obs]
    want = [fresh.act(o) for o in obs]
    for i in range(4):
        np.testing.assert_array_equal(got[i], want[2 * (i // 2)])


def test_observations_as_float64_lists_act_as_float32():
    cfg = TD3Config(hidden_sizes=(16, 16))
    policy = TD3Policy.from_actor(cfg.env_config(), actor_for(cfg))
    obs = observations(1)[0]
    np.testing.assert_array_equal(policy.act(obs.astype(np.float64).tolist()), policy.act(obs))
    assert policy.act(obs).dtype == np.float64


def test_batched_steps_in_any_shape_and_dtype():
    cfg = TD3Config(hidden_sizes=(16, 16))
    policy = TD3Policy.from_actor(cfg.env_config(), actor_for(cfg), 2)
    obs = observations(3)
    first = policy.act_batch(obs, steps=np.array([[0.0], [0.0], [0.0]]))
    held = policy.act_batch(observations(3, seed=1), steps=np.array([[1.0], [1.0], [2.0]]))
    np.testing.assert_array_equal(held[:2], first[:2])  # odd steps hold
    assert not np.array_equal(held[2], first[2])  # an even step decides
    message = (
        "this TD3 actor holds each action for 2 steps of an episode: act_batch needs each "
        "env's step count (steps=...)"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        policy.act_batch(obs)
    every = TD3Policy.from_actor(cfg.env_config(), actor_for(cfg))
    np.testing.assert_array_equal(every.act_batch(obs), every.act_batch(obs, steps=None))


@pytest.mark.parametrize(
    "payload",
    [{"format": "something/1"}, ["not", "a", "dict"], {"mode": "goal"}],
    ids=["other format", "not a dict", "no format"],
)
def test_a_payload_that_is_not_a_td3_actor_is_refused(tmp_path, payload):
    cfg = TD3Config(hidden_sizes=(16, 16))
    path = save(tmp_path / "other.pt", cfg, payload)
    with pytest.raises(
        CheckpointError, match=exactly(f"checkpoint {path} is not a TD3 actor ({PAYLOAD_FORMAT})")
    ):
        TD3Policy(cfg.env_config(), checkpoint=path)


def test_a_payload_of_the_other_mode_is_refused(tmp_path):
    cfg = TD3Config(hidden_sizes=(16, 16))
    payload = {**policy_payload(cfg, actor_for(cfg)), "mode": "velocity"}
    path = save(tmp_path / "mode.pt", cfg, payload)
    with pytest.raises(
        CheckpointError,
        match=exactly("checkpoint holds a velocity-mode actor; TD3Policy acts in goal mode"),
    ):
        TD3Policy(cfg.env_config(), checkpoint=path)


def test_weights_of_other_sizes_are_refused(tmp_path):
    cfg = TD3Config(hidden_sizes=(16, 16))
    payload = {**policy_payload(cfg, actor_for(cfg)), "hidden_sizes": [8, 8]}
    path = save(tmp_path / "sizes.pt", cfg, payload)
    with pytest.raises(CheckpointError, match="^TD3 actor weights do not fit: Error"):
        TD3Policy(cfg.env_config(), checkpoint=path)


def test_the_policy_class_for_each_mode():
    assert policy_for_mode("goal") is TD3Policy
    assert policy_for_mode("velocity") is TD3VelocityPolicy
