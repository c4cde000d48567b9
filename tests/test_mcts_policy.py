"""The MCTS policies' wiring: every search setting reaches the config, the tree, the robot
model and the rollout; the obstacles each variant plans with; the first decision of a policy
never reset; the goals recorded for the renderer (recomputed here around the person's pose);
the search log's rows field by field; the candidates' shades on hand-set searches; the
description of each variant; each refusal in full."""

from __future__ import annotations

import inspect
import json
import math

import numpy as np
import pytest

from fa_marl.algos.mcts import policy as policy_module
from fa_marl.algos.mcts.tree import SearchResult
from fa_marl.algos.policies import make_policy
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import FollowAheadEnv
from tests.contract_helpers import make_scenario
from tests.helpers import exactly

GOAL = EnvConfig(robot_action="goal")
CHEAP = {"n_simulations": 16, "batch": 8}


def live_env(seed: int = 3) -> FollowAheadEnv:
    env = FollowAheadEnv(GOAL)
    scenario = make_scenario(person_start=(6.0, 6.0, 0.3), robot_start=(7.2, 6.6, 0.3), seed=seed)
    env.reset(seed=seed, options={"scenario": scenario})
    return env


SETTINGS = {
    "depth": 3,
    "period_steps": 4,
    "gamma": 0.9,
    "exploration": 0.2,
    "virtual_loss": 0.1,
    "rollout_s": 2.0,
    "collision_margin": 0.2,
    "obstacle_contact": "penalty",
    "zone_bonus": 0.5,
    "robot_model": "unicycle",  # whose gains follow
    "turn_gain": 1.1,
    "lead_time": 1.0,
}


def test_every_search_setting_reaches_the_config_tree_and_robot_model():
    policy = make_policy("mcts-cv", GOAL, **CHEAP, **SETTINGS)
    for key, value in SETTINGS.items():
        assert getattr(policy.settings, key) == value, key
    tree = policy.tree
    assert (tree.depth, tree.period, tree.gamma, tree.virtual_loss) == (3, 4, 0.9, 0.1)
    assert tree.score.c == 0.2
    assert tree.horizon == 3 * 4 + 20  # the tree's steps, then the 2 s rollout
    assert policy.robot_model.turn_gain == 1.1 and policy.robot_model.lead_steps == 10.0


def test_the_rollout_is_built_with_the_settings_and_the_variants_obstacles(monkeypatch):
    built, asked = [], []
    real_rollout, real_obstacles = policy_module.Rollout, policy_module.robot_obstacles

    def rollout(*args):
        built.append(args)
        return real_rollout(*args)

    def obstacles(env, ground_truth=False):
        asked.append(ground_truth)
        return real_obstacles(env, ground_truth=ground_truth)

    monkeypatch.setattr(policy_module, "Rollout", rollout)
    monkeypatch.setattr(policy_module, "robot_obstacles", obstacles)
    policies = [make_policy(name, GOAL, **CHEAP, **SETTINGS) for name in ("mcts-cv", "mcts-oracle")]
    for policy in policies:
        policy.reset(seed=3)
        policy.act(np.zeros(111), live_env())
    assert asked == [False, True]  # only the oracle reads the true obstacles
    given = inspect.signature(real_rollout).bind(*built[0]).arguments
    assert given["robot_model"] is policies[0].robot_model
    assert (given["period"], given["collision_margin"], given["obstacle_contact"]) == (
        4,
        0.2,
        "penalty",
    )
    assert (given["zone_bonus"], given["leaf_goal"]) == (0.5, "default")
    np.testing.assert_array_equal(given["goals"], policies[0].goal_offsets)


def test_the_time_budget_counts_from_the_search_start():
    policy = make_policy("mcts-cv", GOAL, time_budget_s=60.0, **CHEAP)
    policy.reset(seed=3)
    policy.act(np.zeros(111), live_env())
    search = policy.last_search
    assert search["simulations"] == CHEAP["n_simulations"]  # far inside a minute
    assert search["elapsed_s"] > 0.0


def test_a_policy_never_reset_searches_at_its_first_step_and_logs_under_none(tmp_path):
    policy = make_policy("mcts-cv", GOAL, log_search=str(tmp_path), **CHEAP)
    assert policy.last_search is None and policy.render_candidates() is None
    policy.act(np.zeros(111), live_env())
    assert policy.last_search["step"] == 0
    assert (tmp_path / "search-None.jsonl").is_file()


