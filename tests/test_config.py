"""``fa_marl.config`` field by field: each bound accepted on its edge and refused past it, with
the refusal's message written out in full; NaN and infinity refused for every distance, time
and rate; the obstacle capacity bound recomputed by hand; dotted overrides, their coercion and
every error; ``parse_override`` and ``goal_box_bounds``."""

from __future__ import annotations

import ast
import dataclasses
import math

import pytest

from fa_marl.config import (
    AgentLimits,
    EnvConfig,
    ScenarioConfig,
    _coerce,
    default_person,
    default_robot,
    goal_box_bounds,
    parse_override,
    require_non_negative,
    require_positive,
)
from tests.helpers import refused

NAN, INF = math.nan, math.inf
EMPTY = {"n_obstacles": (0, 0)}  # a scenario that fits any arena


# -- AgentLimits -------------------------------------------------------------------------------
POSITIVE_LIMITS = ("radius", "max_speed", "max_turn_rate", "max_accel", "max_turn_accel", "mass")


@pytest.mark.parametrize("key", POSITIVE_LIMITS)
@pytest.mark.parametrize("value", [0.0, -0.5, NAN, INF])
def test_agent_limits_must_be_positive_and_finite(key, value):
    limits = dataclasses.replace(default_robot(), **{key: value})
    with refused(f"robot.{key} must be > 0, got {value}"):
        limits.validate("robot")
    with refused(f"person.{key} must be > 0, got {value}"):
        EnvConfig(person=dataclasses.replace(default_person(), **{key: value}))


@pytest.mark.parametrize("key", POSITIVE_LIMITS)
def test_agent_limits_accept_any_small_positive_value(key):
    dataclasses.replace(default_robot(), **{key: 1e-6}).validate("robot")


@pytest.mark.parametrize("value", [-0.01, NAN, INF])
def test_reverse_speed_must_be_finite_and_not_negative(value):
    with refused(f"robot.max_reverse_speed must be >= 0, got {value}"):
        EnvConfig(robot=dataclasses.replace(default_robot(), max_reverse_speed=value))


def test_a_robot_that_cannot_reverse_is_valid():
    still = EnvConfig(robot=dataclasses.replace(default_robot(), max_reverse_speed=0.0))
    assert still.robot.max_reverse_speed == 0.0


# -- ScenarioConfig ----------------------------------------------------------------------------
def test_arena_size_bounds():
    ScenarioConfig(arena_size=8.0, **EMPTY).validate()
    for value in (7.999, NAN, INF):
        with refused(f"scenario.arena_size must be >= 8 m, got {value}"):
            ScenarioConfig(arena_size=value, **EMPTY).validate()


@pytest.mark.parametrize(
    ("key", "choices"),
    [
        ("route_type", "('straight', 'left_curve', 'right_curve', 'zigzag', 'random')"),
        ("start_placement", "('ahead', 'beside_left', 'beside_right', 'behind', 'far')"),
    ],
)
def test_route_types_and_placements_are_named_or_none(key, choices):
    for choice in (None, *ast.literal_eval(choices)):
        ScenarioConfig(**{key: choice}).validate()
    with refused(f"scenario.{key} must be one of {choices} or None, got 'spiral'"):
        ScenarioConfig(**{key: "spiral"}).validate()


def test_obstacle_count_range():
    for good in ((0, 0), (2, 2), (0, 9)):
        ScenarioConfig(n_obstacles=good).validate()
    for bad in ((-1, 2), (3, 2)):
        with refused(f"scenario.n_obstacles must be 0 <= low <= high, got {bad}"):
            ScenarioConfig(n_obstacles=bad).validate()
    ScenarioConfig(n_moving_obstacles=0).validate()
    with refused("scenario.n_moving_obstacles must be >= 0, got -1"):
        ScenarioConfig(n_moving_obstacles=-1).validate()


