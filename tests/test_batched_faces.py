"""The library faces of the batched env: TorchRL's own spec checker, partial resets through
TorchRL's rollout, and the Gymnasium face against Gymnasium's ``SyncVectorEnv`` over the
single-agent ``RobotOnlyEnv`` (the reference library driving the reference env)."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from torchrl.envs.utils import check_env_specs

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import robot_env
from fa_marl.envs.batched_faces import (
    BatchedMultiAgentTorchRLEnv,
    BatchedPerson,
    BatchedRobotTorchRLEnv,
    BatchedRobotVectorEnv,
)
from fa_marl.envs.follow_ahead import INFO_KEYS, FollowAheadEnv

SHORT = EnvConfig(max_steps=25, scenario=ScenarioConfig(n_moving_obstacles=1))


@pytest.mark.parametrize("mode", ["velocity", "goal"])
def test_torchrl_robot_face_passes_check_env_specs(mode):
    env = BatchedRobotTorchRLEnv(SHORT.replace(robot_action=mode), num_envs=3)
    check_env_specs(env, seed=0)
    assert env.batch_size == torch.Size([3])


def test_torchrl_multi_agent_face_passes_check_env_specs_with_both_groups():
    env = BatchedMultiAgentTorchRLEnv(SHORT, num_envs=3)
    check_env_specs(env, seed=0)
    td = env.rollout(4)
    assert td["next", "robot", "reward"].shape == (3, 4, 1, 1)
    assert td["next", "human", "observation"].shape == (3, 4, 1, 80)


def test_torchrl_rollout_restarts_only_finished_envs_and_matches_single_envs():
    """A rollout longer than an episode: each env's observations are the single env's,
    seeded s + i, with its unseeded next episode after the first ends (torch's rollout
    resets the finished env through the ``_reset`` mask only)."""
    n, steps = 3, 40
    env = BatchedRobotTorchRLEnv(SHORT, num_envs=n)
    env.set_seed(11)
    torch.manual_seed(0)
    actions = torch.rand(steps, n, 2) * 2 - 1
    it = iter(actions)

    def policy(td):
        td["action"] = next(it)
        return td

    td = env.rollout(steps, policy, break_when_any_done=False)
    for i in range(n):
        single = robot_env(SHORT)
        obs, _ = single.reset(seed=11 + i)
        for t in range(steps):
            np.testing.assert_allclose(td["observation"][i, t].numpy(), obs, atol=1e-6)
            obs, reward, terminated, truncated, _ = single.step(actions[t, i].numpy())
            assert td["next", "reward"][i, t].item() == pytest.approx(reward, abs=1e-6)
            assert td["next", "done"][i, t].item() == (terminated or truncated)
            if terminated or truncated:
                obs, _ = single.reset()
    assert td["next", "done"].sum() >= n  # every env finished at least one episode


def test_a_reset_mask_restarts_only_its_envs_the_others_go_on():
    """Ten steps, then TorchRL's ``reset`` with ``"_reset"`` for env 1 only, ten more: env 1
    starts its unseeded next episode, envs 0 and 2 go on with theirs (each as its single
    env); a reset without a tensordict restarts every env."""
    n = 3
    env = BatchedRobotTorchRLEnv(SHORT, num_envs=n)
    env.set_seed(5)
    td = env.reset()
    singles = [robot_env(SHORT) for _ in range(n)]
    obs = [single.reset(seed=5 + i)[0] for i, single in enumerate(singles)]
    rng = np.random.default_rng(1)
    for t in range(20):
        if t == 10:
            mask = torch.tensor([[False], [True], [False]])
            td = env.reset(td.set("_reset", mask))
            obs[1] = singles[1].reset()[0]
        for i in range(n):
            np.testing.assert_array_equal(td["observation"][i].numpy(), obs[i], err_msg=f"{t}")
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        td = env.step(td.set("action", torch.from_numpy(action)))["next"].exclude("reward")
        for i in range(n):
            obs[i] = singles[i].step(action[i])[0]
    assert env.batched.steps.tolist() == [20, 10, 20]
    env.reset()
    assert env.batched.steps.tolist() == [0, 0, 0]


def test_gymnasium_face_matches_sync_vector_env_over_robot_only_envs():
    n, steps = 4, 60
    ours = BatchedRobotVectorEnv(SHORT, num_envs=n)
    reference = SyncVectorEnv(
        [lambda: robot_env(SHORT) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    assert ours.metadata["autoreset_mode"] == reference.metadata["autoreset_mode"]
    assert ours.observation_space == reference.observation_space
    assert ours.action_space == reference.action_space
    obs, info = ours.reset(seed=5)
    ref_obs, ref_info = reference.reset(seed=5)
    np.testing.assert_allclose(obs, ref_obs, atol=1e-6)
    for key in INFO_KEYS:
        assert info[key].dtype == ref_info[key].dtype == np.float64, key
    rng = np.random.default_rng(0)
    finals = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, reward, terminated, truncated, info = ours.step(actions)
        ref_obs, ref_reward, ref_terminated, ref_truncated, ref_info = reference.step(actions)
        assert ours.observation_space.contains(obs)
        np.testing.assert_allclose(obs, ref_obs, atol=1e-6)
        np.testing.assert_allclose(reward, ref_reward, atol=1e-9)
        np.testing.assert_array_equal(terminated, ref_terminated)
        np.testing.assert_array_equal(truncated, ref_truncated)
        assert set(info) == set(ref_info)
        assert reward.dtype == ref_reward.dtype == np.float64
        for key in INFO_KEYS:
            np.testing.assert_allclose(info[key], ref_info[key], atol=1e-9)
            assert info[key].dtype == ref_info[key].dtype == np.float64, key
            np.testing.assert_array_equal(info["_" + key], ref_info["_" + key])
        if "final_obs" in ref_info:
            finals += ref_info["_final_obs"].sum()
            np.testing.assert_array_equal(info["_final_obs"], ref_info["_final_obs"])
            for i in np.flatnonzero(ref_info["_final_obs"]):
                np.testing.assert_allclose(
                    info["final_obs"][i], ref_info["final_obs"][i], atol=1e-6
                )
                for key in INFO_KEYS:
                    assert info["final_info"][key][i] == pytest.approx(
                        ref_info["final_info"][key][i], abs=1e-9
                    )
    assert finals >= n


def test_gymnasium_wrappers_run_on_the_vector_face():
    env = gym.wrappers.vector.RecordEpisodeStatistics(BatchedRobotVectorEnv(SHORT, num_envs=2))
    env.reset(seed=0)
    episodes = 0
    for _ in range(60):
        *_, info = env.step(env.action_space.sample())
        episodes += int(info.get("_episode", np.zeros(2, bool)).sum())
    assert episodes >= 2


def test_a_privileged_person_is_refused_by_the_batched_faces():
    class Peeking:
        privileged = True

        def act(self, observation, env=None):
            return np.zeros(2)

    message = (
        "^a privileged person policy reads a live single env; the batched env cannot hand it "
        r"one \(use FollowAheadEnv / RobotOnlyEnv\)$"
    )
    with pytest.raises(ValueError, match=message):
        BatchedRobotVectorEnv(SHORT, num_envs=2, person=Peeking())
    for face in (BatchedRobotTorchRLEnv,):
        with pytest.raises(ValueError, match=message):
            face(SHORT, num_envs=2, person=Peeking())


def test_a_person_without_act_batch_acts_env_by_env():
    class Still:
        def reset(self, seed=None):
            pass

        def act(self, observation, env=None):
            return np.zeros(2, np.float32)

    env = BatchedRobotVectorEnv(SHORT, num_envs=2, person=Still())
    env.reset(seed=0)
    single = FollowAheadEnv(SHORT)
    single.reset(seed=0)
    start = single.world.poses()[1].copy()
    for _ in range(5):
        env.step(np.zeros((2, 2), np.float32))
    np.testing.assert_allclose(env.batched.poses[0, 1], start, atol=1e-9)  # the person stood


def test_the_vector_face_resets_only_the_env_that_ended():
    """Env 0 walks a 3 m route (it ends after a few seconds: truncation), env 1 a 15 m one,
    given through ``reset(options=...)``: env 0 restarts alone (same step), env 1 goes on;
    each is its single ``RobotOnlyEnv`` seeded alike (the next episode from its stream)."""
    from fa_marl.envs.scenario import generate_scenario

    config = EnvConfig(max_steps=200)
    short = generate_scenario(EnvConfig(scenario=ScenarioConfig(route_length=3.0)), 1)
    scenarios = [short, generate_scenario(config, 2)]
    ours = BatchedRobotVectorEnv(config, num_envs=2)
    obs, _ = ours.reset(seed=7, options={"scenarios": scenarios})
    singles = [robot_env(config), robot_env(config)]
    expected = [s.reset(seed=7 + i, options={"scenario": sc})[0] for i, (s, sc) in
                enumerate(zip(singles, scenarios))]  # fmt: skip
    ended = 0
    for t in range(120):
        for i in range(2):
            np.testing.assert_allclose(obs[i], expected[i], atol=1e-6, err_msg=f"{t} {i}")
        action = np.tile(np.float32([0.3, 0.0]), (2, 1))
        obs, _, terminated, truncated, info = ours.step(action)
        for i, single in enumerate(singles):
            expected[i], _, term, trunc, _ = single.step(action[i])
            if term or trunc:
                np.testing.assert_allclose(info["final_obs"][i], expected[i], atol=1e-6)
                expected[i] = single.reset()[0]
        assert info["_distance"].dtype == bool
        if "final_obs" in info:
            assert info["_final_obs"].dtype == bool
        ended += int(truncated[0])
        assert not (terminated[1] or truncated[1])
    assert ended >= 1


@pytest.mark.parametrize("face", [BatchedRobotTorchRLEnv, BatchedMultiAgentTorchRLEnv])
def test_torchrl_faces_defaults_bounds_and_shapes(face):
    env = face(SHORT)
    assert env.batched.num_envs == 1 and env.batched.config == SHORT
    assert env.device == torch.device("cpu")  # the default device, passed on to TorchRL
    env = face(SHORT, num_envs=2)
    td = env.reset()  # no seed set: an unseeded first reset
    for key in ("done", "terminated", "truncated"):
        assert env.full_done_spec[key].space.n == 2
    flags = {"done", "terminated", "truncated"}
    if face is BatchedRobotTorchRLEnv:
        assert set(env.full_done_spec.keys()) == flags
    else:  # the env's own flags and each group's
        assert set(env.full_done_spec.keys()) == flags | {"robot", "human"}
        for group in ("robot", "human"):
            assert set(env.full_done_spec[group].keys()) == flags
            for spec in (env.full_observation_spec, env.full_action_spec, env.full_reward_spec):
                assert spec[group].shape == (2, 1), group  # one agent per group and env
    for key in env.full_action_spec.keys(True, True):
        space = env.full_action_spec[key].space
        assert space.low.min().item() == -1.0 and space.high.max().item() == 1.0
    td = env.rand_step(td)
    rewards = [td["next", key] for key in env.full_reward_spec.keys(True, True)]
    if face is BatchedRobotTorchRLEnv:
        assert rewards[0].shape == (2, 1)
    else:
        assert all(r.shape == (2, 1, 1) for r in rewards)


def test_the_multi_agent_face_resets_only_the_masked_env():
    """TorchRL's ``"_reset"`` mask (N, 1) on the multi-agent face: env 0 restarts, env 1's
    episode goes on (its step count and its robot's observation unchanged by the reset)."""
    env = BatchedMultiAgentTorchRLEnv(SHORT, num_envs=2)
    env.set_seed(3)
    td = env.reset()
    for _ in range(5):  # both stand still: no episode ends
        td.set(("robot", "action"), torch.zeros(2, 1, 2))
        td.set(("human", "action"), torch.zeros(2, 1, 2))
        td = env.step(td)["next"]
    before = td["robot", "observation"][1].clone()
    td = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
    assert env.batched.steps.tolist() == [0, 5]
    np.testing.assert_array_equal(td["robot", "observation"][1].numpy(), before.numpy())
    single = FollowAheadEnv(SHORT)
    single.reset(seed=3)
    expected = single.reset()[0]["robot_0"]  # env 0's next episode from its stream
    np.testing.assert_array_equal(td["robot", "observation"][0, 0].numpy(), expected)


class _Recorder:
    """A person that records what it is asked: ``act_batch`` (when ``batched``) or ``act``,
    and the observations it got; it walks straight ahead at a fifth of its speed."""

    def __init__(self, batched: bool):
        self.calls: list[tuple[str, np.ndarray]] = []
        if batched:
            self.act_batch = lambda observations: self._record("act_batch", observations)

    def reset(self, seed=None):
        pass

    def _record(self, name, observations):
        self.calls.append((name, np.array(observations, copy=True)))
        return np.tile(np.float32([0.2, 0.0]), (len(observations), 1))

    def act(self, observation, env=None):
        self.calls.append(("act", np.array(observation, copy=True)))
        return [0.2, 0.0]  # a list of Python floats: the face makes it float32


def test_a_person_with_act_batch_gets_every_env_at_once_and_one_without_each_row():
    for batched in (True, False):
        person = _Recorder(batched)
        env = BatchedRobotVectorEnv(SHORT, num_envs=3, person=person)
        env.reset(seed=0)
        human_obs = env._human_obs.copy()
        env.step(np.zeros((3, 2), np.float32))
        if batched:
            assert [name for name, _ in person.calls] == ["act_batch"]
            np.testing.assert_array_equal(person.calls[0][1], human_obs)
        else:
            assert [name for name, _ in person.calls] == ["act"] * 3
            for i, (_, observation) in enumerate(person.calls):
                np.testing.assert_array_equal(observation, human_obs[i])
    actions = BatchedPerson(_Recorder(False), SHORT).act(human_obs)
    assert actions.dtype == np.float32 and actions.shape == (3, 2)


def test_the_robot_torchrl_face_walks_the_person_it_is_given():
    class Still:
        def reset(self, seed=None):
            pass

        def act_batch(self, observations):
            return np.zeros((len(observations), 2), np.float32)

    env = BatchedRobotTorchRLEnv(SHORT, num_envs=2, person=Still())
    env.set_seed(0)
    td = env.reset()
    start = env.batched.poses[:, 1].copy()
    for _ in range(5):
        td = env.step(td.set("action", torch.zeros(2, 2)))["next"]
    np.testing.assert_allclose(env.batched.poses[:, 1], start, atol=1e-9)  # it stood
    walking = BatchedRobotTorchRLEnv(SHORT, num_envs=2)
    walking.set_seed(0)
    td = walking.reset()
    for _ in range(5):
        td = walking.step(td.set("action", torch.zeros(2, 2)))["next"]
    assert np.all(np.hypot(*(walking.batched.poses[:, 1, :2] - start[:, :2]).T) > 0.05)


def test_the_vector_face_defaults_to_one_env():
    env = BatchedRobotVectorEnv(SHORT)
    assert env.num_envs == 1 and env.batched.num_envs == 1
    assert env.observation_space.shape == (1, env.batched.robot_layout.size)


def test_a_single_agent_face_can_expose_the_person():
    """``set_single_agent_specs(human_0)`` (what the adversary's face does): the human's
    observation size and bounds (lidar slots in [0, 1], the rest in [-1, 1])."""
    from fa_marl.envs.follow_ahead import HUMAN_AGENT

    env = BatchedRobotTorchRLEnv(SHORT, num_envs=2)
    env.set_single_agent_specs(HUMAN_AGENT, ("distance",))
    layout = env.batched.human_layout
    assert layout.size != env.batched.robot_layout.size
    spec = env.observation_spec["observation"]
    assert spec.shape == (2, layout.size)
    low = np.full(layout.size, -1.0, np.float32)
    low[layout.slices["lidar"]] = 0.0
    np.testing.assert_array_equal(spec.space.low[0].numpy(), low)
    np.testing.assert_array_equal(spec.space.high[1].numpy(), np.ones(layout.size, np.float32))
    assert set(env.observation_spec["info"].keys()) == {"distance"}