def test_the_goals_recorded_are_the_goal_set_around_the_person_now():
    policy = make_policy("mcts-cv", GOAL, ahead=[1.0, 2.0], lateral=[-0.5, 0.5], **CHEAP)
    env = live_env()
    for _ in range(6):  # the person walks and turns: its forecast moves on from now
        env.step({"robot_0": np.array([0.3, 0.0]), "human_0": np.array([0.8, 0.5])})
    policy.reset(seed=3)
    policy.act(np.zeros(111), env)
    assert (
        np.abs(policy.last_search["forecast"][1] - policy.last_search["forecast"][0]).max() > 0.01
    )
    x, y, th = env.world.poses()[1]
    c, s = math.cos(th), math.sin(th)
    offsets = [(1.0, -0.5), (1.0, 0.5), (2.0, -0.5), (2.0, 0.5)]
    want = [(x + a * c - b * s, y + a * s + b * c) for a, b in offsets]
    np.testing.assert_allclose(policy.last_search["goals_world"], want, atol=1e-9)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_chosen_goal_beyond_the_goal_range_is_clipped(monkeypatch, sign):
    # the config refuses goal sets past goal_range; a lead goal (lead_s), sent as its offset
    # from the person now, can reach past it: stood in for by a far first goal
    policy = make_policy("mcts-cv", GOAL, **CHEAP)
    policy.goal_offsets = np.array([[sign * 9.0, -sign * 8.0], [1.5, 0.0]])
    policy.reset(seed=3)

    def first_goal(env):
        return SearchResult(0, np.ones(2), np.zeros(2), np.zeros(2), 1, 2, 0.0)

    monkeypatch.setattr(policy, "search", first_goal)
    np.testing.assert_array_equal(policy.act(np.zeros(111), live_env()), [sign, -sign])


def test_reset_forgets_the_last_search():
    policy = make_policy("mcts-cv", GOAL, **CHEAP)
    policy.reset(seed=3)
    policy.act(np.zeros(111), live_env())
    assert policy.render_candidates() is not None
    policy.reset(seed=4)
    assert policy.last_search is None and policy.render_candidates() is None


def test_the_search_log_rows_field_by_field(tmp_path):
    policy = make_policy("mcts-cv", GOAL, log_search=str(tmp_path / "logs" / "run"), **CHEAP)
    policy.reset(seed=7)
    env = live_env()
    searches = []
    for _ in range(3):  # searches at steps 0 and 2
        policy.act(np.zeros(111), env)
        if policy.last_search["step"] == env.steps:
            searches.append(dict(policy.last_search))
        env.step({"robot_0": np.array([0.3, 0.0]), "human_0": np.zeros(2)})
    rows = [json.loads(line) for line in (tmp_path / "logs" / "run" / "search-7.jsonl").open()]
    assert [r["step"] for r in rows] == [0, 2] and len(searches) == 2
    for row, search in zip(rows, searches):
        assert set(row) == {
            "step", "chosen", "goal_person", "visits", "values", "best_returns", "simulations",
            "elapsed_s",
        }  # fmt: skip
        assert row["chosen"] == search["chosen"]
        assert row["goal_person"] == policy.goal_offsets[search["chosen"]].tolist()
        assert row["visits"] == [int(v) for v in search["visits"]]
        assert all(type(v) is int for v in row["visits"])
        for key in ("values", "best_returns"):
            assert row[key] == [
                None if not math.isfinite(v) else round(float(v), 5) for v in search[key]
            ]
        # the default choice: the goal whose best path is the best
        assert row["chosen"] == int(np.nanargmax(search["best_returns"]))
        assert row["simulations"] == CHEAP["n_simulations"]
        assert row["elapsed_s"] == round(search["elapsed_s"], 5)


def test_unvisited_goals_are_logged_as_null(tmp_path):
    policy = make_policy("mcts-cv", GOAL, log_search=str(tmp_path), **CHEAP)
    policy._seed = 1
    record = {
        "step": 4,
        "chosen": 1,
        "visits": np.array([0.0, 3.0]),
        "values": np.array([np.nan, 0.123456789]),
        "best_returns": np.array([np.nan, 0.987654321]),
        "simulations": 3,
        "elapsed_s": 0.0123456789,
    }
    policy._log(record)
    policy._log(record)  # appended, not replaced
    lines = (tmp_path / "search-1.jsonl").read_text().splitlines()
    assert len(lines) == 2
    assert json.loads(lines[0]) == {
        "step": 4,
        "chosen": 1,
        "goal_person": policy.goal_offsets[1].tolist(),
        "visits": [0, 3],
        "values": [None, 0.12346],
        "best_returns": [None, 0.98765],
        "simulations": 3,
        "elapsed_s": 0.01235,
    }