@pytest.mark.parametrize("key", ["cylinder_radius", "box_side"])
def test_size_ranges(key):
    ScenarioConfig(**{key: (0.2, 0.2)}).validate()
    for bad in ((0.0, 0.2), (-0.1, 0.2), (0.3, 0.2), (0.1, INF), (NAN, 0.2), (0.1, NAN)):
        with refused(f"scenario.{key} must be 0 < low <= high, got {bad}"):
            ScenarioConfig(**{key: bad}).validate()


POSITIVE_SCENARIO = (
    "route_length",
    "start_offset",
    "far_distance",
    "min_gap",
    "corridor_half_width",
    "person_speed",
    "random_heading_period",
)


@pytest.mark.parametrize("key", POSITIVE_SCENARIO)
def test_positive_scenario_fields(key):
    ScenarioConfig(**{key: 0.01}).validate()
    for value in (0.0, -1.0, NAN, INF):
        with refused(f"scenario.{key} must be > 0, got {value}"):
            ScenarioConfig(**{key: value}).validate()


def test_box_fraction_is_a_probability():
    for value in (0.0, 1.0):
        ScenarioConfig(box_fraction=value).validate()
    for value in (-0.01, 1.01, NAN):
        with refused(f"scenario.box_fraction must lie in [0, 1], got {value}"):
            ScenarioConfig(box_fraction=value).validate()


@pytest.mark.parametrize("key", ["start_clearance", "route_clearance", "moving_speed"])
def test_non_negative_scenario_fields(key):
    ScenarioConfig(**{key: 0.0}).validate()
    for value in (-0.01, NAN, INF):
        with refused(f"scenario.{key} must be >= 0, got {value}"):
            ScenarioConfig(**{key: value}).validate()


# The capacity bound by hand: the largest obstacle (a cylinder's diameter or a box's
# diagonal) plus the gap is one cell; the cells that fit the arena inside its wall margin.
# Defaults: largest = 1.2 * sqrt(2) = 1.6971 (the box), cell = 2.7971^2 = 7.8237, area
# (20 - 2.2)^2 = 316.84, capacity int(40.50) = 40.
@pytest.mark.parametrize(
    ("changes", "capacity"),
    [
        ({}, 40),
        # cylinders up to 2 m across: cell 3.1^2 = 9.61, int(32.97) = 32
        ({"cylinder_radius": (0.15, 1.0)}, 32),
        # a gap of 2 m: cell 3.6971^2 = 13.668, (20 - 4)^2 = 256, int(18.73) = 18
        ({"min_gap": 2.0}, 18),
        # a 12 m arena: (12 - 2.2)^2 = 96.04, int(12.28) = 12
        ({"arena_size": 12.0}, 12),
    ],
)
def test_obstacle_capacity_bound(changes, capacity):
    size = changes.get("arena_size", 20.0)
    fits = ScenarioConfig(n_obstacles=(0, capacity - 2), n_moving_obstacles=2, **changes)
    fits.validate()
    too_many = ScenarioConfig(n_obstacles=(0, capacity - 2), n_moving_obstacles=3, **changes)
    with refused(
        f"scenario asks for up to {capacity + 1} obstacles but at most about {capacity} of "
        f"that size and gap fit a {size} m arena"
    ):
        too_many.validate()


