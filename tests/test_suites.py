"""The evaluation suites' definitions written out by hand: the smoke suite's cells and seeds,
v1's grid order and seeds, re-drawn and strided suites, the text table, the per-episode
config, the digest, and the registry's errors. Fast on purpose: part of the module's
mutation selection (with the v1 pins of ``test_evaluation.py``)."""

from __future__ import annotations

import dataclasses
import hashlib
from collections import Counter

import numpy as np
import pytest

from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, ConfigError, EnvConfig
from fa_marl.evaluation.suite import (
    DENSITIES,
    EpisodeSpec,
    Suite,
    check_training_suite,
    get_suite,
    grid_suite,
    scenario_digest,
    suite_config,
    suite_names,
    suite_scenario,
)

SMOKE_CELLS = [
    ("straight", "ahead", "none"),
    ("left_curve", "beside_left", "sparse"),
    ("right_curve", "beside_right", "dense"),
    ("zigzag", "behind", "none"),
    ("random", "far", "sparse"),
    ("straight", "far", "dense"),
    ("left_curve", "behind", "none"),
    ("right_curve", "ahead", "sparse"),
    ("zigzag", "beside_left", "dense"),
    ("random", "beside_right", "dense"),
]


def test_the_smoke_suite_written_out():
    smoke = get_suite("smoke")
    assert (smoke.name, smoke.version, smoke.base_seed) == ("smoke", 1, 900_000)
    assert smoke.description == "a small subset of the v1 grid, for tests"
    expected = [EpisodeSpec(i, *cell, 900_000 + i) for i, cell in enumerate(SMOKE_CELLS)]
    assert list(smoke.episodes) == expected
    # its docstring's promise: each route and placement twice, each density 3 times or more
    assert Counter(e.route_type for e in smoke.episodes) == dict.fromkeys(ROUTE_TYPES, 2)
    assert Counter(e.start_placement for e in smoke.episodes) == dict.fromkeys(START_PLACEMENTS, 2)
    assert min(Counter(e.density for e in smoke.episodes).values()) >= 3


def test_v1_is_the_grid_in_its_nesting_order_with_seeds_from_100000():
    v1 = get_suite("v1")
    assert (v1.name, v1.version, v1.base_seed, len(v1)) == ("v1", 1, 100_000, 150)
    assert v1.description.endswith("x 2 seeds; frozen")
    i = 0
    for route in ROUTE_TYPES:
        for placement in START_PLACEMENTS:
            for density in DENSITIES:
                for _ in range(2):
                    assert v1.episodes[i] == EpisodeSpec(i, route, placement, density, 100_000 + i)
                    i += 1
    assert suite_names() == ["v1", "smoke"]


def test_a_small_grid_by_hand():
    suite = grid_suite("g", 3, 50, 1, routes=("zigzag",), placements=("far", "ahead"))
    assert suite.description == "" and (suite.name, suite.version, suite.base_seed) == (
        "g",
        3,
        50,
    )
    cells = [(e.index, e.start_placement, e.density, e.seed) for e in suite.episodes]
    assert cells == [
        (0, "far", "none", 50),
        (1, "far", "sparse", 51),
        (2, "far", "dense", 52),
        (3, "ahead", "none", 53),
        (4, "ahead", "sparse", 54),
        (5, "ahead", "dense", 55),
    ]
    assert [e.n_obstacles for e in suite.episodes[:3]] == [0, 4, 10]
    assert suite.episodes[0].to_dict() == {
        "index": 0,
        "route_type": "zigzag",
        "start_placement": "far",
        "density": "none",
        "seed": 50,
    }


def test_a_reseeded_suite_keeps_its_cells_and_takes_new_seeds():
    smoke = get_suite("smoke")
    other = smoke.reseeded(7)
    assert (other.name, other.version, other.base_seed) == ("smoke@seed7", 1, 7)
    assert other.description == smoke.description
    for a, b in zip(smoke.episodes, other.episodes, strict=True):
        assert b == dataclasses.replace(a, seed=7 + a.index)
    assert get_suite("smoke@seed7") == other
    assert other.fingerprint() != smoke.fingerprint()


def test_every_keeps_each_strides_episode_from_the_first():
    v1 = get_suite("v1")
    third = v1.every(3)
    assert third.name == "v1/every3" and len(third) == 50
    assert third.episodes == v1.episodes[::3]
    assert (third.version, third.description, third.base_seed) == (1, v1.description, 100_000)
    assert {e.density for e in third.episodes} == {"none", "sparse"}  # as its docstring says
    assert v1.every(1).episodes == v1.episodes
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match=f"stride must be an integer >= 1, got {bad}"):
            v1.every(bad)


