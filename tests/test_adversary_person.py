"""The ``adversary`` person policies on hand-built actors and payloads: the deterministic
action (the TanhNormal's mean written out here), the residual added to the scripted person's
and clipped, batched actions row by row, the mixes of people per env and per episode, each
round's shipped checkpoint, each refusal in full."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fa_marl.algos.adversary.config import AdversaryConfig
from fa_marl.algos.adversary.policy import (
    AdversaryPerson,
    AdversaryRound2Person,
    AdversaryRound3Person,
    EpisodeMixedPeople,
    MixedPeople,
)
from fa_marl.algos.adversary.train import PAYLOAD_FORMAT, make_actor, policy_payload
from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointError
from fa_marl.algos.people import make_person
from fa_marl.config import EnvConfig
from fa_marl.envs import FollowAheadEnv, ScriptedHuman
from fa_marl.envs.observation import human_layout
from tests.helpers import exactly

CONFIG = EnvConfig(robot_action="goal")
SIZE = human_layout(CONFIG).size


def actor(seed: int = 0, hidden=(8,)):
    torch.manual_seed(seed)
    net = make_actor(AdversaryConfig(hidden_sizes=hidden), SIZE)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(4.0)  # actions well away from 0
    return net


def tanh_mean(net, obs: np.ndarray) -> np.ndarray:
    """The deterministic action by hand: the MLP's location through tanh."""
    mlp = net.module[0].module[0]  # the MLP inside NormalParamExtractor's Sequential
    with torch.no_grad():
        out = mlp(torch.as_tensor(obs, dtype=torch.float32))
    return torch.tanh(out[..., :2]).numpy()


def person_observations(n: int = 6) -> np.ndarray:
    env = FollowAheadEnv(CONFIG)
    obs, _ = env.reset(seed=2)
    walker = ScriptedHuman(CONFIG)
    rows = []
    for _ in range(n):
        rows.append(obs["human_0"])
        obs, *_ = env.step({"robot_0": np.array([0.3, 0.0]), "human_0": walker(obs["human_0"])})
    return np.array(rows, dtype=np.float32)


def test_a_plain_adversary_walks_its_actors_mean():
    net = actor()
    person = AdversaryPerson.from_actor(CONFIG, net)
    obs = person_observations()
    for o in obs:
        np.testing.assert_allclose(person.act(o), tanh_mean(net, o), atol=1e-5)
    assert person.act(obs[0]).dtype == np.float32
    assert np.abs(person.act(obs[0])).max() > 0.1
    np.testing.assert_allclose(person.act_batch(obs), tanh_mean(net, obs), atol=1e-5)
    assert person.describe() == {"checkpoint": None, "residual": False}


def test_a_residual_adversary_adds_its_action_to_the_scripted_persons_and_clips():
    net = actor()
    person = AdversaryPerson.from_actor(CONFIG, net, residual=True)
    walker = ScriptedHuman(CONFIG)
    obs = person_observations()
    clipped = 0
    for o in obs:
        want = np.clip(walker.act(o) + tanh_mean(net, o), -1.0, 1.0)
        np.testing.assert_allclose(person.act(o), want, atol=1e-5)
        clipped += int(np.any(np.abs(walker.act(o) + tanh_mean(net, o)) > 1.0))
    want = np.clip(walker.act_batch(obs) + tanh_mean(net, obs), -1.0, 1.0)
    np.testing.assert_allclose(person.act_batch(obs), want, atol=1e-5)
    assert clipped > 0  # the clip was exercised
    assert person.describe()["residual"] is True


def test_from_a_payload_keeps_its_residual_flag_and_weights():
    net = actor(seed=3)
    cfg = AdversaryConfig(hidden_sizes=(8,), residual=True)
    person = AdversaryPerson.from_payload(CONFIG, policy_payload(cfg, net))
    obs = person_observations(3)
    want = np.clip(ScriptedHuman(CONFIG).act_batch(obs) + tanh_mean(net, obs), -1.0, 1.0)
    np.testing.assert_allclose(person.act_batch(obs), want, atol=1e-5)
    payload = policy_payload(AdversaryConfig(hidden_sizes=(8,), residual=False), net)
    del payload["residual"]  # older payloads: not residual
    assert AdversaryPerson.from_payload(CONFIG, payload).scripted is None


@pytest.mark.parametrize(
    "payload", [{"format": "other/1"}, ["a", "list"]], ids=["other format", "not a dict"]
)
def test_a_payload_that_is_not_an_adversary_is_refused(payload):
    with pytest.raises(
        CheckpointError, match=exactly(f"checkpoint  is not an adversary actor ({PAYLOAD_FORMAT})")
    ):
        AdversaryPerson.from_payload(CONFIG, payload)


def test_weights_of_other_sizes_are_refused():
    payload = policy_payload(AdversaryConfig(hidden_sizes=(8,)), actor())
    payload["hidden_sizes"] = [16]
    with pytest.raises(CheckpointError, match="^adversary actor weights do not fit: Error"):
        AdversaryPerson.from_payload(CONFIG, payload)


def test_a_payload_for_another_observation_size_is_refused():
    payload = policy_payload(AdversaryConfig(hidden_sizes=(8,)), actor())  # 80 values in
    fewer_rays = CONFIG.replace(lidar_rays=32)
    with pytest.raises(CheckpointError, match="^adversary actor weights do not fit: Error"):
        AdversaryPerson.from_payload(fewer_rays, payload)