# -- EnvConfig ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "good", "bad", "message"),
    [
        ("dt", 1e-3, [0.0, -0.1, NAN, INF], "dt must be > 0, got {}"),
        ("lidar_range", 0.01, [0.0, NAN, INF], "lidar_range must be > 0, got {}"),
        ("position_scale", 0.01, [0.0, NAN, INF], "position_scale must be > 0, got {}"),
        ("goal_range", 0.01, [0.0, NAN, INF], "goal_range must be > 0, got {}"),
        ("guidance_spacing", 0.01, [0.0, NAN, INF], "guidance_spacing must be > 0, got {}"),
        ("best_distance", 0.01, [0.0, NAN, INF], "best_distance must be > 0, got {}"),
        (
            "person_collision_distance",
            0.0,
            [-0.01, NAN, INF],
            "person_collision_distance must be >= 0, got {}",
        ),
        (
            "route_end_tolerance",
            0.0,
            [-0.01, NAN, INF],
            "route_end_tolerance must be >= 0 m, got {}",
        ),
        ("substeps", 1, [0, -1], "substeps must be >= 1, got {}"),
        ("max_steps", 1, [0], "max_steps must be >= 1, got {}"),
        ("lidar_rays", 1, [0], "lidar_rays must be >= 1, got {}"),
        ("history_len", 2, [1], "history_len must be >= 2, got {}"),
        ("guidance_waypoints", 1, [0], "guidance_waypoints must be >= 1, got {}"),
        ("max_obstacles_in_state", 0, [-1], "max_obstacles_in_state must be >= 0, got {}"),
        (
            "obstacle_collision_reward",
            -1.0,
            [-1.01, 1.01, NAN],
            "obstacle_collision_reward must lie in [-1, 1] (rewards are clipped there), got {}",
        ),
    ],
)
def test_env_fields_on_their_bounds(field, good, bad, message):
    assert getattr(EnvConfig(**{field: good}), field) == good
    for value in bad:
        with refused(message.format(value)):
            EnvConfig(**{field: value})


def test_obstacle_collision_reward_may_be_a_reward():
    assert EnvConfig(obstacle_collision_reward=1.0).obstacle_collision_reward == 1.0


def test_lidar_fov_is_at_most_a_full_turn():
    for good in (1e-3, math.pi, 2 * math.pi, 2 * math.pi + 1e-10, 2 * math.pi + 1e-9):
        assert EnvConfig(lidar_fov=good).lidar_fov == good
    for bad in (0.0, -1.0, 2 * math.pi + 1e-6, NAN):
        with refused(f"lidar_fov must lie in (0, 2 pi], got {bad}"):
            EnvConfig(lidar_fov=bad)


@pytest.mark.parametrize(
    ("field", "good", "choices"),
    [
        ("lidar_backend", ("analytic", "pymunk"), "('analytic', 'pymunk')"),
        ("robot_action", ("velocity", "goal"), "('velocity', 'goal')"),
        ("planner_obstacles", ("lidar", "ground_truth"), "('lidar', 'ground_truth')"),
    ],
)
def test_named_choices(field, good, choices):
    for value in good:
        assert getattr(EnvConfig(**{field: value}), field) == value
    with refused(f"{field} must be one of {choices}, got 'teleport'"):
        EnvConfig(**{field: "teleport"})


@pytest.mark.parametrize(
    ("history_dt", "stride"),
    [(0.1, 1), (0.2, 2), (0.3, 3), (1.0, 10), (0.1 * (1 + 1e-7), 1), (0.3 * (1 - 1e-7), 3)],
)
def test_history_dt_is_a_multiple_of_dt(history_dt, stride):
    assert EnvConfig(history_dt=history_dt).history_stride == stride


@pytest.mark.parametrize(
    "history_dt",
    # below one step (0.1 * (1 - 1e-8) is within the multiple's 1e-6 but under the 1 - 1e-9
    # floor), between multiples, just off a multiple by 2e-6 of a step, NaN
    [0.0, 0.05, 0.1 * (1 - 1e-8), 0.15, 0.25, 0.1 * (1 + 2e-6), NAN, INF],
)
def test_history_dt_off_a_multiple_is_refused(history_dt):
    with refused(f"history_dt must be a positive multiple of dt, got {history_dt}"):
        EnvConfig(history_dt=history_dt)


def test_history_dt_of_one_step_within_the_floors_tolerance():
    # the ratio exactly 1 - 1e-9 is on the floor: accepted
    assert EnvConfig(dt=1.0, history_dt=1 - 1e-9).history_stride == 1


def test_a_step_so_short_that_the_ratio_overflows_is_refused():
    with refused("history_dt must be a positive multiple of dt, got 0.1"):
        EnvConfig(dt=5e-324, history_dt=0.1)


