"""Tests for the evaluation suite, the runner, the run folder and the oracle policy."""

from __future__ import annotations

import hashlib
import itertools
import json
import math

import numpy as np
import pytest

from fa_marl.algos.policies import make_policy, policy_names
from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.evaluation.metrics import aggregate
from fa_marl.evaluation.run_folder import RunFolderError, load_run, write_run
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import (
    DENSITIES,
    DENSITY_OBSTACLES,
    Suite,
    get_suite,
    scenario_digest,
    suite_scenario,
)
from fa_marl.evaluation.summary import SUMMARY_KEYS, summarize
from fa_marl.evaluation.tables import summary_table

V1_FINGERPRINT = "f2661aacd48659e2"
"""The frozen v1 episode list. If this test fails, v1 was changed: revert, and name the new
suite v2 instead."""


# -- suite ----------------------------------------------------------------------------------
def test_v1_is_frozen():
    assert get_suite("v1").fingerprint() == V1_FINGERPRINT


def test_v1_covers_the_full_grid():
    v1 = get_suite("v1")
    assert len(v1) >= 100
    assert [e.index for e in v1.episodes] == list(range(len(v1)))
    cells = {(e.route_type, e.start_placement, e.density) for e in v1.episodes}
    assert cells == set(itertools.product(ROUTE_TYPES, START_PLACEMENTS, DENSITIES))
    seeds = [e.seed for e in v1.episodes]
    assert len(set(seeds)) == len(seeds)


def test_smoke_covers_every_route_placement_and_density():
    smoke = get_suite("smoke")
    assert 6 <= len(smoke) <= 10
    assert {e.route_type for e in smoke.episodes} == set(ROUTE_TYPES)
    assert {e.start_placement for e in smoke.episodes} == set(START_PLACEMENTS)
    assert {e.density for e in smoke.episodes} == set(DENSITIES)


