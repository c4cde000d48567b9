"""The policy base class, the simple policies and the registry, on hand-built classes: the
heuristic's action recomputed from its offsets and the goal range, the seeded random floor,
how names resolve (registered, built-in module, entry point, ``module:Class``), argument checks
by annotation, the help text and the source record, each error message in full."""

from __future__ import annotations

import hashlib
import inspect
import math
import re
import sys
from importlib.metadata import EntryPoint
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fa_marl.algos import registry as registry_module
from fa_marl.algos.policies import (
    ROBOT_POLICIES,
    HeuristicPolicy,
    IdlePolicy,
    Policy,
    RandomPolicy,
    heuristic_action,
    make_policy,
    policy_class,
    policy_names,
)
from fa_marl.algos.registry import (
    PolicyArgumentError,
    Registry,
    arguments,
    check_arguments,
    describe_arguments,
    source_info,
)
from fa_marl.config import EnvConfig
from tests.helpers import exactly

GOAL = EnvConfig(robot_action="goal")


# -- the base class and the simple policies ----------------------------------------------------
def test_a_policy_refuses_a_config_of_the_other_action_mode():
    with pytest.raises(
        ValueError,
        match=exactly(
            "HeuristicPolicy speaks robot_action='goal', but the env config has 'velocity'"
        ),
    ):
        HeuristicPolicy(EnvConfig())
    with pytest.raises(
        ValueError,
        match=exactly("IdlePolicy speaks robot_action='velocity', but the env config has 'goal'"),
    ):
        IdlePolicy(GOAL)


def test_the_base_class_keeps_its_config_and_has_no_action():
    policy = Policy(GOAL)
    assert policy.config is GOAL and policy.describe() == {}
    assert Policy.action_mode == "goal" and Policy.privileged is False
    assert policy.reset(seed=3) is None
    with pytest.raises(NotImplementedError):
        policy.act(np.zeros(111))


@pytest.mark.parametrize(
    ("ahead", "left", "goal_range", "action"),
    [
        (1.5, 0.0, 5.0, [0.3, 0.0]),
        (2.0, -1.0, 4.0, [0.5, -0.25]),
        (7.5, 6.0, 5.0, [1.0, 1.0]),  # beyond the goal range: clipped to the box
        (-9.0, -5.5, 5.0, [-1.0, -1.0]),
    ],
)
def test_heuristic_action_is_the_offset_over_the_goal_range(ahead, left, goal_range, action):
    config = EnvConfig(robot_action="goal", goal_range=goal_range)
    np.testing.assert_allclose(heuristic_action(config, ahead, left), action, rtol=0, atol=1e-15)


def test_heuristic_action_is_straight_ahead_by_default():
    np.testing.assert_array_equal(heuristic_action(GOAL, 2.5), [0.5, 0.0])


def test_the_heuristic_sends_the_best_distance_ahead_every_step():
    config = EnvConfig(robot_action="goal", best_distance=2.0, goal_range=4.0)
    policy = HeuristicPolicy(config)
    first = policy.act(np.zeros(111))
    np.testing.assert_array_equal(first, [0.5, 0.0])
    first[0] = 9.0  # the caller's copy: the next action is unchanged
    np.testing.assert_array_equal(policy.act(np.ones(111)), [0.5, 0.0])
    np.testing.assert_array_equal(
        HeuristicPolicy(config, ahead=1.0, left=-2.0).act(None), [0.25, -0.5]
    )
    np.testing.assert_array_equal(HeuristicPolicy(config, ahead=0.0).act(None), [0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ahead": math.nan}, "heuristic ahead must be a finite distance in m, got nan"),
        ({"ahead": -math.inf}, "heuristic ahead must be a finite distance in m, got -inf"),
        ({"left": math.inf}, "heuristic left must be a finite distance in m, got inf"),
    ],
)
def test_the_heuristic_refuses_offsets_that_are_not_distances(kwargs, message):
    with pytest.raises(ValueError, match=exactly(message)):
        HeuristicPolicy(GOAL, **kwargs)


def test_idle_never_moves():
    policy = IdlePolicy(EnvConfig())
    np.testing.assert_array_equal(policy.act(np.ones(111)), [0.0, 0.0])


