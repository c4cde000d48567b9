"""summary.json and the markdown tables on hand-built episode results and aggregates: every
figure and every line written out here, not read back from the code under test."""

from __future__ import annotations

import math

import pytest

from fa_marl.evaluation.episodes import EpisodeResult
from fa_marl.evaluation.suite import EpisodeSpec, Suite
from fa_marl.evaluation.summary import conditions_label, summarize
from fa_marl.evaluation.tables import (
    comparison_table,
    episode_table,
    markdown_table,
    route_table,
    run_label,
    summary_table,
)

HEADER = (
    "| group | n | return | reward/step | front zone | dist err m | bearing err ° | "
    "obstacle coll | person coll | lost | success | min clear m | steps |"
)
RULE = "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"


def _metrics(front_zone: float, ret: float, *, person: float = 0.0, clearance: float = 1.0):
    """One episode's metrics (the keys of ``episode_metrics``)."""
    return {
        "return": ret,
        "reward_per_step": ret / 100.0,
        "front_zone_frac": front_zone,
        "dist_err_mean": 0.5,
        "bearing_err_mean_deg": 20.0,
        "obstacle_collision": 0.0,
        "person_collision": person,
        "lost": 0.0,
        "success": 1.0 - person,
        "min_clearance": clearance,
        "length": 100.0,
    }


def _result(index, route, density, placement, metrics, end_reason="route_end"):
    spec = EpisodeSpec(index, route, placement, density, 100 + index)
    return EpisodeResult(spec, metrics, None, None, None, end_reason, "digest", 0)


@pytest.fixture
def results():
    """Four episodes listed out of the canonical order: zigzag before straight, dense before
    none, behind before ahead."""
    return [
        _result(0, "zigzag", "dense", "behind", _metrics(0.2, 10.0), "time_limit"),
        _result(1, "straight", "none", "ahead", _metrics(0.6, 50.0)),
        _result(2, "zigzag", "none", "behind", _metrics(0.4, 30.0, person=1.0), "person_collision"),
        _result(3, "straight", "dense", "ahead", _metrics(0.8, 70.0)),
    ]


def _suite(results):
    return Suite("hand", 3, tuple(r.spec for r in results))


def test_summary_groups_follow_the_canonical_order_with_their_own_episodes(results):
    suite = _suite(results)
    summary = summarize(results, "heuristic", suite)
    assert list(summary["by_route"]) == ["straight", "zigzag"]
    assert list(summary["by_density"]) == ["none", "dense"]
    assert list(summary["by_placement"]) == ["ahead", "behind"]
    assert summary["overall"]["episodes"] == 4
    assert summary["overall"]["front_zone_frac"] == pytest.approx(0.5)
    assert summary["overall"]["return_mean"] == pytest.approx(40.0)
    # each group's mean over its own episodes only
    expected = {
        ("by_route", "straight"): (0.7, 60.0),
        ("by_route", "zigzag"): (0.3, 20.0),
        ("by_density", "none"): (0.5, 40.0),
        ("by_density", "dense"): (0.5, 40.0),
        ("by_placement", "ahead"): (0.7, 60.0),
        ("by_placement", "behind"): (0.3, 20.0),
    }
    for (key, label), (front_zone, ret) in expected.items():
        stats = summary[key][label]
        assert stats["episodes"] == 2, (key, label)
        assert stats["front_zone_frac"] == pytest.approx(front_zone), (key, label)
        assert stats["return_mean"] == pytest.approx(ret), (key, label)
    assert summary["by_route"]["zigzag"]["person_collision_rate"] == pytest.approx(0.5)
    assert summary["by_route"]["straight"]["person_collision_rate"] == 0.0
    assert summary["end_reasons"] == {
        "obstacle_collision": 0,
        "person_collision": 1,
        "lost": 0,
        "route_end": 2,
        "time_limit": 1,
    }


def test_summary_records_the_run_and_its_conditions(results):
    suite = _suite(results)
    overrides = {"scenario.person_speed": 0.6}
    summary = summarize(results, "td3", suite, person="adversary", overrides=overrides)
    assert summary["policy"] == "td3"
    assert summary["person"] == "adversary"
    assert summary["env_overrides"] == {"scenario.person_speed": 0.6}
    assert summary["env_overrides"] is not overrides
    assert summary["suite"] == "hand [person=adversary, scenario.person_speed=0.6]"
    assert summary["suite_name"] == "hand"
    assert summary["suite_version"] == 3
    assert summary["suite_fingerprint"] == suite.fingerprint()
    assert summary["episodes"] == 4
    plain = summarize(results, "td3", suite)
    assert plain["person"] == "scripted" and plain["env_overrides"] == {}
    assert plain["suite"] == "hand"


