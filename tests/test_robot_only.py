"""The single-agent Gymnasium face (``RobotOnlyEnv``) and ``ActionRepeat``, against the
parallel env driven by hand with the same actions (the person's action computed here from
its own observation), and on hand-built reward sequences."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

from fa_marl.config import EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.envs.robot_only import ActionRepeat, RobotOnlyEnv
from fa_marl.envs.scenario import generate_scenario

CONFIG = EnvConfig(max_steps=30)


class RecordingPerson:
    """Walks straight at half speed; records what it was given."""

    privileged = False

    def __init__(self) -> None:
        self.seeds, self.observations, self.envs = [], [], []

    def reset(self, seed=None) -> None:
        self.seeds.append(seed)

    def act(self, observation, env=None) -> np.ndarray:
        self.observations.append(observation.copy())
        self.envs.append(env)
        return np.array([0.5, 0.0])


def test_the_robot_face_is_the_parallel_env_with_the_scripted_person_inside():
    face = RobotOnlyEnv(CONFIG)
    parallel, person = FollowAheadEnv(CONFIG), ScriptedHuman(CONFIG)
    observation, info = face.reset(seed=7)
    expected, infos = parallel.reset(seed=7)
    np.testing.assert_array_equal(observation, expected[ROBOT_AGENT])
    assert info == infos[ROBOT_AGENT]
    human_observation = expected[HUMAN_AGENT]
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-1, 1, 2)
        got = face.step(action)
        out = parallel.step({ROBOT_AGENT: action, HUMAN_AGENT: person(human_observation)})
        human_observation = out[0][HUMAN_AGENT]
        np.testing.assert_array_equal(got[0], out[0][ROBOT_AGENT])
        assert type(got[1]) is float and got[1] == out[1][ROBOT_AGENT]
        assert (got[2], got[3]) == (out[2][ROBOT_AGENT], out[3][ROBOT_AGENT])
        assert got[4] == out[4][ROBOT_AGENT]
        if got[2] or got[3]:
            break
    assert got[3]  # the 30-step limit, reached on this seed
    assert face.observation_space == parallel.observation_space(ROBOT_AGENT)
    assert face.action_space == parallel.action_space(ROBOT_AGENT)


def test_the_person_is_reset_with_the_seed_and_reads_its_own_observation():
    person = RecordingPerson()
    face = RobotOnlyEnv(CONFIG, person=person)
    parallel = FollowAheadEnv(CONFIG)
    face.reset(seed=3)
    expected, _ = parallel.reset(seed=3)
    face.step(np.zeros(2))
    after, *_ = parallel.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.array([0.5, 0.0])})
    face.step(np.zeros(2))
    assert person.seeds == [3]
    np.testing.assert_array_equal(person.observations[0], expected[HUMAN_AGENT])
    np.testing.assert_array_equal(person.observations[1], after[HUMAN_AGENT])
    assert person.envs == [None, None]  # not privileged: no env


def test_a_privileged_person_gets_the_parallel_env():
    person = RecordingPerson()
    person.privileged = True
    face = RobotOnlyEnv(CONFIG, person=person)
    face.reset(seed=0)
    face.step(np.zeros(2))
    assert person.envs == [face.parallel]


class PlainPerson:
    """A person policy without a ``privileged`` attribute: stands still."""

    def __init__(self) -> None:
        self.envs = []

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation, env=None) -> np.ndarray:
        self.envs.append(env)
        return np.zeros(2)


def test_a_person_without_the_privileged_flag_is_not_privileged():
    person = PlainPerson()
    face = RobotOnlyEnv(CONFIG, person=person)
    face.reset(seed=0)
    face.step(np.zeros(2))
    assert person.envs == [None]


def test_render_mode_seed_and_options_reach_the_parallel_env():
    face = RobotOnlyEnv(CONFIG, render_mode="rgb_array")
    assert face.render_mode == face.parallel.render_mode == "rgb_array"
    scenario = generate_scenario(CONFIG, 123)
    face.reset(seed=4, options={"scenario": scenario})
    assert face.parallel.scenario is scenario
    # gymnasium's own generator, seeded as Env.reset(seed=4) seeds it
    assert face.np_random.random() == seeding.np_random(4)[0].random()


def test_the_registered_id_makes_the_face():
    env = gym.make("fa_marl/FollowAheadRobot-v0", config=CONFIG)
    assert isinstance(env.unwrapped, RobotOnlyEnv)
    assert env.unwrapped.config == CONFIG
    env.close()


class Scripted(gym.Env):
    """Rewards 1, 2, 3, ...; the episode ends after ``length`` steps."""

    observation_space = gym.spaces.Box(-1, 1, (1,))
    action_space = gym.spaces.Box(-1, 1, (1,))

    def __init__(self, length: int) -> None:
        self.length, self.t, self.actions = length, 0, []

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        self.actions.append(float(action[0]))
        done = self.t >= self.length
        return np.full(1, self.t, np.float32), float(self.t), done, False, {"step": self.t}


def test_action_repeat_sums_the_rewards_and_returns_the_last_step():
    env = ActionRepeat(Scripted(length=10), repeat=3)
    env.reset()
    observation, reward, terminated, truncated, info = env.step(np.array([0.25]))
    assert reward == 1 + 2 + 3
    assert observation[0] == 3 and info == {"step": 3}
    assert not terminated and not truncated
    assert env.env.actions == [0.25] * 3


def test_action_repeat_stops_at_the_episodes_end():
    env = ActionRepeat(Scripted(length=4), repeat=3)
    env.reset()
    env.step(np.zeros(1))
    observation, reward, terminated, _, info = env.step(np.zeros(1))
    assert terminated and reward == 4 and info == {"step": 4}  # one step, not three
    assert len(env.env.actions) == 4


def test_action_repeat_of_one_is_the_env_itself():
    env = ActionRepeat(Scripted(length=4), repeat=1)
    env.reset()
    assert env.step(np.zeros(1))[1:] == (1.0, False, False, {"step": 1})


@pytest.mark.parametrize("repeat", [0, -1])
def test_action_repeat_below_one_is_refused(repeat):
    with pytest.raises(ValueError, match=f"repeat must be >= 1, got {repeat}"):
        ActionRepeat(Scripted(length=4), repeat)