def test_random_is_uniform_in_the_box_and_reproduced_by_its_seed():
    policy = RandomPolicy(EnvConfig())
    policy.reset(seed=11)
    actions = np.array([policy.act(None) for _ in range(2000)])
    expected = np.random.default_rng(11).uniform(-1.0, 1.0, (2000, 2))
    np.testing.assert_array_equal(actions, expected)
    assert actions.min() >= -1.0 and actions.max() < 1.0
    assert abs(actions.mean()) < 0.05 and actions.min() < -0.99 and actions.max() > 0.99
    unseeded = RandomPolicy(EnvConfig())  # seed 0 until reset
    np.testing.assert_array_equal(unseeded.act(None), np.random.default_rng(0).uniform(-1, 1, 2))


def test_the_simple_policies_are_registered_under_their_names():
    assert policy_class("heuristic") is HeuristicPolicy
    assert policy_class("idle") is IdlePolicy and policy_class("random") is RandomPolicy
    assert HeuristicPolicy.name == "heuristic" and IdlePolicy.name == "idle"
    assert {"heuristic", "idle", "random", "oracle", "td3", "mcts"} <= set(policy_names())
    assert policy_names() == sorted(policy_names())


# -- the registry on hand-built classes --------------------------------------------------------
class Plain:
    """A plain widget.

    It has two arguments."""

    def __init__(self, config, speed: float = 1.0, label: str = "x"):
        self.config, self.speed, self.label = config, speed, label


class Named:
    name = "own-name"

    def __init__(self, config):
        self.config = config


class Open:
    def __init__(self, config, gain: float = 1.0, **extra):
        self.config, self.gain, self.extra = config, gain, extra


def fresh(builtins: dict[str, str] | None = None) -> Registry:
    return Registry("widget", "fa_marl.test_widgets", builtins or {})


def widget_class() -> type:
    """A new class each call: registering a class without a name of its own names it."""

    class Widget(Plain):
        pass

    return Widget


def test_register_names_a_class_unless_it_has_a_name_of_its_own():
    reg = fresh()
    cls = type("Fresh", (), {"__init__": lambda self, config: None})
    assert reg.register("fresh")(cls) is cls and cls.name == "fresh"
    reg.add("alias", Named)
    assert Named.name == "own-name" and reg.resolve("alias") is Named
    reg.add("fresh", cls)  # the same class again is fine
    with pytest.raises(ValueError, match=exactly("a widget named 'fresh' is already registered")):
        reg.add("fresh", Named)
    assert reg.resolve("fresh") is cls


def test_names_list_registered_and_builtin_names_sorted_without_importing():
    reg = fresh({"zeta": "no.such.module", "alpha": "no.such.module"})
    reg.add("middle", Named)
    assert reg.names() == ["alpha", "middle", "zeta"]


def test_a_builtin_name_imports_its_module_once_asked(monkeypatch):
    reg = fresh({"late": "tests.plugins.late_widget"})
    monkeypatch.delitem(sys.modules, "tests.plugins.late_widget", raising=False)
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    imported, late = [], widget_class()

    def fake_import(name):
        imported.append(name)
        reg.add("late", late)  # what the module's decorator would do

    monkeypatch.setattr(registry_module, "importlib", SimpleNamespace(import_module=fake_import))
    assert reg.resolve("late") is late and imported == ["tests.plugins.late_widget"]
    assert reg.resolve("late") is late and imported == ["tests.plugins.late_widget"]


def test_a_registered_name_wins_over_entry_points(monkeypatch):
    reg, mine = fresh(), widget_class()
    reg.add("mine", mine)
    point = EntryPoint("mine", "tests.plugins.user_policy:StandStill", "fa_marl.test_widgets")
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [point])
    assert reg.resolve("mine") is mine


def test_entry_points_of_the_registrys_own_group_only(monkeypatch):
    reg = fresh()
    point = EntryPoint("still", "tests.plugins.user_policy:StandStill", "fa_marl.test_widgets")
    groups = []

    def entry_points(group):
        groups.append(group)
        return [point] if group == "fa_marl.test_widgets" else []

    monkeypatch.setattr(registry_module, "entry_points", entry_points)
    from tests.plugins.user_policy import StandStill

    # registering a class without a name of its own names it: keep the shared class as found
    monkeypatch.setattr(StandStill, "name", "stand-still", raising=False)
    cls = reg.resolve("still")
    assert cls.__name__ == "StandStill" and groups == ["fa_marl.test_widgets"]
    assert "still" in reg.names() and reg.resolve("still") is cls