def test_history_dt_is_a_multiple_of_the_configured_dt():
    assert EnvConfig(dt=0.05, history_dt=0.15).history_stride == 3
    with refused("history_dt must be a positive multiple of dt, got 0.1"):
        EnvConfig(dt=0.04, history_dt=0.1)


def test_lost_distance_must_exceed_the_best_distance():
    assert EnvConfig(lost_distance=1.5001).lost_distance == 1.5001
    with refused("lost_distance (1.5 m) must exceed best_distance (1.5 m)"):
        EnvConfig(lost_distance=1.5)
    with refused("lost_distance (2.0 m) must exceed best_distance (2.5 m)"):
        EnvConfig(lost_distance=2.0, best_distance=2.5)
    with refused("lost_distance (inf m) must exceed best_distance (1.5 m)"):
        EnvConfig(lost_distance=INF)


def test_the_scripted_person_walks_within_its_limit():
    at_limit = ScenarioConfig(person_speed=0.6)
    assert EnvConfig(scenario=at_limit).scenario.person_speed == 0.6
    with refused(
        "scenario.person_speed (0.61 m/s) exceeds person.max_speed (0.6 m/s); raise "
        "person.max_speed too (e.g. --env person.max_speed=0.8)"
    ):
        EnvConfig(scenario=ScenarioConfig(person_speed=0.61))
    faster = dataclasses.replace(default_person(), max_speed=0.7)
    assert EnvConfig(person=faster, scenario=ScenarioConfig(person_speed=0.7)).person == faster


def test_env_config_validates_its_scenario():
    with refused("scenario.box_fraction must lie in [0, 1], got 2.0"):
        EnvConfig(scenario=ScenarioConfig(box_fraction=2.0))


def test_replace_validates_and_leaves_the_original():
    config = EnvConfig()
    assert config.replace(lidar_rays=32).lidar_rays == 32 and config.lidar_rays == 64
    with refused("dt must be > 0, got 0.0"):
        config.replace(dt=0.0)


# -- dicts -------------------------------------------------------------------------------------
def test_to_dict_and_back():
    config = EnvConfig(
        robot_action="goal",
        robot=dataclasses.replace(default_robot(), max_speed=0.9),
        scenario=ScenarioConfig(n_obstacles=(3, 5), box_side=(0.4, 0.8), route_type="zigzag"),
    )
    data = config.to_dict()
    assert data["robot"]["max_speed"] == 0.9 and data["scenario"]["n_obstacles"] == (3, 5)
    # as JSON stores it: ranges as lists
    data["scenario"] = {**data["scenario"], "n_obstacles": [3, 5], "box_side": [0.4, 0.8]}
    data["scenario"]["cylinder_radius"] = list(data["scenario"]["cylinder_radius"])
    back = EnvConfig.from_dict(data)
    assert back == config
    assert back.scenario.n_obstacles == (3, 5) and isinstance(back.scenario.box_side, tuple)
    assert isinstance(back.robot, AgentLimits) and isinstance(back.person, AgentLimits)


def test_from_dict_fills_missing_fields_with_defaults_and_keeps_objects():
    assert EnvConfig.from_dict({}) == EnvConfig()
    assert EnvConfig.from_dict({"scenario": ScenarioConfig()}) == EnvConfig()
    partial = EnvConfig.from_dict({"scenario": {"route_type": "random"}})
    assert partial.scenario == ScenarioConfig(route_type="random")


def test_from_dict_names_unknown_fields_sorted():
    with refused("unknown EnvConfig fields: ['warp_drive', 'zeta']"):
        EnvConfig.from_dict({"zeta": 1, "warp_drive": True, "dt": 0.1})


def test_from_dict_validates():
    with refused("lidar_rays must be >= 1, got 0"):
        EnvConfig.from_dict({"lidar_rays": 0})