def test_candidates_are_shaded_by_the_value_their_choice_ranks():
    """Under ``best_path`` (the default) a goal's shade is its best path's return, under
    ``visits`` its mean return; the chosen goal of a real search is the brightest."""
    policy = make_policy("mcts-cv", GOAL, **CHEAP)
    goals = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    policy.last_search = {
        "goals_world": goals,
        "values": np.array([0.9, 0.1, np.nan]),
        "best_returns": np.array([0.2, 0.6, np.nan]),
    }
    np.testing.assert_allclose(policy.render_candidates()[:, 2], [0.0, 1.0, 0.0])
    policy.reset(seed=3)
    policy.act(np.zeros(111), live_env())
    shade = policy.render_candidates()[:, 2]
    assert shade[policy.last_search["chosen"]] == 1.0


def test_candidates_are_shaded_by_value_over_the_visited_goals():
    policy = make_policy("mcts-cv", GOAL, final="visits", **CHEAP)
    goals = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]])
    policy.last_search = {"goals_world": goals, "values": np.array([0.2, np.nan, 1.0, 0.6])}
    out = policy.render_candidates()
    assert out.shape == (4, 3)
    np.testing.assert_array_equal(out[:, :2], goals)
    np.testing.assert_allclose(out[:, 2], [0.0, 0.0, 1.0, 0.5], atol=1e-12)
    policy.last_search = {"goals_world": goals[:2], "values": np.array([0.4, 0.4])}
    np.testing.assert_array_equal(policy.render_candidates()[:, 2], [1.0, 1.0])  # all equal
    policy.last_search = {"goals_world": goals[:2], "values": np.array([np.nan, np.nan])}
    np.testing.assert_array_equal(policy.render_candidates()[:, 2], [0.0, 0.0])  # none visited
    policy.last_search = {"goals_world": goals[:3], "values": np.array([-2.0, np.nan, -1.0])}
    np.testing.assert_allclose(policy.render_candidates()[:, 2], [0.0, 0.0, 1.0])


def test_each_variant_describes_its_model_and_settings():
    cv = make_policy("mcts-cv", GOAL, **CHEAP).describe()
    assert set(cv) == {"person_model", "scan", "settings", "robot_checkpoint"}
    assert cv["robot_checkpoint"] == "fa_marl/checkpoints/robot_mlp_v1.pt"
    assert cv["person_model"] == "cv" and cv["scan"] is None
    assert cv["settings"]["n_simulations"] == 16 and cv["settings"]["batch"] == 8
    assert cv["settings"]["ahead"] == [0.75, 1.25, 1.75, 2.25]  # tuples as lists (JSON)
    assert cv["settings"]["lateral"] == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert isinstance(cv["settings"]["default_goal"], list)
    hinn = make_policy("mcts-hinn", GOAL, scan="person", **CHEAP).describe()
    assert hinn["person_model"] == "hinn" and hinn["scan"] == "person"
    assert hinn["hinn"]["checkpoint"].endswith("hinn_v1.pt")
    track = make_policy("mcts", GOAL, **CHEAP).describe()
    assert track["person_model"] == "track" and track["scan"] is None
    assert track["track_model"]["checkpoint"] == "fa_marl/checkpoints/track_v1.pt"
    # the file's spec (written before robot_history existed) and that field's default
    assert shipped_spec("track_v1.pt").items() <= track["track_model"]["spec"].items()
    assert track["track_model"]["spec"]["robot_history"] is False
    reactive = make_policy("mcts-reactive", GOAL, **CHEAP).describe()
    assert reactive["track_model"]["checkpoint"] == "fa_marl/checkpoints/track_robot_v1.pt"
    assert reactive["track_model"]["spec"]["robot_history"] is True


def shipped_spec(name: str) -> dict:
    """The spec stored in a shipped track checkpoint, read with torch (not the loader)."""
    import torch

    from fa_marl.algos.checkpointed import SHIPPED_DIR

    payload = torch.load(SHIPPED_DIR / name, weights_only=True)
    return payload["spec"]


def test_a_checkpoint_for_a_model_that_takes_none_is_refused():
    message = "checkpoint is a person model's; person_model='cv' takes none"
    with pytest.raises(ConfigError, match=exactly(message)):
        make_policy("mcts-cv", GOAL, checkpoint="x.pt")


class NoWorld:
    world = None


@pytest.mark.parametrize("env", [None, object(), NoWorld()], ids=["none", "no world", "not reset"])
def test_act_needs_the_live_reset_env(env):
    policy = make_policy("mcts-cv", GOAL, **CHEAP)
    message = (
        "the mcts policies plan from the live, reset env (the robot's pose and lidar, the "
        "person's tracked pose): act() needs it"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        policy.act(np.zeros(111), env)
