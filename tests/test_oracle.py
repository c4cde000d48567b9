"""The oracle between its replans and at its edges: every step's goal from the rollout made at
the last replan (the person's pose ``k + j`` steps after it, in the current frame), a goal
offset to the side, one rollout per ``replan_every`` steps, the rollout's length, the
future padded after the episode's end, the live env's renderer left uncopied, and each
refusal in full. The expected futures are rolled out here with snapshots of the env."""

from __future__ import annotations

import copy
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest

from fa_marl.algos import oracle as oracle_module
from fa_marl.algos.oracle import OraclePolicy, simulated_person_future
from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ScriptedHuman, parallel_env
from tests.contract_helpers import in_person_frame

CONFIG = EnvConfig(
    robot_action="goal", scenario=ScenarioConfig(n_obstacles=(3, 3), route_type="left_curve")
)


def person_poses_ahead(env, human_obs, steps, robot_action):
    """The person's poses (steps + 1, 3) from now with the robot holding ``robot_action`` and
    the scripted person walking; the env is restored after."""
    snap, human = env.get_state(), ScriptedHuman(env.config)
    poses = [env.world.poses()[1].copy()]
    for _ in range(steps):
        observations, *_ = env.step({ROBOT_AGENT: robot_action, HUMAN_AGENT: human(human_obs)})
        human_obs = observations[HUMAN_AGENT]
        poses.append(env.world.poses()[1].copy())
    env.set_state(snap)
    return np.array(poses)


def goal_action(future, person_now, ahead, left, goal_range=5.0):
    c, s = math.cos(future[2]), math.sin(future[2])
    goal_world = (future[0] + ahead * c - left * s, future[1] + ahead * s + left * c)
    return np.clip(np.array(in_person_frame(goal_world, person_now)) / goal_range, -1.0, 1.0)


def counting_rollouts(monkeypatch):
    calls = []

    def counted(env, steps, robot_action, human=None):
        calls.append((env.steps, steps))
        return simulated_person_future(env, steps, robot_action, human)

    monkeypatch.setattr(oracle_module, "simulated_person_future", counted)
    return calls


def test_every_steps_goal_comes_from_the_last_replans_rollout(monkeypatch):
    calls = counting_rollouts(monkeypatch)
    ahead, left, lookahead, every = 1.2, 0.4, 0.6, 5
    k = 6
    oracle = OraclePolicy(CONFIG, lookahead=lookahead, ahead=ahead, left=left, replan_every=every)
    oracle.reset(seed=4)
    env = parallel_env(CONFIG)
    observations, _ = env.reset(seed=4)
    human = ScriptedHuman(CONFIG)
    held = np.array([ahead, left]) / CONFIG.goal_range  # the rollout's robot
    plan, sideways = None, 0.0
    for step in range(40):
        if step % every == 0:
            plan = person_poses_ahead(env, observations[HUMAN_AGENT], k + every - 1, held)
        person_now = env.world.poses()[1].copy()
        action = oracle.act(observations[ROBOT_AGENT], env)
        future = plan[k + step % every]
        expected = goal_action(future, person_now, ahead, left)
        np.testing.assert_allclose(action, expected, rtol=0, atol=1e-9)
        without_left = goal_action(future, person_now, ahead, 0.0)
        sideways = max(sideways, float(np.abs(expected - without_left).max()))
        observations, *_ = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
        assert env.agents
    assert sideways > 0.07  # the left offset moved the goal
    assert calls == [(step, k + every - 1) for step in range(0, 40, every)]


def test_a_rollout_holds_one_pose_per_step_it_serves():
    oracle = OraclePolicy(CONFIG, lookahead=0.5, replan_every=3)
    env = parallel_env(CONFIG)
    observations, _ = env.reset(seed=1)
    plan = oracle._rollout(env)
    expected = person_poses_ahead(env, observations[HUMAN_AGENT], 5 + 2, oracle._heuristic)
    np.testing.assert_array_equal(plan, expected[5:])
    assert plan.shape == (3, 3)


def test_asking_twice_in_one_step_uses_the_same_rollout(monkeypatch):
    calls = counting_rollouts(monkeypatch)
    oracle = OraclePolicy(CONFIG, lookahead=0.3, replan_every=4)  # never reset: new
    env = parallel_env(CONFIG)
    observations, _ = env.reset(seed=2)
    first = oracle.act(observations[ROBOT_AGENT], env)
    np.testing.assert_array_equal(oracle.act(observations[ROBOT_AGENT], env), first)
    assert calls == [(0, 6)]