# -- overrides ---------------------------------------------------------------------------------
def test_overrides_coerce_to_the_fields_types():
    config = EnvConfig().with_overrides(
        {
            "lidar_range": 7,
            "max_steps": 300.0,
            "terminate_on_lost": False,
            "scenario.route_type": "zigzag",
            "scenario.cylinder_radius": [0.2, 0.3],
            "robot.mass": 30,
        }
    )
    assert config.lidar_range == 7.0 and type(config.lidar_range) is float
    assert config.max_steps == 300 and type(config.max_steps) is int
    assert config.terminate_on_lost is False
    assert config.scenario.route_type == "zigzag"
    assert config.scenario.cylinder_radius == (0.2, 0.3)
    assert config.robot.mass == 30.0 and type(config.robot.mass) is float
    assert config.scenario.n_obstacles == (4, 10)  # untouched fields keep their values
    # a string field back to "drawn per episode"
    again = config.with_overrides({"scenario.route_type": None})
    assert again.scenario.route_type is None


def test_overrides_of_no_fields_give_the_same_config():
    config = EnvConfig(lidar_rays=32)
    assert config.with_overrides({}) == config


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("terminate_on_lost", 1, "config field 'terminate_on_lost' expects true or false, got 1"),
        (
            "terminate_on_lost",
            "yes",
            "config field 'terminate_on_lost' expects true or false, got 'yes'",
        ),
        ("lidar_rays", 1.5, "config field 'lidar_rays' expects an integer, got 1.5"),
        ("lidar_rays", True, "config field 'lidar_rays' expects an integer, got True"),
        ("lidar_rays", "64", "config field 'lidar_rays' expects an integer, got '64'"),
        ("dt", True, "config field 'dt' expects a number, got True"),
        ("dt", "fast", "config field 'dt' expects a number, got 'fast'"),
        ("dt", [0.1], "config field 'dt' expects a number, got [0.1]"),
        ("dt", NAN, "config field 'dt' expects a finite number, got nan"),
        (
            "robot.max_speed",
            -INF,
            "config field 'robot.max_speed' expects a finite number, got -inf",
        ),
        (
            "scenario.n_obstacles",
            [1],
            "config field 'scenario.n_obstacles' expects a list of 2 numbers, got [1]",
        ),
        (
            "scenario.n_obstacles",
            [1, 2, 3],
            "config field 'scenario.n_obstacles' expects a list of 2 numbers, got [1, 2, 3]",
        ),
        (
            "scenario.n_obstacles",
            True,
            "config field 'scenario.n_obstacles' expects a list of 2 numbers, got True",
        ),
        (
            "scenario.n_obstacles",
            [1, 2.5],
            "config field 'scenario.n_obstacles' expects an integer, got 2.5",
        ),
        (
            "scenario.cylinder_radius",
            0.3,
            "config field 'scenario.cylinder_radius' expects a list of 2 numbers, got 0.3",
        ),
        (
            "scenario.route_type",
            5,
            "config field 'scenario.route_type' expects a string or null, got 5",
        ),
        (
            "robot",
            {"max_speed": 1.0},
            "config field 'robot' is a group; set one of its fields (robot.NAME)",
        ),
        ("dt.fine", 1, "config field 'dt' has no sub-fields"),
        ("scenario.route_length.x", 1, "config field 'scenario.route_length' has no sub-fields"),
    ],
)
def test_bad_overrides_are_refused_in_full(key, value, message):
    with refused(message):
        EnvConfig().with_overrides({key: value})


def test_a_field_of_another_type_cannot_be_set_from_the_command_line():
    # no EnvConfig field has such a type today; a new one (a list, say) gets this message
    with refused("config field 'scenario.spots' (list) cannot be set from the command line"):
        _coerce([1.0, 2.0], [3.0], "scenario.spots")


def test_an_unknown_override_lists_the_names_at_its_level():
    top = ", ".join(sorted(f.name for f in dataclasses.fields(EnvConfig)))
    with refused(f"unknown config field 'warp' (known here: {top})"):
        EnvConfig().with_overrides({"warp": 1})
    limits = ", ".join(sorted(f.name for f in dataclasses.fields(AgentLimits)))
    with refused(f"unknown config field 'robot.warp' (known here: {limits})"):
        EnvConfig().with_overrides({"robot.warp": 1})


