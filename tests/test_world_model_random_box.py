"""Round 0's random goals drawn from C's goal box (``WorldModelConfig.random_in_box``).

The box in action units is recomputed here from metres (the env's goal range is 5 m), and
the draws are checked against it, not against the collector's own bounds.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.data import Job, run_jobs
from fa_marl.config import ConfigError, EnvConfig
from tests.test_world_model import tiny_config
from tests.test_world_model_scaled_m import command_line_config

BOX_M = (-1.0, 4.0, -2.5, 2.5)  #: ahead min, ahead max, left min, left max (m)
LOW, HIGH = np.array([-0.2, -0.5]), np.array([0.8, 0.5])  #: BOX_M / 5 m, by hand


def _held_goals(actions: np.ndarray, hold: int) -> np.ndarray:
    """The distinct goals of a random episode, one per hold (checking each is held)."""
    for start in range(0, len(actions), hold):
        block = actions[start : start + hold]
        assert (block == block[0]).all()
    return actions[::hold]


def test_random_goals_in_a_box_stay_in_it_and_reach_across_it():
    config = EnvConfig(robot_action="goal").with_overrides({"max_steps": 200})
    jobs = [
        Job(seed, "random", hold_steps=2, random_box=(tuple(LOW), tuple(HIGH))) for seed in (3, 4)
    ]
    goals = np.concatenate([_held_goals(r["actions"], 2) for r in run_jobs(config, jobs)])
    assert len(goals) >= 40
    assert np.all(goals >= LOW) and np.all(goals <= HIGH)
    # spread over the whole box, not a corner of it: each axis's draws cover most of its range
    spread = (goals.max(0) - goals.min(0)) / (HIGH - LOW)
    assert np.all(spread > 0.8)
    # the default draws still span the whole [-1, 1]: some fall outside the box
    whole = run_jobs(config, [Job(3, "random", hold_steps=2)])[0]["actions"]
    outside = (whole < LOW) | (whole > HIGH)
    assert outside.any(axis=1).mean() > 0.3


def test_round_0_hands_the_random_jobs_the_goal_box_only_when_asked(monkeypatch):
    from fa_marl.algos.world_model import train as train_module

    seen = []

    def recording(env_config, jobs, **_):
        seen.append(list(jobs))
        return []

    monkeypatch.setattr(train_module, "run_jobs", recording)
    monkeypatch.setattr(train_module, "to_episodes", lambda results: results)
    for in_box in (False, True):
        cfg = tiny_config(goal_box=BOX_M, random_in_box=in_box)
        train_module.collect_round(cfg, 0, None, None, None, None, None)
    plain, boxed = seen
    assert [j.behaviour for j in boxed] == ["random"] * 2 + ["noisy-heuristic"] * 2
    assert all(j.random_box is None for j in plain)
    for job in boxed:
        np.testing.assert_allclose(job.random_box, (LOW, HIGH), atol=1e-12)
    # everything else about the jobs is the same
    assert [(j.seed, j.behaviour, j.action_noise, j.hold_steps) for j in plain] == [
        (j.seed, j.behaviour, j.action_noise, j.hold_steps) for j in boxed
    ]


def test_random_in_box_without_a_box_is_refused():
    message = "random_in_box draws from goal_box: set a goal_box"
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        WorldModelConfig(random_in_box=True)
    assert WorldModelConfig(random_in_box=True, goal_box=BOX_M).random_in_box


def test_the_flag_reaches_the_config(monkeypatch, tmp_path):
    options = ["--goal-box=-1,4,-2.5,2.5", "--random-in-box"]
    assert command_line_config(monkeypatch, tmp_path, *options) == (
        0,
        WorldModelConfig(goal_box=BOX_M, random_in_box=True),
    )
    # refused by the config, before any work
    assert command_line_config(monkeypatch, tmp_path, "--random-in-box") == (2, None)