def test_an_unknown_name_lists_the_known_ones(monkeypatch):
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    reg = fresh({"b": "no.such.module"})
    reg.add("a", widget_class())
    with pytest.raises(
        KeyError, match=re.escape("unknown widget 'c'; known: a, b (or MODULE:CLASS for your own)")
    ):
        reg.resolve("c")


def test_module_class_names(monkeypatch):
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    reg = fresh()
    assert reg.resolve("tests.plugins.user_policy:StandStill").__name__ == "StandStill"
    with pytest.raises(
        KeyError,
        match=re.escape(
            "widget 'tests.plugins.user_policy:GOAL_SPEED': tests.plugins.user_policy has no "
            "class 'GOAL_SPEED'"
        ),
    ):
        reg.resolve("tests.plugins.user_policy:GOAL_SPEED")  # not a class
    with pytest.raises(
        KeyError, match=re.escape("widget 'no_such_mod:X': cannot import 'no_such_mod'")
    ):
        reg.resolve("no_such_mod:X")


def test_a_class_name_is_everything_after_the_first_colon(monkeypatch):
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    with pytest.raises(
        KeyError,
        match=re.escape(
            "widget 'tests.plugins.user_policy:StandStill:x': tests.plugins.user_policy has no "
            "class 'StandStill:x'"
        ),
    ):
        fresh().resolve("tests.plugins.user_policy:StandStill:x")


def test_a_module_in_the_current_folder_is_found_off_the_path(monkeypatch, tmp_path):
    """As from a console script, which does not put the current folder on sys.path."""
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    (tmp_path / "here_widgets.py").write_text("class Here:\n    pass\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "here_widgets", raising=False)
    assert fresh().resolve("here_widgets:Here").__name__ == "Here"
    assert sys.path[-1] == str(tmp_path) and sys.path.count(str(tmp_path)) == 1
    monkeypatch.delitem(sys.modules, "here_widgets")
    fresh().resolve("here_widgets:Here")  # already on the path: not added twice
    assert sys.path.count(str(tmp_path)) == 1


def test_make_checks_the_arguments_then_builds(monkeypatch):
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [])
    reg = fresh()
    reg.add("plain", widget_class())
    built = reg.make("plain", "CONFIG", speed=2)
    assert (built.config, built.speed, built.label) == ("CONFIG", 2, "x")
    with pytest.raises(
        PolicyArgumentError, match=exactly("plain has no argument 'sped'; it accepts: speed, label")
    ):
        reg.make("plain", "CONFIG", sped=2)


# -- argument checks ---------------------------------------------------------------------------
class Annotated:
    def __init__(
        self,
        config,
        rate: float = 1.0,
        count: int = 1,
        maybe: float | None = None,
        text: str = "a",
        mixed: str | float = "a",
        anything: object = None,
        loose: float | Any = 1.0,
        general: float | object = 1.0,
        untyped=None,
        *,
        only: float = 0.0,
    ):
        pass


class NoArgs:
    def __init__(self, config):
        pass


def test_arguments_are_those_after_config_by_name():
    assert [p.name for p in arguments(Annotated)] == [
        "rate",
        "count",
        "maybe",
        "text",
        "mixed",
        "anything",
        "loose",
        "general",
        "untyped",
        "only",
    ]
    assert [p.name for p in arguments(Open)] == ["gain"]  # **extra is not a named argument
    assert arguments(NoArgs) == []


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rate": 2},
        {"rate": 0.5, "count": 3},
        {"maybe": None},
        {"maybe": 1.5},
        {"text": "b"},
        {"mixed": "b"},
        {"mixed": 2.0},
        {"anything": "x"},
        {"loose": "x"},  # a union with Any or object takes anything
        {"general": "x"},
        {"untyped": [1, 2]},
        {"only": -1.0},
    ],
)
def test_arguments_of_the_right_kind_pass(kwargs):
    check_arguments(Annotated, kwargs, "annotated")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate": "fast"}, "annotated argument rate='fast': expects a number"),
        ({"rate": True}, "annotated argument rate=True: expects a number"),
        ({"rate": None}, "annotated argument rate=None: expects a number"),
        ({"count": [1]}, "annotated argument count=[1]: expects a number"),
        ({"maybe": "x"}, "annotated argument maybe='x': expects a number"),
        ({"only": "x"}, "annotated argument only='x': expects a number"),
        ({"rate": math.nan}, "annotated argument rate=nan: must be a finite number"),
        ({"text": math.inf}, "annotated argument text=inf: must be a finite number"),
        ({"untyped": -math.inf}, "annotated argument untyped=-inf: must be a finite number"),
        (
            {"nope": 1},
            "annotated has no argument 'nope'; it accepts: rate, count, maybe, text, "
            "mixed, anything, loose, general, untyped, only",
        ),
    ],
)
def test_arguments_of_the_wrong_kind_are_refused(kwargs, message):
    with pytest.raises(PolicyArgumentError, match=exactly(message)):
        check_arguments(Annotated, kwargs, "annotated")