@pytest.mark.parametrize("name", ["v1", "smoke"])
def test_suite_scenarios_are_deterministic_and_match_their_specs(name):
    suite = get_suite(name)
    assert get_suite(name) == suite
    for spec in suite.episodes:
        config_a, a = suite_scenario(spec)
        config_b, b = suite_scenario(spec)
        assert config_a == config_b
        assert scenario_digest(a) == scenario_digest(b)
        for field in ("route", "person_start", "robot_start", "circles", "boxes", "moving"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.route_type == spec.route_type
        assert a.start_placement == spec.start_placement
        assert a.n_obstacles == DENSITY_OBSTACLES[spec.density]
        assert a.seed == spec.seed


def test_unknown_suite_lists_the_known_ones():
    with pytest.raises(KeyError, match="known suites: v1, smoke"):
        get_suite("v0")


def test_reseeded_suite_is_renamed_and_keeps_the_grid():
    v1 = get_suite("v1")
    other = v1.reseeded(7)
    assert other.name == "v1@seed7"
    assert [e.seed for e in other.episodes] == [7 + i for i in range(len(v1))]
    assert [(e.route_type, e.density) for e in other.episodes] == [
        (e.route_type, e.density) for e in v1.episodes
    ]
    assert other.fingerprint() != v1.fingerprint()


def test_every_third_episode_keeps_the_grid_mix():
    """v1 is 5 routes x 5 starts x 6 of each (150 episodes): every 3rd
    keeps 10 of each route and of each start."""
    v1 = get_suite("v1").reseeded(1000)
    third = v1.every(3)
    assert third.name == "v1@seed1000/every3"
    assert [e.index for e in third.episodes] == list(range(0, 150, 3))
    assert [e.seed for e in third.episodes] == [1000 + i for i in range(0, 150, 3)]
    for key in ("route_type", "start_placement"):
        counts = {}
        for e in third.episodes:
            counts[getattr(e, key)] = counts.get(getattr(e, key), 0) + 1
        assert set(counts.values()) == {10}, (key, counts)
    for bad in (0, 1.5):
        with pytest.raises(ValueError, match="stride"):
            v1.every(bad)


def test_which_strides_keep_every_density():
    """v1's densities cycle none, none, sparse, sparse, dense, dense (2 seeds per cell): a
    stride that is a multiple of 3 loses densities, as Suite.every's docstring says."""
    v1 = get_suite("v1")
    cycle = ["none", "none", "sparse", "sparse", "dense", "dense"]
    assert [e.density for e in v1.episodes[:12]] == cycle * 2
    for stride, kept in ((2, 3), (3, 2), (4, 3), (5, 3), (6, 1)):
        assert len({e.density for e in v1.every(stride).episodes}) == kept, stride


def test_a_reseeded_suite_is_reached_by_its_name():
    again = get_suite("v1@seed1000")
    assert again.name == "v1@seed1000"
    assert [e.seed for e in again.episodes] == [1000 + i for i in range(len(get_suite("v1")))]
    assert [e.route_type for e in get_suite("smoke@seed5").episodes] == [
        e.route_type for e in get_suite("smoke").episodes
    ]
    with pytest.raises(KeyError, match="must be a seed"):
        get_suite("v1@seed-3")
    with pytest.raises(KeyError, match="unknown suite 'v2@seed4'"):
        get_suite("v2@seed4")


@pytest.mark.parametrize(
    "name, message",
    [("v1", "final score"), ("v9", "unknown suite"), ("smoke@seedx", "must be a seed")],
)
def test_a_learner_never_picks_checkpoints_on_v1_or_an_unknown_suite(name, message):
    from fa_marl.config import ConfigError
    from fa_marl.evaluation.suite import check_training_suite

    with pytest.raises(ConfigError, match=message):
        check_training_suite(name)
    check_training_suite("smoke")
    check_training_suite("v1@seed1000")


def test_describe_lists_every_episode():
    text = get_suite("smoke").describe()
    assert get_suite("smoke").fingerprint() in text
    for spec in get_suite("smoke").episodes:
        assert f"{spec.seed}" in text


# -- runner ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def smoke_results():
    return evaluate("heuristic", get_suite("smoke"), workers=1, progress=False)


def _same_results(a, b):
    assert [r.index for r in a] == [r.index for r in b]
    for x, y in zip(a, b):
        assert x.spec == y.spec
        assert x.metrics == y.metrics
        assert x.end_reason == y.end_reason
        np.testing.assert_array_equal(x.trace.reward, y.trace.reward)
        np.testing.assert_array_equal(x.robot_poses, y.robot_poses)
        np.testing.assert_array_equal(x.person_poses, y.person_poses)


def test_results_identical_for_one_and_two_workers(smoke_results):
    two = evaluate("heuristic", get_suite("smoke"), workers=2, progress=False)
    _same_results(smoke_results, two)


def test_returns_are_per_episode_sums(smoke_results):
    for r in smoke_results:
        assert r.metrics["return"] == pytest.approx(float(np.sum(r.trace.reward)), abs=1e-9)
        assert r.trace.length == len(r.robot_poses) - 1 == len(r.person_poses) - 1
        assert r.metrics["length"] == r.trace.length
        # every per-step reward lies in [-1, 1], so the return is bounded by the length
        assert abs(r.metrics["return"]) <= r.trace.length


def test_an_episode_does_not_depend_on_the_episodes_before_it(smoke_results):
    """Running episode 3 alone, or after others, gives the same return: nothing carries over
    (the seed study's returns were running sums across episodes)."""
    smoke = get_suite("smoke")
    alone = Suite("one", 1, (smoke.episodes[3],))
    (result,) = evaluate("heuristic", alone, workers=1, progress=False)
    _same_results([smoke_results[3]], [result])


def test_summary_has_the_documented_groups_and_keys(smoke_results):
    smoke = get_suite("smoke")
    summary = summarize(smoke_results, "heuristic", smoke)
    assert summary["policy"] == "heuristic" and summary["suite"] == "smoke"
    assert summary["episodes"] == len(smoke)
    assert list(summary["by_route"]) == list(ROUTE_TYPES)
    assert list(summary["by_density"]) == list(DENSITIES)
    groups = [summary["overall"], *summary["by_route"].values(), *summary["by_density"].values()]
    for stats in groups:
        assert set(SUMMARY_KEYS) <= set(stats)
    mean_return = np.mean([r.metrics["return"] for r in smoke_results])
    assert summary["overall"]["return_mean"] == pytest.approx(mean_return)
    assert sum(summary["end_reasons"].values()) == len(smoke)
    assert "overall" in summary_table(summary)


def test_unknown_policy_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown policy 'nope'; known: .*heuristic"):
        evaluate("nope", get_suite("smoke"), progress=False)


def test_oracle_idle_random_are_registered():
    assert {"heuristic", "oracle", "idle", "random"} <= set(policy_names())


# -- run folder -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run_folder(smoke_results, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "heuristic-smoke"
    write_run(out, smoke_results, Setup("heuristic"), get_suite("smoke"))
    return out


def test_run_folder_round_trip(run_folder):
    names = {p.name for p in run_folder.iterdir()}
    assert {"config.json", "episodes.csv", "summary.json"} <= names
    assert {"by_route.png", "episode_returns.png", "trajectories.png"} <= names
    run = load_run(run_folder)
    assert run["summary"]["policy"] == "heuristic"
    assert len(run["episodes"]) == len(get_suite("smoke"))
    config = run["config"]
    assert config["suite_fingerprint"] == get_suite("smoke").fingerprint()
    # the fields the suite sets per episode are null in the shared config (episodes.csv has
    # them); everything else is the config the episodes ran with
    shared = config["env_config"]
    per_episode = {"route_type", "start_placement", "n_obstacles"}
    assert all(shared["scenario"][key] is None for key in per_episode)
    assert set(config["per_episode_fields"]) == {f"scenario.{key}" for key in per_episode}
    expected = EnvConfig(robot_action="goal").to_dict()
    expected["scenario"].update(dict.fromkeys(per_episode))
    assert shared == json.loads(json.dumps(expected))
    assert [int(row["n_obstacles"]) for row in run["episodes"]] == [
        spec.n_obstacles for spec in get_suite("smoke").episodes
    ]
    assert config["code_version"]["fa_marl"]
    # strict JSON: no NaN literals
    json.loads((run_folder / "summary.json").read_text(), parse_constant=_reject)


def _reject(name):
    raise AssertionError(f"summary.json holds the non-JSON constant {name}")


def test_existing_run_folder_is_not_overwritten(run_folder, smoke_results):
    with pytest.raises(FileExistsError, match="already exists"):
        write_run(run_folder, smoke_results, Setup("heuristic"), get_suite("smoke"))


def _copy(run_folder, tmp_path):
    import shutil

    target = tmp_path / "copy"
    shutil.copytree(run_folder, target)
    return target


def test_corrupt_summary_is_a_clear_error(run_folder, tmp_path):
    bad = _copy(run_folder, tmp_path)
    (bad / "summary.json").write_text('{"policy": "heuristic", ')
    with pytest.raises(RunFolderError, match=r"summary\.json is not valid JSON"):
        load_run(bad)


def test_summary_missing_keys_is_a_clear_error(run_folder, tmp_path):
    bad = _copy(run_folder, tmp_path)
    summary = json.loads((bad / "summary.json").read_text())
    del summary["by_density"]
    del summary["overall"]["front_zone_frac"]
    (bad / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(RunFolderError, match="lacks keys.*by_density"):
        load_run(bad)
    summary["by_density"] = {}
    (bad / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(RunFolderError, match="overall lacks keys.*front_zone_frac"):
        load_run(bad)


def test_missing_files_are_a_clear_error(run_folder, tmp_path):
    bad = _copy(run_folder, tmp_path)
    (bad / "episodes.csv").unlink()
    with pytest.raises(RunFolderError, match="missing episodes.csv"):
        load_run(bad)
    with pytest.raises(RunFolderError, match="not a directory"):
        load_run(tmp_path / "nowhere")


def test_truncated_episodes_csv_is_a_clear_error(run_folder, tmp_path):
    bad = _copy(run_folder, tmp_path)
    lines = (bad / "episodes.csv").read_text().splitlines()
    (bad / "episodes.csv").write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(RunFolderError, match="episodes.csv has 2 rows"):
        load_run(bad)


# -- oracle ---------------------------------------------------------------------------------
def _env_at(spec_index=1, steps=30):
    spec = get_suite("smoke").episodes[spec_index]
    config, scenario = suite_scenario(spec, EnvConfig(robot_action="goal"))
    env = FollowAheadEnv(config)
    human = ScriptedHuman(config)
    heuristic = make_policy("heuristic", config)
    obs, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
    for _ in range(steps):
        obs, *_ = env.step(
            {ROBOT_AGENT: heuristic.act(obs[ROBOT_AGENT]), HUMAN_AGENT: human(obs[HUMAN_AGENT])}
        )
    return env, human, heuristic, obs, config


def test_oracle_with_zero_lookahead_is_the_heuristic():
    env, _, heuristic, obs, config = _env_at()
    oracle = make_policy("oracle", config, lookahead=0.0)
    oracle.reset(seed=0)
    np.testing.assert_allclose(oracle.act(obs[ROBOT_AGENT], env), heuristic.act(obs[ROBOT_AGENT]))


def test_oracle_predicts_the_true_future_and_leaves_the_env_untouched():
    env, human, heuristic, obs, config = _env_at()
    oracle = make_policy("oracle", config, lookahead=1.0, replan_every=1)
    oracle.reset(seed=0)
    before = env.world.poses().copy(), env.steps, env.world.velocity.copy()
    predicted = oracle.future_pose(env)
    action = oracle.act(obs[ROBOT_AGENT], env)
    np.testing.assert_array_equal(env.world.poses(), before[0])
    assert env.steps == before[1]
    np.testing.assert_array_equal(env.world.velocity, before[2])
    # Follow the heuristic (what the rollout assumes) for k = 10 steps: the person is where
    # the oracle said it would be.
    for _ in range(oracle.k):
        obs, *_ = env.step(
            {ROBOT_AGENT: heuristic.act(obs[ROBOT_AGENT]), HUMAN_AGENT: human(obs[HUMAN_AGENT])}
        )
    np.testing.assert_allclose(env.world.poses()[1], predicted, atol=1e-6)
    # The goal is 1.5 m ahead of the predicted pose, in the current person frame.
    assert np.all(np.abs(action) <= 1.0)
    assert np.hypot(*(action * config.goal_range)) > 0.0


def test_oracle_needs_the_env():
    config = EnvConfig(robot_action="goal")
    oracle = make_policy("oracle", config)
    assert oracle.privileged
    with pytest.raises(ValueError, match="privileged"):
        oracle.act(np.zeros(10))


@pytest.mark.parametrize("kwargs", [{"lookahead": -1.0}, {"replan_every": 0}])
def test_oracle_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        make_policy("oracle", EnvConfig(robot_action="goal"), **kwargs)


def test_oracle_runs_on_a_suite_episode():
    smoke = get_suite("smoke")
    (result,) = evaluate("oracle", Suite("one", 1, (smoke.episodes[0],)), progress=False)
    assert math.isfinite(result.metrics["return"])
    assert result.metrics["length"] >= 1


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["oracle", "random", "idle"])
def test_other_policies_identical_for_one_and_two_workers(policy):
    suite = Suite("head", 1, get_suite("smoke").episodes[:4])
    one = evaluate(policy, suite, workers=1, progress=False)
    two = evaluate(policy, suite, workers=2, progress=False)
    _same_results(one, two)


V1_SCENARIOS_DIGEST = "55f029765b4f40a2"


def test_v1_scenarios_are_frozen():
    """The 150 v1 worlds themselves (not just their specs) never change: a change to the
    scenario generator or its defaults must become a new suite version."""
    digest = hashlib.sha256()
    for spec in get_suite("v1").episodes:
        _, scenario = suite_scenario(spec)
        digest.update(scenario_digest(scenario).encode())
    assert digest.hexdigest()[:16] == V1_SCENARIOS_DIGEST


def test_heuristic_clearly_beats_the_floors_on_smoke():
    """A performance floor: a regression in the navigation stack shows up here."""
    suite = get_suite("smoke")
    metrics = {}
    for name in ("heuristic", "idle"):
        results = evaluate(name, suite, workers=1, progress=False)
        metrics[name] = aggregate([r.metrics for r in results])
    heuristic, idle = metrics["heuristic"], metrics["idle"]
    assert heuristic["obstacle_collision_rate"] == 0.0
    assert heuristic["front_zone_frac"] > 0.4 > idle["front_zone_frac"] + 0.3
    assert heuristic["return_mean"] > idle["return_mean"] + 50


def test_episode_return_plot_draws_the_summarys_interval(monkeypatch, tmp_path):
    """The mean line's label and band use the summary's return CI (return_mean_ci95)."""
    from fa_marl.evaluation import plots

    figures = []
    original = plots._figure

    def keep(*args, **kwargs):
        fig = original(*args, **kwargs)
        figures.append(fig)
        return fig

    monkeypatch.setattr(plots, "_figure", keep)
    summary = {
        "policy": "p",
        "suite": "s",
        "overall": {"return_mean": 10.0, "return_mean_ci95": 2.5},
    }
    plots.plot_episode_returns(summary, [], tmp_path / "r.png")
    labels = [text.get_text() for text in figures[0].axes[0].get_legend().get_texts()]
    assert "mean 10.0 ± 2.5" in labels