def test_a_single_count_means_exactly_that_many_obstacles_only_for_the_count():
    config = EnvConfig().with_overrides({"scenario.n_obstacles": 0})
    assert config.scenario.n_obstacles == (0, 0)


def test_overrides_are_validated_once_after_all_changes():
    # each change alone is invalid; together they are not
    both = {"scenario.person_speed": 0.75, "person.max_speed": 0.8}
    assert EnvConfig().with_overrides(both).scenario.person_speed == 0.75
    with refused(
        "scenario.person_speed (0.75 m/s) exceeds person.max_speed (0.6 m/s); raise "
        "person.max_speed too (e.g. --env person.max_speed=0.8)"
    ):
        EnvConfig().with_overrides({"scenario.person_speed": 0.75})


# -- parse_override ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "pair"),
    [
        ("lidar_rays=128", ("lidar_rays", 128)),
        ("dt=0.05", ("dt", 0.05)),
        ("terminate_on_lost=false", ("terminate_on_lost", False)),
        ("scenario.route_type=null", ("scenario.route_type", None)),
        ("scenario.n_obstacles=[4, 10]", ("scenario.n_obstacles", [4, 10])),
        ("scenario.route_type=zigzag", ("scenario.route_type", "zigzag")),
        (" dt =0.2", ("dt", 0.2)),
        ("name=a=b", ("name", "a=b")),
        ("name=", ("name", "")),
    ],
)
def test_parse_override(text, pair):
    assert parse_override(text) == pair


@pytest.mark.parametrize("text", ["lidar_rays", "=5", " =5", ""])
def test_parse_override_needs_a_key_and_an_equals_sign(text):
    with refused(f"an override must read KEY=VALUE, got {text!r}"):
        parse_override(text)


# -- goal boxes --------------------------------------------------------------------------------
def test_goal_box_bounds_are_the_box_over_the_goal_range():
    assert goal_box_bounds(None, "goal", 5.0) is None
    assert goal_box_bounds(None, "velocity", 5.0) is None
    assert goal_box_bounds((-1.0, 4.0, -2.5, 2.5), "goal", 5.0) == ([-0.2, -0.5], [0.8, 0.5])
    assert goal_box_bounds((-2.0, 2.0, -1.0, 1.0), "goal", 2.0) == ([-1.0, -0.5], [1.0, 0.5])


@pytest.mark.parametrize(
    "box",
    [
        (0.0, 0.0, -1.0, 1.0),  # empty ahead range
        (1.0, 0.0, -1.0, 1.0),
        (0.0, 1.0, 1.0, 1.0),  # empty left range
        (0.0, 1.0, 1.0, -1.0),
        (-5.1, 1.0, -1.0, 1.0),  # past the goal range on each side
        (0.0, 5.1, -1.0, 1.0),
        (0.0, 1.0, -5.1, 1.0),
        (0.0, 1.0, -1.0, 5.1),
    ],
)
def test_goal_boxes_must_be_ordered_and_within_the_range(box):
    with refused(f"goal_box {box} must be two ordered ranges within +-goal_range (5.0 m)"):
        goal_box_bounds(box, "goal", 5.0)


def test_goal_boxes_are_four_distances_in_goal_mode():
    with refused("goal_box is 4 distances (m) for mode 'goal'"):
        goal_box_bounds((0.0, 1.0, -1.0, 1.0), "velocity", 5.0)
    with refused("goal_box is 4 distances (m) for mode 'goal'"):
        goal_box_bounds((0.0, 1.0, -1.0), "goal", 5.0)
    assert goal_box_bounds((-5.0, 5.0, -5.0, 5.0), "goal", 5.0) == ([-1.0, -1.0], [1.0, 1.0])


# -- the learners' number checks ---------------------------------------------------------------
class Numbers:
    rate, zero, negative, nan, inf = 0.5, 0.0, -0.1, NAN, INF


