"""One evaluated episode (``run_episode``) against the same episode stepped by hand in a
second env with the actions the policies chose, and ``end_reason`` on hand-built last infos.
Fast on purpose: the module's mutation selection."""

from __future__ import annotations

import numpy as np
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.envs.scenario import ROUTE_STEP
from fa_marl.evaluation.episodes import END_REASONS, end_reason, run_episode
from fa_marl.evaluation.suite import get_suite, scenario_digest, suite_scenario


class Recorder:
    """A robot policy (or person) that turns gently, records what it was given, and reads
    its observation (so a policy handed something else acts differently)."""

    action_mode = "velocity"

    def __init__(self, privileged: bool, gain: float = 0.3):
        self.privileged = privileged
        self.gain = gain
        self.seeds, self.envs, self.actions = [], [], []

    def reset(self, seed=None):
        self.seeds.append(seed)

    def act(self, observation, env=None):
        self.envs.append(env)
        action = np.array([0.5, self.gain * float(np.tanh(observation[:3].sum()))])
        self.actions.append(action)
        return action


class Unmarked:
    """A robot policy with no ``privileged`` attribute at all."""

    action_mode = "velocity"

    def __init__(self):
        self.envs = []

    def reset(self, seed=None):
        pass

    def act(self, observation, env=None):
        self.envs.append(env)
        return np.zeros(2)


def _episode(privileged=False, person=None, max_steps=60, spec_index=4):
    spec = get_suite("smoke").episodes[spec_index]
    config, scenario = suite_scenario(spec, EnvConfig(max_steps=max_steps))
    env = FollowAheadEnv(config)
    policy = Recorder(privileged)
    frames = []
    result = run_episode(env, policy, scenario, spec, person, on_step=frames.append)
    return spec, config, scenario, env, policy, frames, result


def _replay(config, scenario, seed, robot_actions, human_actions):
    """The same episode stepped by hand: rewards, infos, flags and poses per step."""
    env = FollowAheadEnv(config)
    env.reset(seed=seed, options={"scenario": scenario})
    poses, rewards, infos, terminated = [env.world.poses()], [], [], False
    for robot, human in zip(robot_actions, human_actions, strict=True):
        _, reward, terms, _, info = env.step({ROBOT_AGENT: robot, HUMAN_AGENT: human})
        rewards.append(reward[ROBOT_AGENT])
        infos.append(info[ROBOT_AGENT])
        terminated = terms[ROBOT_AGENT]
        poses.append(env.world.poses())
    assert not env.agents  # the replay ends where the episode did
    return np.array(poses), rewards, infos, terminated


def test_an_episode_is_the_env_stepped_with_the_policies_actions():
    person = Recorder(privileged=False, gain=-0.2)
    spec, config, scenario, env, policy, frames, result = _episode(person=person)
    assert policy.seeds == [spec.seed] and person.seeds == [spec.seed]
    steps = len(policy.actions)
    assert steps == len(person.actions) == len(result.trace.reward) > 0
    poses, rewards, infos, terminated = _replay(
        config, scenario, spec.seed, policy.actions, person.actions
    )
    np.testing.assert_array_equal(result.robot_poses, poses[:, 0])
    np.testing.assert_array_equal(result.person_poses, poses[:, 1])
    np.testing.assert_array_equal(result.robot_poses[0], scenario.robot_start)  # the given one
    trace = result.trace
    np.testing.assert_array_equal(trace.reward, rewards)
    for column, key in (
        ("distance", "distance"),
        ("bearing_deg", "bearing_deg"),
        ("obstacle_collision", "robot_obstacle_collision"),
        ("person_collision", "person_collision"),
        ("lost", "lost"),
        ("clearance", "robot_clearance"),
    ):
        np.testing.assert_array_equal(getattr(trace, column), [i[key] for i in infos], column)
    assert (trace.route, trace.density, trace.episode_id) == (
        spec.route_type,
        spec.density,
        spec.index,
    )
    assert trace.best_distance == config.best_distance
    assert result.end_reason == end_reason(infos[-1], terminated, config)
    assert result.scenario_digest == scenario_digest(scenario)
    assert result.n_obstacles == len(scenario.circles) + len(scenario.boxes) == 4
    assert result.route_length == pytest.approx((len(scenario.route) - 1) * ROUTE_STEP)
    assert result.route_length == pytest.approx(15.0, abs=ROUTE_STEP)
    hits = any(i["person_obstacle_collision"] for i in infos)
    assert result.person_obstacle_collision is hits
    assert len(frames) == steps + 1 and all(f is env for f in frames)  # reset, then each step
    assert result.spec is spec and result.index == spec.index