def test_summary_of_no_results_is_an_error():
    with pytest.raises(ValueError, match="^summarize: no episode results$"):
        summarize([], "heuristic", Suite("empty", 1, ()))


def test_conditions_label_names_every_condition_in_order():
    assert conditions_label("v1") == "v1"
    assert conditions_label("v1", "scripted", {}) == "v1"
    assert conditions_label("v1", "adversary") == "v1 [person=adversary]"
    overrides = {"lidar_rays": 128, "scenario.n_obstacles": 14}
    assert conditions_label("v1", overrides=overrides) == (
        "v1 [lidar_rays=128, scenario.n_obstacles=14]"
    )
    assert conditions_label("smoke", "adversary", {"b": 2, "a": 1}) == (
        "smoke [person=adversary, a=1, b=2]"
    )


def _stats(**changes):
    """An aggregate with every column's key. The front zone's bounded ends are its mean -+
    half-width clipped to [0, 1] (as ``aggregate`` gives them) unless given."""
    stats = {
        "episodes": 150.0,
        "return_mean": 144.567,
        "return_mean_ci95": 13.44,
        "reward_per_step": 0.48349,
        "front_zone_frac": 0.6789,
        "front_zone_frac_ci95": 0.0412,
        "dist_err_mean": 0.3456,
        "bearing_err_mean_deg": 21.25,
        "obstacle_collision_rate": 0.0,
        "person_collision_rate": 0.02,
        "lost_rate": 0.0133,
        "success_rate": 0.9667,
        "min_clearance_mean": 0.555,
        "length_mean": 412.4,
    }
    stats.update(changes)
    mean, half = stats["front_zone_frac"], stats["front_zone_frac_ci95"]
    if half is not None and math.isfinite(half):
        stats.setdefault("front_zone_frac_ci95_low", max(0.0, mean - half))
        stats.setdefault("front_zone_frac_ci95_high", min(1.0, mean + half))
    return stats


ROW = (
    "| 150 | 144.6 ± 13.4 | 0.483 | 0.68 ± 0.04 | 0.35 | 21.2 | 0.000 | 0.020 | 0.013 | 0.967 "
    "| 0.56 | 412 |"
)


def test_markdown_table_writes_every_column():
    table = markdown_table([("overall", _stats())])
    assert table.splitlines() == [HEADER, RULE, "| overall " + ROW]
    named = markdown_table([("a", _stats()), ("b", _stats())], first="policy")
    assert named.splitlines()[0] == HEADER.replace("| group |", "| policy |")
    assert named.splitlines()[2:] == ["| a " + ROW, "| b " + ROW]


def test_bounded_interval_is_printed_with_its_ends_and_nan_without_a_half_width():
    # 0.05 ± 0.08 would reach below 0: the bounded ends are printed instead
    clipped = _stats(
        front_zone_frac=0.05,
        front_zone_frac_ci95=0.08,
        front_zone_frac_ci95_low=0.0,
        front_zone_frac_ci95_high=0.13,
    )
    assert "| 0.05 [0.00, 0.13] |" in markdown_table([("x", clipped)])
    # at the top end too
    top = _stats(front_zone_frac_ci95_low=0.6377, front_zone_frac_ci95_high=0.70)
    assert "| 0.68 [0.64, 0.70] |" in markdown_table([("x", top)])
    # one episode: no half-width, the mean alone; no bounded ends: the ± form
    single = _stats(return_mean_ci95=math.nan, front_zone_frac_ci95=None)
    line = markdown_table([("x", single)]).splitlines()[2]
    assert line.startswith("| x | 150 | 144.6 | 0.483 | 0.68 | 0.35 |")
    unbounded = {k: v for k, v in _stats().items() if not k.startswith("front_zone_frac_ci95_")}
    assert "| 0.68 ± 0.04 |" in markdown_table([("x", unbounded)])
    missing = _stats(dist_err_mean=None, lost_rate=math.inf)
    line = markdown_table([("x", missing)]).splitlines()[2]
    assert "| 21.2 | 0.000 | 0.020 | nan | 0.967 |" in line
    assert "| 0.68 ± 0.04 | nan | 21.2 |" in line