def test_each_round_has_its_shipped_checkpoint():
    assert AdversaryPerson.default_checkpoint == SHIPPED_DIR / "adversary_v2.pt"
    assert AdversaryRound2Person.default_checkpoint == SHIPPED_DIR / "adversary_r2.pt"
    assert AdversaryRound3Person.default_checkpoint == SHIPPED_DIR / "adversary_r3.pt"
    shipped = make_person("adversary-r3", CONFIG)
    assert shipped.describe() == {
        "checkpoint": str(SHIPPED_DIR / "adversary_r3.pt"),
        "residual": True,
    }
    assert AdversaryPerson.privileged is False and AdversaryPerson.agent == "human_0"


def test_mixed_people_put_the_adversary_in_the_first_k_envs():
    net = actor()
    adversary = AdversaryPerson.from_actor(CONFIG, net)
    obs = person_observations(5)
    walker = ScriptedHuman(CONFIG).act_batch(obs)
    mixed = MixedPeople(CONFIG, adversary, 2).act_batch(obs)
    np.testing.assert_allclose(mixed[:2], tanh_mean(net, obs[:2]), atol=1e-5)
    np.testing.assert_array_equal(mixed[2:], walker[2:])
    np.testing.assert_array_equal(MixedPeople(CONFIG, adversary, 0).act_batch(obs), walker)


def test_people_drawn_per_episode_follow_the_seeded_stream():
    adversary = AdversaryPerson.from_actor(CONFIG, actor())
    people = EpisodeMixedPeople(CONFIG, adversary, 0.5)
    draws = []
    for seed in range(12):
        people.reset(seed=seed)
        draws.append(people.current is adversary)
    want = [np.random.default_rng([seed, 0xADE]).random() < 0.5 for seed in range(12)]
    assert draws == want and any(draws) and not all(draws)
    people.reset(seed=None)  # unseeded: the stream goes on from the last seed's
    stream = np.random.default_rng([11, 0xADE])
    stream.random()
    assert (people.current is adversary) == (stream.random() < 0.5)
    never = EpisodeMixedPeople(CONFIG, adversary, 0.0)
    always = EpisodeMixedPeople(CONFIG, adversary, 1.0)
    for seed in range(5):
        never.reset(seed=seed)
        always.reset(seed=seed)
        assert never.current is never.scripted and always.current is adversary
    obs = person_observations(1)[0]
    np.testing.assert_array_equal(never.act(obs), ScriptedHuman(CONFIG).act(obs))


class Recorder:
    """A person that records what it is given and walks a fixed action."""

    privileged = False

    def __init__(self, action):
        self.action, self.seeds, self.envs = np.asarray(action, np.float32), [], []

    def reset(self, seed=None):
        self.seeds.append(seed)

    def act(self, observation, env=None):
        self.envs.append(env)
        return self.action.copy()

    def act_batch(self, observations):
        return np.repeat(self.action[None], len(observations), axis=0)


def test_the_residual_is_clipped_at_both_ends():
    net = actor()
    with torch.no_grad():  # the actor's mean at about (+1, -1) whatever it sees
        last = net.module[0].module[0][-1]
        last.weight.zero_()
        last.bias[:2] = torch.tensor([5.0, -5.0])
    person = AdversaryPerson.from_actor(CONFIG, net, residual=True)
    person.scripted = Recorder([0.8, -0.8])  # 0.8 + 1 and -0.8 - 1: past both ends
    obs = person_observations(2)
    np.testing.assert_array_equal(person.act(obs[0]), [1.0, -1.0])
    np.testing.assert_array_equal(person.act_batch(obs), [[1.0, -1.0], [1.0, -1.0]])


def test_observations_of_other_dtypes_and_the_output_dtype():
    net = actor()
    person = AdversaryPerson.from_actor(CONFIG, net)
    obs = person_observations(3)
    np.testing.assert_allclose(
        person.act(obs[0].astype(np.float64)), tanh_mean(net, obs[0]), atol=1e-5
    )
    batch = person.act_batch(obs.astype(np.float64))
    assert batch.dtype == np.float32 and batch.shape == (3, 2)
    np.testing.assert_allclose(batch, tanh_mean(net, obs), atol=1e-5)


def test_a_mix_before_its_first_reset_and_unseeded_resets():
    adversary = Recorder([0.1, 0.2])
    people = EpisodeMixedPeople(CONFIG, adversary, 0.5)
    obs = person_observations(1)[0]
    np.testing.assert_array_equal(people.act(obs), ScriptedHuman(CONFIG).act(obs))  # scripted
    stream = np.random.default_rng(0)  # the stream before any seeded reset
    for _ in range(8):
        people.reset(seed=None)
        assert (people.current is adversary) == (stream.random() < 0.5)


def test_the_drawn_person_is_reset_with_the_episodes_seed_and_given_the_env():
    adversary = Recorder([0.1, 0.2])
    people = EpisodeMixedPeople(CONFIG, adversary, 1.0)
    people.reset(seed=42)
    env = object()
    np.testing.assert_array_equal(people.act(np.zeros(SIZE), env), adversary.action)
    assert adversary.seeds == [42] and adversary.envs == [env]