def test_describe_is_a_header_and_one_row_per_episode():
    smoke = get_suite("smoke")
    lines = smoke.describe().splitlines()
    assert lines[0] == (
        f"suite smoke (version 1): 10 episodes, base seed 900000, fingerprint {smoke.fingerprint()}"
    )
    assert lines[1] == "a small subset of the v1 grid, for tests"
    assert lines[2] == "densities: none = 0 obstacles, sparse = 4 obstacles, dense = 10 obstacles"
    assert lines[3] == ""
    assert lines[4].split() == ["index", "route", "placement", "density", "seed"]
    assert lines[5].split() == ["0", "straight", "ahead", "none", "900000"]
    assert lines[-1].split() == ["9", "random", "beside_right", "dense", "900009"]
    assert len(lines) == 5 + 10
    plain = Suite("x", 2, smoke.episodes[:1]).describe().splitlines()
    assert plain[1].startswith("densities:")  # no description line


def test_the_fingerprint_is_the_hash_of_the_specs():
    smoke = get_suite("smoke")
    rows = [
        f'{{"density": "{e.density}", "index": {e.index}, "route_type": "{e.route_type}", '
        f'"seed": {e.seed}, "start_placement": "{e.start_placement}"}}'
        for e in smoke.episodes
    ]
    text = "[" + ", ".join(rows) + "]"
    assert smoke.fingerprint() == hashlib.sha256(text.encode()).hexdigest()[:16]
    first = smoke.episodes[0]
    for change in ({"seed": 1}, {"density": "dense"}, {"route_type": "zigzag"}):
        moved = Suite("smoke", 1, (dataclasses.replace(first, **change),) + smoke.episodes[1:])
        assert moved.fingerprint() != smoke.fingerprint()


def test_the_registry_names_what_it_does_not_know():
    with pytest.raises(KeyError, match="unknown suite 'v9'; known suites: v1, smoke"):
        get_suite("v9")
    with pytest.raises(KeyError, match="the part after '@seed' must be a seed >= 0"):
        get_suite("v1@seedx")
    assert get_suite("v1@seed0").episodes[3].seed == 3


def test_training_suites_refuse_v1_and_unknown_names():
    message = (
        "^eval_suite 'v1' would pick checkpoints on the final score: use smoke or a re-drawn v1 "
        "such as v1@seed1000$"
    )
    with pytest.raises(ConfigError, match=message):
        check_training_suite("v1")
    with pytest.raises(ConfigError, match="eval_suite: unknown suite 'nope'"):
        check_training_suite("nope")
    check_training_suite("smoke")
    check_training_suite("v1@seed1000")


def test_suite_config_pins_the_family_and_the_overrides_win():
    spec = EpisodeSpec(0, "zigzag", "far", "sparse", 5)
    base = EnvConfig(robot_action="goal")
    config = suite_config(spec, base)
    sc = config.scenario
    assert (sc.route_type, sc.start_placement, tuple(sc.n_obstacles)) == ("zigzag", "far", (4, 4))
    assert config.robot_action == "goal"  # the rest is the base config's
    assert suite_config(spec).robot_action == EnvConfig().robot_action
    over = suite_config(spec, base, {"scenario.n_obstacles": 7, "max_steps": 50})
    assert tuple(over.scenario.n_obstacles) == (7, 7) and over.max_steps == 50
    config_, scenario = suite_scenario(spec, base, {"max_steps": 50})
    assert config_.max_steps == 50 and scenario.seed == 5
    assert scenario.route_type == "zigzag" and len(scenario.circles) + len(scenario.boxes) == 4


def test_the_scenario_digest_sees_every_array():
    _, scenario = suite_scenario(EpisodeSpec(0, "random", "ahead", "dense", 11))
    digest = scenario_digest(scenario)
    assert len(digest) == 16 and digest == scenario_digest(scenario)
    for name in ("route", "person_start", "robot_start", "circles", "boxes"):
        array = getattr(scenario, name).copy()
        array.flat[-1] += 1e-12
        assert scenario_digest(dataclasses.replace(scenario, **{name: array})) != digest, name
    moving = np.ones((1, 6))
    assert scenario_digest(dataclasses.replace(scenario, moving=moving)) != digest
    assert scenario_digest(dataclasses.replace(scenario, seed=12)) != digest
    assert scenario_digest(dataclasses.replace(scenario, start_placement="far")) != digest