def test_only_privileged_players_get_the_env():
    _, _, _, env, policy, _, _ = _episode(privileged=True, max_steps=5)
    assert policy.envs and all(e is env for e in policy.envs)
    _, _, _, _, policy, _, _ = _episode(privileged=False, max_steps=5)
    assert policy.envs and all(e is None for e in policy.envs)
    for privileged in (True, False):
        person = Recorder(privileged)
        _, _, _, env, _, _, _ = _episode(person=person, max_steps=5)
        assert all(e is (env if privileged else None) for e in person.envs)
    plain = Unmarked()  # a policy without the attribute is not privileged
    spec = get_suite("smoke").episodes[0]
    config, scenario = suite_scenario(spec, EnvConfig(max_steps=3))
    run_episode(FollowAheadEnv(config), plain, scenario, spec, None)
    assert plain.envs == [None] * 3


def test_the_default_person_is_the_scripted_one():
    spec, config, scenario, _, policy, _, result = _episode(person=None, max_steps=40)
    person = ScriptedHuman(config)
    person.reset(seed=spec.seed)
    env = FollowAheadEnv(config)
    observations, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
    human_actions = []
    for robot in policy.actions:
        human = person.act(observations[HUMAN_AGENT])
        human_actions.append(human)
        observations, *_ = env.step({ROBOT_AGENT: robot, HUMAN_AGENT: human})
    poses, *_ = _replay(config, scenario, spec.seed, policy.actions, human_actions)
    np.testing.assert_array_equal(result.person_poses, poses[:, 1])


def test_a_time_limit_and_a_collision_are_told_apart():
    *_, result = _episode(max_steps=20)
    assert result.end_reason == "time_limit" and len(result.trace.reward) == 20
    # driving straight on in a dense scene until something ends it
    spec = get_suite("smoke").episodes[2]
    config, scenario = suite_scenario(spec, EnvConfig(max_steps=400))
    env = FollowAheadEnv(config)

    class Reckless(Recorder):
        def act(self, observation, env=None):
            return np.array([1.0, 0.6])

    result = run_episode(env, Reckless(False), scenario, spec, None)
    assert result.end_reason in END_REASONS and result.end_reason != "time_limit"
    assert len(result.trace.reward) < 400


def _info(**flags):
    base = {"robot_obstacle_collision": 0.0, "person_collision": 0.0, "lost": 0.0, "step": 10.0}
    return {**base, **flags}


def test_end_reasons_by_hand():
    config = EnvConfig(max_steps=100)
    both = _info(robot_obstacle_collision=1.0, person_collision=1.0)
    assert end_reason(both, True, config) == "obstacle_collision"  # the obstacle first
    assert end_reason(_info(person_collision=1.0), True, config) == "person_collision"
    assert end_reason(_info(lost=1.0), True, config) == "lost"
    assert end_reason(_info(step=100.0), False, config) == "time_limit"  # exactly the limit
    assert end_reason(_info(step=99.0), False, config) == "route_end"
    assert end_reason(_info(step=100.0, person_collision=1.0), False, config) == "time_limit"
    assert END_REASONS == (
        "obstacle_collision",
        "person_collision",
        "lost",
        "route_end",
        "time_limit",
    )


def test_a_person_that_walks_into_things_is_recorded_and_unmarked_people_get_no_env():
    class Straight(Recorder):
        def act(self, observation, env=None):
            self.envs.append(env)
            self.actions.append(np.array([1.0, 0.0]))
            return self.actions[-1]

    spec = get_suite("smoke").episodes[2]  # dense
    config, scenario = suite_scenario(
        spec, EnvConfig(max_steps=300, best_distance=1.2, terminate_on_lost=False)
    )
    person = Straight(False)
    policy = Recorder(False)
    result = run_episode(FollowAheadEnv(config), policy, scenario, spec, person)
    _, _, infos, _ = _replay(config, scenario, spec.seed, policy.actions, person.actions)
    flags = [bool(i["person_obstacle_collision"]) for i in infos]
    assert any(flags) and not flags[0]  # it walks into something, later
    assert result.person_obstacle_collision is True
    assert result.trace.best_distance == 1.2  # the env's, not a default
    unmarked = Unmarked()
    run_episode(FollowAheadEnv(config), Recorder(False), scenario, spec, unmarked)
    assert unmarked.envs and all(e is None for e in unmarked.envs)