def test_the_defaults_are_one_second_ahead_replanned_every_half_second():
    oracle = OraclePolicy(CONFIG)
    assert (oracle.lookahead, oracle.k, oracle.replan_every) == (1.0, 10, 5)
    assert (oracle.ahead, oracle.left) == (1.5, 0.0)
    assert OraclePolicy(CONFIG.replace(best_distance=1.2), lookahead=0.5).ahead == 1.2


def test_a_new_episode_replans_at_once(monkeypatch):
    calls = counting_rollouts(monkeypatch)
    oracle = OraclePolicy(CONFIG, lookahead=0.3, replan_every=5)
    env = parallel_env(CONFIG)
    for seed in (1, 2):
        observations, _ = env.reset(seed=seed)
        oracle.reset(seed=seed)
        for _ in range(3):
            action = oracle.act(observations[ROBOT_AGENT], env)
            observations, *_ = env.step({ROBOT_AGENT: action, HUMAN_AGENT: np.zeros(2)})
    assert calls == [(0, 7), (0, 7)]


def test_goals_beyond_the_goal_range_are_clipped_to_the_box():
    oracle = OraclePolicy(CONFIG, lookahead=0.2, ahead=7.0, left=-6.0, replan_every=1)
    env = parallel_env(CONFIG)
    observations, _ = env.reset(seed=0)
    action = oracle.act(observations[ROBOT_AGENT], env)
    assert action.max() == 1.0 and action.min() == -1.0


def test_the_future_after_the_episodes_end_repeats_its_last_pose():
    config = CONFIG.replace(max_steps=12)
    env = parallel_env(config)
    observations, _ = env.reset(seed=3)
    human = ScriptedHuman(config)
    for _ in range(8):
        observations, *_ = env.step(
            {ROBOT_AGENT: np.array([0.3, 0.0]), HUMAN_AGENT: human(observations[HUMAN_AGENT])}
        )
    held = np.array([0.3, 0.0])
    poses = simulated_person_future(env, 10, held)  # the episode ends 4 steps in
    walked = person_poses_ahead(env, observations[HUMAN_AGENT], 4, held)
    assert poses.shape == (11, 3)
    np.testing.assert_array_equal(poses[:5], walked)
    np.testing.assert_array_equal(poses[5:], np.repeat(walked[-1:], 6, axis=0))
    assert np.abs(walked[-1] - walked[-2]).max() > 1e-3  # the person was still walking


def test_the_default_walker_is_the_scripted_person():
    env = parallel_env(CONFIG)
    observations, _ = env.reset(seed=5)
    held = np.array([0.3, 0.0])
    default = simulated_person_future(env, 15, held)
    np.testing.assert_array_equal(
        default, person_poses_ahead(env, observations[HUMAN_AGENT], 15, held)
    )
    still = simulated_person_future(env, 15, held, human=lambda obs: np.zeros(2))
    assert np.abs(default[-1, :2] - still[-1, :2]).max() > 0.2


class NotCopyable:
    """A stand-in for the live env's renderer (a window or a figure)."""

    def __deepcopy__(self, memo):
        raise AssertionError("the renderer was copied")