def test_a_class_without_arguments_accepts_none():
    with pytest.raises(
        PolicyArgumentError, match=exactly("bare has no argument 'x'; it accepts: none")
    ):
        check_arguments(NoArgs, {"x": 1}, "bare")
    check_arguments(NoArgs, {}, "bare")


def test_a_class_taking_any_keyword_still_checks_its_named_ones():
    check_arguments(Open, {"whatever": "x", "gain": 2.0}, "open")
    with pytest.raises(
        PolicyArgumentError, match=exactly("open argument gain='x': expects a number")
    ):
        check_arguments(Open, {"whatever": 1, "gain": "x"}, "open")  # checked past a free one
    with pytest.raises(
        PolicyArgumentError, match=exactly("open argument gain='x': expects a number")
    ):
        check_arguments(Open, {"gain": "x"}, "open")


def test_unannotated_classes_from_modules_without_future_annotations():
    namespace: dict = {}
    source = "class Legacy:\n    def __init__(self, config, rate: float = 1.0):\n        pass\n"
    exec(compile(source, "legacy", "exec", dont_inherit=True), namespace)
    legacy = namespace["Legacy"]
    assert (
        str(inspect.signature(legacy.__init__).parameters["rate"].annotation) == "<class 'float'>"
    )
    with pytest.raises(
        PolicyArgumentError, match=exactly("legacy argument rate='x': expects a number")
    ):
        check_arguments(legacy, {"rate": "x"}, "legacy")
    check_arguments(legacy, {"rate": 3}, "legacy")


# -- help text and source record ---------------------------------------------------------------
def test_describe_arguments_lists_defaults_and_annotations():
    text = describe_arguments(Plain)
    assert text.splitlines() == [
        f"Plain ({__name__}:Plain)",
        "",
        "A plain widget.",
        "",
        "It has two arguments.",
        "",
        "arguments:",
        "  speed (float): default 1.0",
        "  label (str): default 'x'",
    ]


def test_describe_arguments_of_a_named_class_without_doc_or_arguments():
    text = describe_arguments(Named)
    assert text.splitlines() == [
        f"own-name ({__name__}:Named)",
        "",
        "(no description)",
        "",
        "arguments:",
        "  (none)",
    ]


def test_describe_arguments_marks_required_and_unannotated_arguments():
    class Needs:
        """Needs a rate."""

        def __init__(self, config, rate, scale=2):
            pass

    lines = describe_arguments(Needs).splitlines()
    assert lines[-2:] == ["  rate: required", "  scale: default 2"]


def test_source_info_names_the_class_and_hashes_its_file():
    info = source_info(HeuristicPolicy)
    assert info["class"] == "fa_marl.algos.policies:HeuristicPolicy"
    assert info["file"] == inspect.getsourcefile(HeuristicPolicy)
    with open(info["file"], "rb") as handle:
        assert info["sha256"] == hashlib.sha256(handle.read()).hexdigest()
    assert source_info(Plain)["class"] == f"{__name__}:Plain"


def test_source_info_of_a_class_without_a_source_file():
    assert source_info(int) == {"class": "builtins:int"}


def test_the_robot_registry_is_named_for_its_messages():
    assert ROBOT_POLICIES.kind == "policy" and ROBOT_POLICIES.group == "fa_marl.policies"
    with pytest.raises(KeyError, match="unknown policy 'warp'"):
        make_policy("warp", GOAL)
