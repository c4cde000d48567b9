"""The TorchRL faces (``fa_marl.envs.torchrl_face``): specs under TorchRL's own checker, the
keys learners rely on, seeding, and the wiring checked against the raw parallel env stepped
by hand with the scripted person (rewards, observations, infos, ends)."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from fa_marl.config import EnvConfig
from fa_marl.envs import parallel_env
from fa_marl.envs.follow_ahead import INFO_KEYS
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.envs.torchrl_face import make_torchrl_env, scripted_human_module

SHORT = EnvConfig(max_steps=40)


def by_hand(config, seed, robot_actions, person=None, resets=1):
    """The raw parallel env stepped with ``robot_actions`` and the person's actions: rewards
    (T, 2), robot observations (T + 1, obs), robot infos, and the final done flags. With
    ``resets`` > 1 the earlier episodes are only reset (the scenario stream moves on)."""
    env = parallel_env(config)
    person = person or ScriptedHuman(config)
    obs, infos = env.reset(seed=seed)
    for _ in range(resets - 1):
        obs, infos = env.reset()
    person.reset(seed=seed)
    rewards, observations, info_rows = [], [obs["robot_0"]], [infos["robot_0"]]
    term = trunc = False
    for action in robot_actions:
        actions = {"robot_0": np.asarray(action, np.float32), "human_0": person.act(obs["human_0"])}
        obs, rew, terms, truncs, infos = env.step(actions)
        rewards.append([rew["robot_0"], rew["human_0"]])
        observations.append(obs["robot_0"])
        info_rows.append(infos["robot_0"])
        term, trunc = terms["robot_0"], truncs["robot_0"]
        if term or trunc:
            break
    return np.array(rewards), np.array(observations), info_rows, (term, trunc)


def random_rollout(env, steps, seed=0):
    torch.manual_seed(seed)
    return env.rollout(steps, break_when_any_done=True)


# -- robot mode ------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["velocity", "goal"])
def test_robot_face_specs_and_root_keys(mode):
    env = make_torchrl_env(SHORT, robot_action=mode)
    check_env_specs(env, seed=0)
    td = random_rollout(env, 5)
    n_obs = env.gym_env.observation_space.shape[0]
    assert td["observation"].shape == (5, n_obs) and td["observation"].dtype == torch.float32
    assert td["action"].shape == (5, 2)
    assert td["next", "reward"].shape == (5, 1)
    for key in ("done", "terminated", "truncated"):
        assert td["next", key].shape == (5, 1) and td["next", key].dtype == torch.bool
    assert set(td["next", "info"].keys()) == set(INFO_KEYS)
    assert td["info", "distance"].shape == (5,)


def test_robot_face_equals_the_raw_env_by_hand():
    env = make_torchrl_env(SHORT, seed=7)
    td = random_rollout(env, 100)  # runs to the end of the episode (truncation at 40 steps)
    actions = td["action"].numpy()
    rewards, observations, infos, (term, trunc) = by_hand(SHORT, 7, actions)
    assert len(rewards) == len(td) and (term or trunc)
    np.testing.assert_array_equal(td["next", "reward"].numpy()[:, 0], rewards[:, 0].astype("f4"))
    np.testing.assert_array_equal(td["observation"].numpy(), observations[:-1])
    np.testing.assert_array_equal(td["next", "observation"].numpy(), observations[1:])
    for key in ("distance", "in_front_zone", "step"):
        want = np.array([info[key] for info in infos[1:]], dtype=np.float32)
        np.testing.assert_array_equal(td["next", "info", key].numpy(), want)
    assert bool(td["next", "done"][-1]) and not td["next", "done"][:-1].any()
    assert bool(td["next", "terminated"][-1]) == term
    assert bool(td["next", "truncated"][-1]) == trunc


def test_robot_face_seeding_follows_the_scenario_stream():
    env = make_torchrl_env(SHORT)
    env.set_seed(3)
    first = env.reset()["observation"].numpy()
    second = env.reset()["observation"].numpy()  # unseeded: the stream of seed 3 goes on
    raw = parallel_env(SHORT)
    np.testing.assert_array_equal(first, raw.reset(seed=3)[0]["robot_0"])
    np.testing.assert_array_equal(second, raw.reset()[0]["robot_0"])
    env.set_seed(3)
    np.testing.assert_array_equal(env.reset()["observation"].numpy(), first)


class Wanderer:
    """A person policy that is not the scripted one: a slow, seeded random walk."""

    privileged = False

    def __init__(self):
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)

    def act(self, observation, env=None):
        return np.array([0.5, self.rng.uniform(-0.5, 0.5)], dtype=np.float32)


def test_robot_face_with_another_person():
    env = make_torchrl_env(SHORT, person=Wanderer(), seed=5)
    td = random_rollout(env, 25, seed=1)
    rewards, *_ = by_hand(SHORT, 5, td["action"].numpy(), person=Wanderer())
    np.testing.assert_array_equal(td["next", "reward"].numpy()[:, 0], rewards[:, 0].astype("f4"))
    scripted, *_ = by_hand(SHORT, 5, td["action"].numpy())
    assert not np.array_equal(scripted, rewards)  # the person policy did matter


class Recorder(ScriptedHuman):
    """The scripted person, keeping every observation it is handed."""

    def reset(self, seed=None):
        self.seen = []
        return super().reset(seed=seed)

    def act(self, observation, env=None):
        self.seen.append(np.array(observation))
        return super().act(observation, env)


@pytest.mark.parametrize("repeat", [1, 3])
def test_robot_face_hands_out_what_the_person_acts_on(repeat):
    """``human_observation=True``: each output holds the observation the person acts on
    next (at every step of a held action the person acts; the output is the last step's),
    of human_layout's size; without it, the key is absent."""
    from fa_marl.envs.observation import human_layout

    check_env_specs(make_torchrl_env(SHORT, action_repeat=repeat, human_observation=True))
    person = Recorder(SHORT)
    env = make_torchrl_env(
        SHORT, person=person, seed=4, action_repeat=repeat, human_observation=True
    )
    td = random_rollout(env, 8)
    seen = np.stack(person.seen)
    assert td["human_observation"].shape == (8, human_layout(SHORT).size)
    np.testing.assert_array_equal(td["human_observation"].numpy(), seen[::repeat])
    np.testing.assert_array_equal(
        td["next", "human_observation"][:-1].numpy(), seen[repeat::repeat]
    )
    assert "human_observation" not in make_torchrl_env(SHORT, seed=4).reset()
    with pytest.raises(ValueError, match="human_observation is for mode='robot' only"):
        make_torchrl_env(SHORT, mode="multi", human_observation=True)


def test_robot_face_in_a_collector():
    from torchrl.collectors import Collector

    env = make_torchrl_env(SHORT, seed=0)
    collector = Collector(env, None, frames_per_batch=30, total_frames=60)
    batches = list(collector)
    collector.shutdown()
    assert [b.numel() for b in batches] == [30, 30]
    assert batches[1]["next", "done"].any()  # the 40-step episode ended inside batch 2


def test_bad_arguments():
    with pytest.raises(ValueError, match="mode must be one of"):
        make_torchrl_env(SHORT, mode="both")
    with pytest.raises(ValueError, match="person is used in mode='robot' only"):
        make_torchrl_env(SHORT, mode="multi", person=Wanderer())


def test_importing_envs_does_not_import_torchrl():
    code = "import sys, fa_marl.envs; sys.exit('torchrl' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0


# -- multi mode ------------------------------------------------------------------------
def test_multi_face_specs_and_groups():
    env = make_torchrl_env(SHORT, mode="multi")
    assert set(env.group_map) == {"robot", "human"}
    check_env_specs(env, seed=0)
    td = env.rollout(5)
    assert td["robot", "observation"].shape[:2] == (5, 1)
    assert td["next", "human", "reward"].shape == (5, 1, 1)
    assert td["next", "robot", "info", "distance"].shape == (5, 1)


def test_multi_face_with_state():
    from fa_marl.envs.torchrl_face import multi_agent_env

    env = multi_agent_env(SHORT, return_state=True)
    check_env_specs(env, seed=0)
    assert env.rollout(3)["state"].shape[0] == 3


def docstring_example() -> str:
    """The multi-agent example of the module docstring (the README shows it)."""
    import fa_marl.envs.torchrl_face as face

    doc = inspect.getdoc(face)
    start = doc.index("Drive it with the scripted person like this::") + len("like this::")
    block = []
    for line in doc[start:].splitlines()[1:]:
        if line.strip() and not line.startswith("        "):
            break
        block.append(line)
    return textwrap.dedent("\n".join(block))


def test_multi_face_docstring_example_runs_and_equals_the_raw_env():
    code = docstring_example()
    assert "scripted_human_module" in code and "env.rollout(" in code
    scope: dict = {}
    torch.manual_seed(0)
    exec(compile(code, "torchrl_face docstring", "exec"), scope)
    rollout, config = scope["rollout"], scope["config"]
    robot_actions = rollout["robot", "action"][:, 0].numpy()
    rewards, observations, _, (term, trunc) = by_hand(config, 0, robot_actions)
    assert len(rewards) == len(rollout)
    np.testing.assert_array_equal(
        rollout["next", "robot", "reward"][:, 0, 0].numpy(), rewards[:, 0].astype("f4")
    )
    np.testing.assert_array_equal(
        rollout["next", "human", "reward"][:, 0, 0].numpy(), rewards[:, 1].astype("f4")
    )
    np.testing.assert_array_equal(rollout["robot", "observation"][:, 0].numpy(), observations[:-1])
    assert bool(rollout["next", "done"][-1].all()) == (term or trunc)


def test_multi_face_human_actions_are_the_scripted_persons():
    env = make_torchrl_env(SHORT, mode="multi", seed=2)
    person = ScriptedHuman(SHORT)
    human = scripted_human_module(person)

    def policy(td):
        td["robot", "action"] = torch.zeros(1, 2)
        return human(td)

    td = env.rollout(6, policy)
    for t in range(6):
        want = person.act(td["human", "observation"][t, 0].numpy())
        np.testing.assert_allclose(td["human", "action"][t, 0].numpy(), want, rtol=0, atol=1e-7)


def test_scripted_human_module_refuses_privileged_people():
    class Peeker(Wanderer):
        privileged = True

    with pytest.raises(ValueError, match="privileged"):
        scripted_human_module(Peeker())


# -- found by mutation testing (docs/mutation/triage.md) ---------------------------------
@pytest.mark.parametrize("mode", ["robot", "multi"])
def test_faces_on_a_device_other_than_the_default(mode):
    """``cpu:0`` is not ``cpu`` to TorchRL's specs: every spec, the info ones included,
    must be on the device asked for (the robot face's info specs once were not)."""
    env = make_torchrl_env(SHORT, mode=mode, device="cpu:0")
    assert env.device == torch.device("cpu:0")
    check_env_specs(env, seed=0)


def test_robot_face_defaults():
    from fa_marl.envs.torchrl_face import RobotTorchRLEnv

    env = RobotTorchRLEnv(SHORT)
    assert env.device == torch.device("cpu")
    assert env.gym_env is env._robot_env  # no action repeat by default
    env.close()
    assert env.is_closed


def test_multi_face_defaults_and_its_warning_filter():
    """No global state, no masks, and TorchRL's "tested with PettingZoo 1.24.3" warning
    kept out (the installed PettingZoo is newer)."""
    import warnings

    from fa_marl.envs.torchrl_face import multi_agent_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = multi_agent_env(SHORT)
    assert not [w for w in caught if "PettingZoo" in str(w.message)]
    td = env.reset()
    keys = {key if isinstance(key, str) else "/".join(key) for key in td.keys(True, True)}
    assert "state" not in keys
    assert not [key for key in keys if key.endswith("mask")]


def test_an_explicit_reset_seed_wins_over_set_seed():
    env = make_torchrl_env(SHORT, mode="multi", seed=5)
    observation = env.reset(seed=9)["robot", "observation"][0].numpy()
    np.testing.assert_array_equal(observation, parallel_env(SHORT).reset(seed=9)[0]["robot_0"])


class Plain:
    """A person policy without a ``privileged`` attribute: walks straight."""

    def act(self, observation):
        return [0.5, 0.0]


def test_scripted_human_module_on_a_batch_of_steps_and_a_plain_person():
    module = scripted_human_module(Plain())
    observations = torch.zeros(3, 1, 80)
    td = module(TensorDict({("human", "observation"): observations}, batch_size=[3]))
    action = td["human", "action"]
    assert action.shape == (3, 1, 2) and action.dtype == torch.float32
    np.testing.assert_array_equal(action.numpy(), np.tile([0.5, 0.0], (3, 1, 1)))


def test_overrides_and_the_action_spec():
    env = make_torchrl_env(SHORT, robot_action="goal")
    assert env.config == SHORT.replace(robot_action="goal")
    np.testing.assert_array_equal(env.action_spec.space.low.numpy(), [-1.0, -1.0])
    np.testing.assert_array_equal(env.action_spec.space.high.numpy(), [1.0, 1.0])
    for key in ("done", "terminated", "truncated"):
        assert env.full_done_spec[key].space.n == 2


def test_the_first_reset_without_a_seed_draws_an_unseeded_scenario():
    from fa_marl.envs.torchrl_face import RobotTorchRLEnv

    env = RobotTorchRLEnv(SHORT)
    td = env.reset()
    assert td["observation"].shape == env.observation_spec["observation"].shape


@pytest.mark.parametrize("repeat", [2, 3])
def test_action_repeat_holds_each_action_and_sums_the_rewards(repeat):
    env = make_torchrl_env(SHORT, seed=4, action_repeat=repeat)
    td = random_rollout(env, 5, seed=2)
    held = np.repeat(td["action"].numpy(), repeat, axis=0)
    rewards, *_ = by_hand(SHORT, 4, held)
    per_decision = rewards[: 5 * repeat, 0].reshape(5, repeat).sum(1)
    np.testing.assert_allclose(td["next", "reward"].numpy()[:, 0], per_decision, rtol=1e-6)
    assert td["next", "info", "step"].numpy().tolist() == [repeat * (t + 1) for t in range(5)]


def test_the_faces_errors_in_full():
    def whole(message):
        return f"^{re.escape(message)}$"

    with pytest.raises(ValueError, match=whole("action_repeat is for mode='robot' only")):
        make_torchrl_env(SHORT, mode="multi", action_repeat=2)
    person_message = (
        "person is used in mode='robot' only: in mode='multi' the human group is an agent of "
        "the env (drive it with scripted_human_module, or learn it)"
    )
    with pytest.raises(ValueError, match=whole(person_message)):
        make_torchrl_env(SHORT, mode="multi", person=Wanderer())

    class Peeker(Wanderer):
        privileged = True

    privileged = "a privileged person policy needs the live env; use mode='robot'"
    with pytest.raises(ValueError, match=whole(privileged)):
        scripted_human_module(Peeker())