def _summary(policy="heuristic", suite="v1", placements=True):
    summary = {
        "policy": policy,
        "suite": suite,
        "episodes": 150,
        "overall": _stats(),
        "by_route": {"straight": _stats(), "zigzag": _stats(front_zone_frac=0.3211)},
        "by_density": {"none": _stats()},
    }
    if placements:
        summary["by_placement"] = {"far": _stats()}
    return summary


def test_summary_table_lists_overall_then_each_group():
    lines = summary_table(_summary()).splitlines()
    assert lines[0] == (
        "policy heuristic on suite v1 (150 episodes; mean ± 95% CI; rates are fractions of "
        "episodes)"
    )
    assert lines[1] == ""
    assert lines[2:4] == [HEADER, RULE]
    assert [line.split(" | ")[0] for line in lines[4:]] == [
        "| overall",
        "| route straight",
        "| route zigzag",
        "| density none",
        "| placement far",
    ]
    assert "| 0.32 ± 0.04 |" in lines[6]
    # an older summary without placements still prints
    assert len(summary_table(_summary(placements=False)).splitlines()) == 8


def test_comparison_table_flags_runs_on_other_conditions():
    same = comparison_table([_summary("a"), _summary("b")])
    lines = same.splitlines()
    assert lines[0] == "suite v1 (mean ± 95% CI; rates are fractions of episodes)"
    assert lines[2] == HEADER.replace("| group |", "| policy |")
    assert lines[4:] == ["| a " + ROW, "| b " + ROW]
    labelled = comparison_table([_summary("a"), _summary("b")], labels=["A (x=1)", "B"])
    assert labelled.splitlines()[4].startswith("| A (x=1) | 150 |")
    mixed = comparison_table([_summary("a"), _summary("a", "v1 [person=adversary]")])
    lines = mixed.splitlines()
    assert lines[0] == (
        "suite v1, v1 [person=adversary] (mean ± 95% CI; rates are fractions of episodes); "
        "NOT comparable: the runs differ in suite or conditions"
    )
    assert lines[4].startswith("| a on v1 | 150 |")
    assert lines[5].startswith("| a on v1 [person=adversary] | 150 |")


def test_route_table_has_one_column_per_route_seen():
    other = _summary("mcts")
    other["by_route"] = {"random": _stats(front_zone_frac=0.5)}
    table = route_table([_summary(), other], ["heuristic", "mcts"], "front_zone_frac")
    assert table.splitlines() == [
        "| policy | straight | zigzag | random |",
        "|---|---:|---:|---:|",
        "| heuristic | 0.68 ± 0.04 | 0.32 ± 0.04 |  |",
        "| mcts |  |  | 0.50 ± 0.04 |",
    ]


def test_run_label_names_the_non_default_arguments_sorted():
    summary = {"policy": "mcts"}
    assert run_label(summary) == "mcts"
    assert run_label(summary, {"policy_kwargs": {}}) == "mcts"
    assert run_label(summary, {"policy_kwargs": None}) == "mcts"
    config = {"policy_kwargs": {"n_simulations": 128, "gamma": 0.9}}
    assert run_label(summary, config) == "mcts (gamma=0.9, n_simulations=128)"


def test_episode_table_one_metric_per_line():
    metrics = _metrics(0.61234, 123.456, clearance=0.4321)
    metrics["lost"] = 1.0
    assert episode_table(metrics, "lost").splitlines() == [
        "| metric | value |",
        "|---|---:|",
        "| return (sum of this episode's rewards) | 123.46 |",
        "| reward per step | 1.235 |",
        "| front-zone fraction of steps | 0.612 |",
        "| mean distance error (vs best distance), m | 0.500 |",
        "| mean bearing error (vs 0), deg | 20.0 |",
        "| robot-obstacle collision | 0 |",
        "| robot-person collision | 0 |",
        "| person lost (> lost distance) | 1 |",
        "| success (none of the three) | 1 |",
        "| minimum clearance, m | 0.432 |",
        "| length, steps | 100 |",
        "| ended by | lost |",
    ]
    assert episode_table(metrics).splitlines()[-1] == "| length, steps | 100 |"