def test_require_positive_and_non_negative_name_the_field_and_value():
    require_positive(Numbers, "rate")
    require_non_negative(Numbers, "rate", "zero")
    for name, value in (("zero", 0.0), ("negative", -0.1), ("nan", NAN), ("inf", INF)):
        with refused(f"{name} must be finite and > 0, got {value}"):
            require_positive(Numbers, "rate", name)
    for name, value in (("negative", -0.1), ("nan", NAN), ("inf", INF)):
        with refused(f"{name} must be finite and >= 0, got {value}"):
            require_non_negative(Numbers, "zero", name)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("learning_rate", NAN, "learning_rate must be finite and > 0, got nan"),
        ("learning_rate", 0.0, "learning_rate must be finite and > 0, got 0.0"),
        ("clip_epsilon", 0.0, "clip_epsilon must be finite and > 0, got 0.0"),
        ("max_grad_norm", INF, "max_grad_norm must be finite and > 0, got inf"),
        ("entropy_coeff", -0.01, "entropy_coeff must be finite and >= 0, got -0.01"),
        ("critic_coeff", NAN, "critic_coeff must be finite and >= 0, got nan"),
        ("gamma", 1.5, "gamma and lmbda must lie in [0, 1], got gamma=1.5, lmbda=0.95"),
        ("lmbda", NAN, "gamma and lmbda must lie in [0, 1], got gamma=0.99, lmbda=nan"),
    ],
)
def test_the_adversarys_ppo_numbers(field, value, message):
    from fa_marl.algos.adversary.config import AdversaryConfig

    with refused(message):
        AdversaryConfig(**{field: value})
    assert AdversaryConfig(entropy_coeff=0.0, critic_coeff=0.0).entropy_coeff == 0.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("sigma0", NAN, "sigma0 must be finite and > 0, got nan"),
        ("temperature", 0.0, "temperature must be finite and > 0, got 0.0"),
        ("learning_rate", INF, "learning_rate must be finite and > 0, got inf"),
        ("vae_learning_rate", -1e-3, "vae_learning_rate must be finite and > 0, got -0.001"),
        ("weight_decay", NAN, "weight_decay must be finite and >= 0, got nan"),
        ("action_noise", -0.1, "action_noise must be finite and >= 0, got -0.1"),
        ("vae_kl_weight", INF, "vae_kl_weight must be finite and >= 0, got inf"),
        ("controller_hidden", -1, "controller_hidden must be >= 0, got -1"),
    ],
)
def test_the_world_models_numbers(field, value, message):
    from fa_marl.algos.world_model.config import WorldModelConfig

    with refused(message):
        WorldModelConfig(**{field: value})
    zero = WorldModelConfig(weight_decay=0.0, action_noise=0.0, vae_kl_weight=0.0)
    assert (zero.weight_decay, zero.action_noise, zero.vae_kl_weight) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("learner", ["td3", "adversary", "world_model"])
def test_no_learner_picks_its_checkpoints_on_v1(learner):
    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.td3.config import TD3Config
    from fa_marl.algos.world_model.config import WorldModelConfig

    make = {"td3": TD3Config, "adversary": AdversaryConfig, "world_model": WorldModelConfig}[
        learner
    ]
    with refused(
        "eval_suite 'v1' would pick checkpoints on the final score: use smoke or a re-drawn v1 "
        "such as v1@seed1000"
    ):
        make(eval_suite="v1")
    with refused("eval_suite: unknown suite 'v2'; known suites: v1, smoke"):
        make(eval_suite="v2")
    with refused("eval_episodes must be >= 1 or None, got 0"):
        make(eval_episodes=0)
    assert make(eval_suite="v1@seed1000", eval_episodes=1).eval_suite == "v1@seed1000"


def test_the_adversary_runs_on_at_least_one_thread():
    from fa_marl.algos.adversary.config import AdversaryConfig

    with refused("threads must be >= 1, got 0"):
        AdversaryConfig(threads=0)
