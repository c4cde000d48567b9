"""``MCTSConfig``: every setting accepted at the edge of its range and refused just past it
with a message that names it and the value, the goal set's reach against the env's goal
range, the leaf rollout's length and the widening order derived here by sorting."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from fa_marl.algos.mcts.config import MCTSConfig
from fa_marl.config import ConfigError, EnvConfig

INF, NAN = float("inf"), float("nan")

#: (setting, a value at the edge of its range, a value just past it, the refusal's message)
EDGES = [
    *[
        (key, 1, 0, f"mcts {key} must be an integer >= 1, got 0")
        for key in ("n_simulations", "batch", "period_steps", "depth", "replan_every")
    ],
    ("n_simulations", 2.0, 1.5, "mcts n_simulations must be an integer >= 1, got 1.5"),
    ("gamma", 1.0, 1.001, "mcts gamma must lie in (0, 1], got 1.001"),
    ("gamma", 1e-9, 0.0, "mcts gamma must lie in (0, 1], got 0.0"),
    ("exploration", 0.0, -1e-9, "mcts exploration must be >= 0, got -1e-09"),
    ("exploration", 1e9, INF, "mcts exploration must be >= 0, got inf"),
    ("virtual_loss", 0.0, -0.01, "mcts virtual_loss must lie in [0, 2], got -0.01"),
    ("virtual_loss", 2.0, 2.01, "mcts virtual_loss must lie in [0, 2], got 2.01"),
    ("rollout_s", 0.0, -0.1, "mcts rollout_s must be >= 0 s, got -0.1"),
    ("rollout_s", 60.0, INF, "mcts rollout_s must be >= 0 s, got inf"),
    ("widening", 1.0, 1.01, "mcts widening must lie in (0, 1] or be None, got 1.01"),
    ("widening", 1e-3, 0.0, "mcts widening must lie in (0, 1] or be None, got 0.0"),
    ("widening", None, NAN, "mcts widening must lie in (0, 1] or be None, got nan"),
    ("zone_bonus", 0.0, -0.1, "mcts zone_bonus must lie in [0, 2], got -0.1"),
    ("zone_bonus", 2.0, 2.1, "mcts zone_bonus must lie in [0, 2], got 2.1"),
    ("zone_bonus", 1.0, NAN, "mcts zone_bonus must lie in [0, 2], got nan"),
    ("collision_margin", 0.0, -0.01, "mcts collision_margin must be >= 0 m, got -0.01"),
    ("collision_margin", 1.5, NAN, "mcts collision_margin must be >= 0 m, got nan"),
    ("time_budget_s", 1e-6, 0.0, "mcts time_budget_s must be > 0 s or None, got 0.0"),
    ("time_budget_s", None, -1.0, "mcts time_budget_s must be > 0 s or None, got -1.0"),
    ("turn_gain", 1e-6, 0.0, "mcts turn_gain must be > 0, got 0.0"),
    ("turn_gain", 50.0, INF, "mcts turn_gain must be > 0, got inf"),
    ("lead_time", 0.0, -0.1, "mcts lead_time must be >= 0 s, got -0.1"),
    ("lead_time", 10.0, NAN, "mcts lead_time must be >= 0 s, got nan"),
    ("lead_s", (0.1, 3.0), (0.1, -1.0), "mcts lead_s must list seconds > 0, got (0.1, -1.0)"),
    ("lead_s", (1.0,), (1.0, 0.0), "mcts lead_s must list seconds > 0, got (1.0, 0.0)"),
    ("lead_s", (), (INF,), "mcts lead_s must list seconds > 0, got (inf,)"),
    ("ahead", (0.5, -2.0), (0.5, NAN), "mcts ahead must be finite distances in m, got (0.5, nan)"),
    ("lateral", (0.0,), (INF,), "mcts lateral must be finite distances in m, got (inf,)"),
    (
        "default_goal",
        (-1.0, 2.0),
        (1.5, -INF),
        "mcts default_goal must be finite distances in m, got (1.5, -inf)",
    ),
    ("ahead", (1.0,), (), "mcts needs a non-empty goal set: ahead and lateral must list values"),
    ("lateral", (1.0,), (), "mcts needs a non-empty goal set: ahead and lateral must list values"),
    (
        "leaf_goal",
        "hold",
        "keep",
        "mcts leaf_goal must be one of ('default', 'hold'), got 'keep'",
    ),
    (
        "obstacle_contact",
        "penalty",
        "bounce",
        "mcts obstacle_contact must be one of ('end', 'penalty'), got 'bounce'",
    ),
]


@pytest.mark.parametrize("key, edge, past, message", EDGES, ids=[f"{e[0]}={e[2]!r}" for e in EDGES])
def test_each_setting_is_accepted_at_its_edge_and_refused_past_it_by_name(key, edge, past, message):
    assert getattr(MCTSConfig().with_overrides(**{key: edge}), key) == edge
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        MCTSConfig().with_overrides(**{key: past})


def test_lists_become_tuples_and_unknown_settings_are_named():
    config = MCTSConfig().with_overrides(ahead=[1.0, 2.0], lead_s=[0.5])
    assert config.ahead == (1.0, 2.0) and config.lead_s == (0.5,)
    with pytest.raises(ConfigError, match=r"^unknown mcts settings \['depht', 'gama'\]; known: "):
        MCTSConfig().with_overrides(gama=0.9, depht=2)


def test_the_goal_set_may_reach_the_goal_range_and_no_further():
    env = EnvConfig(robot_action="goal")
    reach = env.goal_range
    MCTSConfig(ahead=(reach,), lateral=(0.0,)).check_env(env)  # exactly at the range
    MCTSConfig(ahead=(1.0,), lateral=(-reach,)).check_env(env)
    message = (
        f"mcts goals reach {reach + 0.5} m but the env's goal actions stop at goal_range={reach} m"
    )
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}$"):
        MCTSConfig(ahead=(1.0,), lateral=(0.0,), default_goal=(-(reach + 0.5), 0.0)).check_env(env)


def test_the_leaf_rollout_and_the_horizon_in_control_steps():
    config = MCTSConfig(rollout_s=3.0, depth=3, period_steps=4)
    assert config.tail_steps(0.1) == 30 and config.tail_steps(0.2) == 15
    assert config.horizon_steps(0.1) == 3 * 4 + 30
    assert MCTSConfig(rollout_s=0.0).tail_steps(0.1) == 0


def test_lead_goals_extend_the_goal_set_by_the_default_goal_with_step_leads():
    config = MCTSConfig(ahead=(1.0, 2.0), lateral=(0.0,), lead_s=(0.5, 1.26))
    assert config.n_actions == 4
    assert config.goals() == [(1.0, 0.0), (2.0, 0.0), (1.5, 0.0), (1.5, 0.0)]
    assert config.goal_leads(0.1) == [0, 0, 5, 13]


def test_widening_order_sorts_by_distance_then_index():
    config = MCTSConfig()
    goals = config.goals()
    want = [
        sorted(range(len(goals)), key=lambda b: (math.dist(goals[a], goals[b]), b))
        for a in range(len(goals))
    ]
    np.testing.assert_array_equal(config.widening_order(), want)