def test_the_live_renderer_is_not_copied_and_the_copy_does_not_render(monkeypatch):
    env = parallel_env(CONFIG)
    env.reset(seed=0)
    renderer = NotCopyable()
    env._renderer, env.render_mode = renderer, "human"
    copies = []

    def spy(obj, memo=None):
        copies.append(copy.deepcopy(obj, memo))
        return copies[-1]

    monkeypatch.setattr(oracle_module, "copy", SimpleNamespace(deepcopy=spy))
    monkeypatch.setattr(type(env), "render", lambda self: pytest.fail("the rollout rendered"))
    poses = simulated_person_future(env, 3, np.array([0.3, 0.0]))
    assert poses.shape == (4, 3)
    (sim,) = copies
    assert sim._renderer is None and sim.render_mode is None
    assert env._renderer is renderer and env.render_mode == "human"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lookahead": -0.1}, "lookahead must be a finite number of seconds >= 0, got -0.1"),
        ({"lookahead": math.nan}, "lookahead must be a finite number of seconds >= 0, got nan"),
        ({"lookahead": math.inf}, "lookahead must be a finite number of seconds >= 0, got inf"),
        ({"replan_every": 0}, "replan_every must be an integer >= 1, got 0"),
        ({"replan_every": 2.5}, "replan_every must be an integer >= 1, got 2.5"),
    ],
)
def test_bad_arguments_are_refused_in_full(kwargs, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        OraclePolicy(CONFIG, **kwargs)


def test_the_rollout_length_follows_the_lookahead():
    assert OraclePolicy(CONFIG, lookahead=0.64).k == 6
    assert OraclePolicy(CONFIG, lookahead=0.66).k == 7
    assert OraclePolicy(CONFIG.replace(dt=0.05, history_dt=0.1), lookahead=1.0).k == 20
    assert OraclePolicy(CONFIG, replan_every=3.0).replan_every == 3


@pytest.mark.parametrize("kind", ["none", "no world", "not reset"])
def test_act_needs_the_live_reset_env(kind):
    env = {"none": None, "no world": object(), "not reset": parallel_env(CONFIG)}[kind]
    oracle = OraclePolicy(CONFIG)
    message = "the oracle is privileged: act() needs the live, reset env"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        oracle.act(np.zeros(111), env)


class TurningPerson:
    """A person with a memory: it walks at 0.8 of its top speed and turns left for its first
    12 steps, right after them (a step counter), whatever it sees."""

    privileged = False

    def __init__(self):
        self.n = 0

    def reset(self, seed=None):
        self.n = 0

    def act(self, observation, env=None):
        self.n += 1
        return np.array([0.8, 0.6 if self.n <= 12 else -0.6], dtype=np.float32)


def walk_live(env, person, steps, robot_action):
    """The live episode's person poses (steps + 1, 3) from now, stepping the env itself."""
    poses = [env.world.poses()[1].copy()]
    observations = env._observations(env.world.poses())
    for _ in range(steps):
        actions = {ROBOT_AGENT: robot_action, HUMAN_AGENT: person.act(observations[HUMAN_AGENT])}
        observations, *_ = env.step(actions)
        poses.append(env.world.poses()[1].copy())
    return np.array(poses)


def test_the_future_is_the_live_persons_and_the_live_person_is_not_advanced():
    """With the live person handed over, the rollout is the live episode's own future (the
    live env stepped afterwards with the same person gives the same poses), the person's
    memory included: the rollout walks a copy, so the live person's counter has not moved.
    The scripted walker's future is another one."""
    env = parallel_env(CONFIG)
    env.reset(seed=4)
    person, held = TurningPerson(), np.array([0.3, 0.0])
    walk_live(env, person, 8, held)
    assert person.n == 8
    future = simulated_person_future(env, 10, held, person)
    assert person.n == 8
    scripted = simulated_person_future(env, 10, held)
    real = walk_live(env, person, 10, held)
    np.testing.assert_array_equal(future, real)
    assert np.abs(scripted[-1, :2] - real[-1, :2]).max() > 0.05


def test_an_evaluation_hands_the_live_person_to_the_oracles(monkeypatch):
    """run_episode gives a privileged policy with set_person the person who walks (the
    oracle's rollouts then walk it); a policy that is not privileged is not handed it."""
    from fa_marl.algos.mcts.models import PersonForecaster
    from fa_marl.algos.mcts.policy import MCTSPolicy
    from fa_marl.evaluation import episodes
    from fa_marl.evaluation.suite import get_suite, suite_scenario

    spec = get_suite("smoke").episodes[0]
    config, scenario = suite_scenario(spec, CONFIG.replace(max_steps=3))
    seen = []

    class Spy(OraclePolicy):
        def set_person(self, person):
            seen.append(person)
            super().set_person(person)

    class Blind(OraclePolicy):
        privileged = False

        def set_person(self, person):
            pytest.fail("a policy that is not privileged was handed the person")

        def act(self, observation, env=None):
            return np.zeros(2)

    walkers = []

    def recorded(env, steps, robot_action, human=None):
        walkers.append(human)
        return simulated_person_future(env, steps, robot_action, human)

    monkeypatch.setattr(oracle_module, "simulated_person_future", recorded)
    person = TurningPerson()
    spy = Spy(config, replan_every=1)
    episodes.run_episode(parallel_env(config), spy, scenario, spec, person)
    assert seen == [person] and walkers == [person] * 3  # every rollout walks it
    episodes.run_episode(parallel_env(config), Blind(config), scenario, spec, person)
    # the search's oracle forecast walks the person its policy was handed
    mcts = MCTSPolicy.__new__(MCTSPolicy)
    mcts.forecaster = PersonForecaster("oracle", CONFIG)
    mcts.set_person(person)
    env = parallel_env(CONFIG)
    env.reset(seed=2)
    walkers.clear()
    forecast = mcts.forecaster(env, 6)
    assert walkers == [person] and forecast.shape == (7, 3)
