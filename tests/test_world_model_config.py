"""``WorldModelConfig`` bound by bound: each accepted on its edge and refused past it, the
message in full; the controller's goal box; the evaluation env; dicts; replace."""

from __future__ import annotations

import math

import pytest

from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.config import EnvConfig
from tests.helpers import refused


def test_mode_and_where_the_controller_trains():
    assert WorldModelConfig(mode="velocity").mode == "velocity"
    with refused("mode must be one of ('velocity', 'goal'), got 'wheels'"):
        WorldModelConfig(mode="wheels")
    for where in ("dream", "real"):
        assert WorldModelConfig(controller_in=where).controller_in == where
    with refused("controller_in must be 'dream' or 'real', got 'moon'"):
        WorldModelConfig(controller_in="moon")


def test_the_population_holds_at_least_two_candidates():
    assert WorldModelConfig(popsize=2, correlation_candidates=2).popsize == 2
    with refused("popsize must be >= 2 (CMA-ES), got 1"):
        WorldModelConfig(popsize=1, correlation_candidates=2)


def test_round_zero_needs_two_episodes():
    assert WorldModelConfig(random_episodes=2, noisy_heuristic_episodes=0).random_episodes == 2
    assert WorldModelConfig(random_episodes=1, noisy_heuristic_episodes=1).random_episodes == 1
    with refused("round 0 needs at least 2 episodes (one to train, one to validate)"):
        WorldModelConfig(random_episodes=1, noisy_heuristic_episodes=0)


OPEN_UNIT = [0.0, 1.0, 1.5, math.nan]
OPEN_LOOP = "rnn_open_loop_weight must be a finite number >= 0"


@pytest.mark.parametrize(
    ("field", "good", "bad", "message"),
    [
        ("validation_fraction", [0.01, 0.99], OPEN_UNIT, "validation_fraction must lie in (0, 1)"),
        ("done_threshold", [0.01, 0.99], OPEN_UNIT, "done_threshold must lie in (0, 1)"),
        ("rnn_open_loop_weight", [0.0, 2.0], [-0.1, math.inf], OPEN_LOOP),
    ],
)  # fmt: skip
def test_fractions_and_weights(field, good, bad, message):
    for value in good:
        assert getattr(WorldModelConfig(**{field: value}), field) == value
    for value in bad:
        with refused(f"{message}, got {value}"):
            WorldModelConfig(**{field: value})


def test_the_dream_real_correlation_sample():
    assert WorldModelConfig(popsize=8, correlation_candidates=2).correlation_candidates == 2
    assert WorldModelConfig(popsize=8, correlation_candidates=8).correlation_candidates == 8
    assert WorldModelConfig(correlation_episodes=1).correlation_episodes == 1
    message = "correlation_candidates must lie in [2, popsize] and correlation_episodes >= 1"
    for changes in (
        {"popsize": 8, "correlation_candidates": 1},
        {"popsize": 8, "correlation_candidates": 9},
        {"correlation_episodes": 0},
    ):
        with refused(message):
            WorldModelConfig(**changes)


def test_the_controllers_goal_box():
    box = WorldModelConfig(goal_box=(-1.0, 4.0, -2.5, 2.5)).controller_box()
    assert box == ([-0.2, -0.5], [0.8, 0.5])
    assert WorldModelConfig().controller_box() is None
    with refused(
        "goal_box (4.0, -1.0, -2.5, 2.5) must be two ordered ranges within +-goal_range (5.0 m)"
    ):
        WorldModelConfig(goal_box=(4.0, -1.0, -2.5, 2.5))


def test_the_evaluation_env():
    assert WorldModelConfig(mode="velocity").eval_config() == EnvConfig(robot_action="velocity")
    shorter = WorldModelConfig(eval_overrides={"max_steps": 50}).eval_config()
    assert shorter == EnvConfig(robot_action="goal", max_steps=50)


def test_dicts_back_and_forth_and_replace():
    config = WorldModelConfig(goal_box=(-1.0, 4.0, -2.5, 2.5), popsize=8, correlation_candidates=4)
    data = config.to_dict()
    assert data["goal_box"] == [-1.0, 4.0, -2.5, 2.5] and "GOAL_BOX" not in data
    back = WorldModelConfig.from_dict(data)
    assert back == config and back.goal_box == (-1.0, 4.0, -2.5, 2.5)
    assert WorldModelConfig().to_dict()["goal_box"] is None
    with refused("unknown WorldModelConfig fields: ['zeta']"):
        WorldModelConfig.from_dict({"zeta": 1})
    assert config.replace(seed=5).seed == 5 and config.replace(seed=5).popsize == 8
    with refused("popsize must be >= 2 (CMA-ES), got 1"):
        config.replace(popsize=1)
