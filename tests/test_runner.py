"""The evaluation runner's setup on hand-built players: what a run records of them
(``Setup.describe``, their labels), the config they run in, and its errors. Worker-count
independence and the CLI are in ``tests/test_evaluation.py`` and
``tests/test_conditions_and_registry.py``."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pytest

import fa_marl.evaluation.runner as runner
from fa_marl.algos.policies import Policy
from fa_marl.algos.registry import PolicyArgumentError
from fa_marl.config import EnvConfig
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import Suite, get_suite

ONE = Suite("one", 1, get_suite("smoke").episodes[:1])


class Still(Policy):
    """Velocity mode: never moves. Local to this module: another test registers the plugin
    classes under names, which would then label them (and their subclasses) by that name."""

    action_mode = "velocity"

    def act(self, observation, env=None):
        return np.zeros(2)


class GoalStill(Still):
    action_mode = "goal"

    def act(self, observation, env=None):
        return np.array([0.3, 0.0])


class Described(Still):
    """A velocity-mode policy whose ``describe`` names its argument."""

    def __init__(self, config, speed: float = 0.0) -> None:
        super().__init__(config)
        self.speed = speed

    def describe(self):
        return {"speed": self.speed}


class NotCallableDescribe(Still):
    describe = {"not": "a method"}


class CallableStill(Still):
    def __call__(self, observation):
        return self.act(observation)


class Named(Still):
    name = "my-name"


class Walker:
    """A person that stands still and describes itself."""

    def __init__(self, config) -> None:
        pass

    def reset(self, seed=None):
        pass

    def act(self, observation, env=None):
        return np.zeros(2)

    def describe(self):
        return {"walker": True}


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_describe_records_both_players_with_their_code_and_arguments():
    setup = Setup(
        Described,
        {"speed": 0.25},
        person=Walker,
        env_overrides={"lidar_rays": 128},
    )
    described = setup.describe()
    assert list(described) == [
        "policy",
        "policy_kwargs",
        "policy_source",
        "policy_description",
        "person",
        "person_kwargs",
        "person_source",
        "person_description",
        "env_overrides",
    ]
    assert described["policy"] == f"{__name__}:Described"
    assert described["policy_kwargs"] == {"speed": 0.25}
    assert described["policy_kwargs"] is not setup.policy_kwargs
    assert described["policy_source"] == {
        "class": f"{__name__}:Described",
        "file": __file__,
        "sha256": _sha256(__file__),
    }
    assert described["policy_description"] == {"speed": 0.25}  # built with its arguments
    assert described["person"] == f"{__name__}:Walker"
    assert described["person_kwargs"] == {}
    assert described["person_source"]["class"] == f"{__name__}:Walker"
    assert described["person_description"] == {"walker": True}
    assert described["env_overrides"] == {"lidar_rays": 128}
    assert described["env_overrides"] is not setup.env_overrides


def test_registered_players_are_described_by_name_with_their_files():
    from fa_marl.algos import policies
    from fa_marl.envs import scripted_human

    described = Setup("heuristic", {"ahead": 1.0}, person_kwargs={"lookahead": 2}).describe()
    assert described["policy"] == "heuristic"
    assert described["policy_source"] == {
        "class": "fa_marl.algos.policies:HeuristicPolicy",
        "file": policies.__file__,
        "sha256": _sha256(policies.__file__),
    }
    assert described["policy_description"] == {}  # the heuristic has no describe()
    assert described["person"] == "scripted"
    assert described["person_kwargs"] == {"lookahead": 2}
    assert described["person_source"] == {
        "class": "fa_marl.envs.scripted_human:ScriptedHuman",
        "file": scripted_human.__file__,
        "sha256": _sha256(scripted_human.__file__),
    }
    assert described["person_description"] == {"lookahead": 2}


def test_a_describe_that_is_not_a_method_gives_an_empty_description():
    assert Setup(NotCallableDescribe).describe()["policy_description"] == {}


def test_labels_name_registered_players_classes_instances_and_factories():
    config = EnvConfig()

    def factory(config):
        return Still(config)

    assert Setup("idle").policy_label == "idle"
    assert Setup(Still).policy_label == f"{__name__}:Still"
    assert Setup(Still(config)).policy_label == f"{__name__}:Still"
    assert Setup(Named).policy_label == "my-name"
    assert Setup(Named(config)).policy_label == "my-name"
    assert factory.__qualname__.endswith("<locals>.factory")
    assert Setup(factory).policy_label == f"{__name__}:{factory.__qualname__}"
    assert Setup("idle", person=Walker).person_label == f"{__name__}:Walker"
    assert Setup("idle").person_label == "scripted"


def test_the_config_takes_the_policys_action_mode_and_the_overrides():
    base = EnvConfig(robot_action="velocity")
    goal = Setup(GoalStill, base_config=base).config()
    assert goal.robot_action == "goal" and goal.replace(robot_action="velocity") == base
    assert Setup(Still, base_config=base).config() is base  # nothing to change
    overridden = Setup(Still, env_overrides={"lidar_rays": 128}).config()
    assert overridden.lidar_rays == 128
    assert overridden.replace(lidar_rays=EnvConfig().lidar_rays) == EnvConfig()

    def factory(config):  # no action_mode: the base config's
        return Still(config)

    assert Setup(factory, base_config=EnvConfig(robot_action="goal")).config().robot_action == (
        "goal"
    )


def test_each_episode_gets_a_deep_copy_of_an_instance():
    class Recording(Still):
        def __init__(self, config):
            super().__init__(config)
            self.steps: list[int] = []  # mutable state: a shallow copy would share it

        def act(self, observation, env=None):
            self.steps.append(1)
            return np.zeros(2)

    policy = Recording(EnvConfig())
    results = evaluate(policy, Suite("two", 1, get_suite("smoke").episodes[:2]), progress=False)
    assert policy.steps == []  # the instance given was never stepped
    assert results[0].metrics["length"] > 0


def test_instances_and_factories_are_described_by_their_own_code():
    config = EnvConfig()

    def factory(config):
        return GoalStill(config)

    factory.action_mode = "goal"
    setup = Setup(factory, base_config=EnvConfig(robot_action="velocity"))
    assert setup.config().robot_action == "goal"  # the factory's own action_mode
    assert setup.describe()["policy_source"]["class"] == f"{__name__}:{factory.__qualname__}"
    instance = Setup(Still(config)).describe()
    assert instance["policy_source"]["class"] == f"{__name__}:Still"
    # a callable instance that acts (as the scripted person is) is labelled by its class
    assert Setup(CallableStill(config)).policy_label == f"{__name__}:CallableStill"


def test_bad_arguments_to_evaluate_name_the_problem():
    with pytest.raises(ValueError, match="^workers must be >= 1, got 0$"):
        evaluate("idle", ONE, workers=0, progress=False)
    with pytest.raises(TypeError, match="^evaluate: pass either a Setup or its fields, not both$"):
        evaluate(Setup("idle"), ONE, progress=False, person="scripted")
    message = "^test_runner:Described has no argument 'sped'; it accepts: speed$"
    with pytest.raises(PolicyArgumentError, match=message.replace("test_runner", __name__)):
        evaluate(Described, ONE, progress=False, policy_kwargs={"sped": 1.0})


def test_source_changes_are_an_error_across_workers_and_a_warning_after_loading(monkeypatch):
    merged, conflicts = {}, set()
    runner._merge_sources(merged, {"/a/x.py": "1", "/a/y.py": "2"}, conflicts)
    runner._merge_sources(merged, {"/a/x.py": "1", "/a/y.py": "3", "/a/z.py": "4"}, conflicts)
    assert merged == {"/a/x.py": "1", "/a/y.py": "2", "/a/z.py": "4"}
    assert conflicts == {"/a/y.py"}

    loaded = runner.loaded_sources()
    some = sorted(loaded)[:2]
    monkeypatch.setattr(
        runner,
        "disk_sources",
        lambda paths: {p: ("changed" if p in some else loaded[p]) for p in paths},
    )
    message = (
        "^fa_marl source files changed on disk since the evaluation's code was loaded \\("
        + ", ".join(sorted(Path(p).name for p in some)).replace(".", "\\.")
        + "\\); the code version recorded for this run may not be the code that ran$"
    )
    with pytest.warns(RuntimeWarning, match=message):
        evaluate("idle", ONE, progress=False)
    monkeypatch.setattr(runner, "disk_sources", lambda paths: {p: loaded[p] for p in paths})
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        evaluate("idle", ONE, progress=False)


def test_the_person_given_is_the_one_that_walks():
    (still,) = evaluate("idle", ONE, progress=False, person=Walker)
    (scripted,) = evaluate("idle", ONE, progress=False)
    poses = still.person_poses
    np.testing.assert_allclose(poses, np.repeat(poses[:1], len(poses), 0), atol=1e-9)
    assert np.hypot(*(scripted.person_poses[-1, :2] - scripted.person_poses[0, :2])) > 1.0


def test_a_progress_bar_counts_the_episodes_unless_turned_off(capsys):
    evaluate("idle", ONE)
    bar = capsys.readouterr().err
    assert "idle on one" in bar and "1/1" in bar
    assert "ep/s" in bar or "s/ep" in bar  # the unit: episodes
    evaluate("idle", ONE, progress=False)
    assert capsys.readouterr().err == ""


class _InProcessPool:
    """Stands in for the process pool: runs each job here and reports the code it "ran"
    as ``sources[i]`` for the i-th job."""

    def __init__(self, sources):
        self.sources = sources

    def __call__(self, workers, mp_context=None):
        self.count = 0
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, job):
        import concurrent.futures

        future = concurrent.futures.Future()
        result, _ = fn(job)
        future.set_result((result, self.sources[self.count]))
        self.count += 1
        return future


def test_workers_that_ran_different_code_are_an_error(monkeypatch):
    two = Suite("two", 1, get_suite("smoke").episodes[:2])
    pool = _InProcessPool([{"/x/a.py": "1", "/x/b.py": "1"}, {"/x/a.py": "2", "/x/b.py": "2"}])
    monkeypatch.setattr(runner.concurrent.futures, "ProcessPoolExecutor", pool)
    message = (
        r"^fa_marl source files changed while the evaluation ran, so its worker processes "
        r"ran different code \(a\.py, b\.py\); run it again$"
    )
    with pytest.raises(RuntimeError, match=message):
        evaluate("idle", two, workers=2, progress=False)


def test_the_workers_code_is_the_one_checked_against_the_disk(monkeypatch):
    """With workers, the digests checked are those the workers loaded (here a file the
    parent never loaded), not the parent's."""
    two = Suite("two", 1, get_suite("smoke").episodes[:2])
    ran = {"/x/worker_only.py": "1"}
    monkeypatch.setattr(
        runner.concurrent.futures, "ProcessPoolExecutor", _InProcessPool([ran, ran])
    )
    monkeypatch.setattr(runner, "disk_sources", lambda paths: {p: "2" for p in paths})
    with pytest.warns(RuntimeWarning, match=r"\(worker_only\.py\)"):
        results = evaluate("idle", two, workers=2, progress=False)
    assert [r.index for r in results] == [0, 1]
