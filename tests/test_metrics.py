"""Tests for fa_marl.evaluation.metrics, on hand-built traces with known answers."""

import json
import math

import numpy as np
import pytest

from fa_marl.evaluation.metrics import (
    EPISODE_KEYS,
    EpisodeTrace,
    aggregate,
    aggregate_by,
    episode_metrics,
    mean_ci95,
    rate_ci95,
    t_quantile_975,
    wilson_interval,
)


def make_trace(rewards, distance=None, bearing=None, **overrides):
    """Build a collision-free trace with the given rewards; fields overridable."""
    n = len(rewards)
    fields = {
        "reward": rewards,
        "distance": [1.5] * n if distance is None else distance,
        "bearing_deg": [0.0] * n if bearing is None else bearing,
        "obstacle_collision": [False] * n,
        "person_collision": [False] * n,
        "lost": [False] * n,
        "clearance": [1.0] * n,
    }
    fields.update(overrides)
    return EpisodeTrace(**fields)


def test_three_step_episode_hand_computed():
    trace = make_trace(
        [1.0, 0.5, -0.5],
        distance=[1.5, 2.2, 0.9],
        bearing=[10.0, -20.0, 30.0],
        clearance=[0.8, 0.3, 0.6],
    )
    m = episode_metrics(trace)
    assert set(m) == set(EPISODE_KEYS)
    assert m["return"] == pytest.approx(1.0)
    assert m["reward_per_step"] == pytest.approx(1.0 / 3.0)
    # Step 0 in zone; step 1 |d-1.5| = 0.7 out; step 2 bearing 30 out.
    assert m["front_zone_frac"] == pytest.approx(1.0 / 3.0)
    assert m["dist_err_mean"] == pytest.approx((0.0 + 0.7 + 0.6) / 3.0)
    assert m["bearing_err_mean_deg"] == pytest.approx(20.0)
    assert m["min_clearance"] == pytest.approx(0.3)
    assert m["length"] == 3.0
    assert m["success"] == 1.0
    assert all(type(v) is float for v in m.values())


def test_front_zone_bounds_are_strict():
    trace = make_trace([0.0, 0.0, 0.0], distance=[2.0, 1.0, 1.5], bearing=[0, 0, 25])
    assert episode_metrics(trace)["front_zone_frac"] == 0.0


def test_returns_are_per_episode_not_running_sums():
    episode_a = make_trace([1.0, 1.0])
    episode_b = make_trace([1.0, 1.0, 1.0])
    metrics = [episode_metrics(episode_a), episode_metrics(episode_b)]
    assert [m["return"] for m in metrics] == [2.0, 3.0]
    agg = aggregate(metrics)
    assert agg["episodes"] == 2.0
    assert agg["return_mean"] == pytest.approx(2.5)  # a running sum gives 3.5
    assert agg["length_mean"] == pytest.approx(2.5)


@pytest.mark.parametrize(
    ("field", "expected"),
    [
        ("obstacle_collision", (1.0, 0.0, 0.0, 0.0)),
        ("person_collision", (0.0, 1.0, 0.0, 0.0)),
        ("lost", (0.0, 0.0, 1.0, 0.0)),
    ],
)
def test_event_flags_any_step(field, expected):
    trace = make_trace([0.0, 0.0, 0.0], **{field: [False, True, False]})
    m = episode_metrics(trace)
    got = (m["obstacle_collision"], m["person_collision"], m["lost"], m["success"])
    assert got == expected


def test_bool_fields_accept_zero_one_numbers():
    trace = make_trace([0.0, 0.0], lost=[0, 1])
    assert trace.lost.dtype == bool
    assert episode_metrics(trace)["lost"] == 1.0


def test_wilson_zero_of_ten():
    lower, upper = wilson_interval(0, 10)
    assert lower == pytest.approx(0.0, abs=1e-12)
    assert upper == pytest.approx(0.2775, abs=1e-3)
    rate, half = rate_ci95([0.0] * 10)
    assert rate == 0.0
    assert half == pytest.approx(0.1388, abs=1e-3)


def test_wilson_five_of_ten_symmetric():
    lower, upper = wilson_interval(5, 10)
    assert lower == pytest.approx(0.2366, abs=1e-3)
    assert upper == pytest.approx(0.7634, abs=1e-3)


def test_t_interval_n2():
    mean, half = mean_ci95([2.0, 3.0])
    # sd = sqrt(0.5), sd / sqrt(2) = 0.5, t(0.975, 1) = 12.7062
    assert mean == pytest.approx(2.5)
    assert half == pytest.approx(12.7062 * 0.5, abs=1e-3)


def test_t_interval_n5():
    mean, half = mean_ci95([1.0, 2.0, 3.0, 4.0, 5.0])
    # sd = sqrt(2.5), sd / sqrt(5) = sqrt(0.5), t(0.975, 4) = 2.7764
    assert mean == pytest.approx(3.0)
    assert half == pytest.approx(2.7764 * math.sqrt(0.5), abs=1e-3)


def test_t_interval_n1_is_nan():
    mean, half = mean_ci95([4.0])
    assert mean == 4.0
    assert math.isnan(half)


def test_t_quantile_beyond_table():
    assert t_quantile_975(30) == pytest.approx(2.0423, abs=1e-4)
    assert t_quantile_975(60) == pytest.approx(2.0003, abs=1e-3)
    assert t_quantile_975(100_000) == pytest.approx(1.96, abs=1e-3)


def test_aggregate_rates_and_ci_keys():
    metrics = [
        episode_metrics(make_trace([1.0], obstacle_collision=[True])),
        episode_metrics(make_trace([1.0])),
        episode_metrics(make_trace([1.0], lost=[True])),
        episode_metrics(make_trace([1.0])),
    ]
    agg = aggregate(metrics)
    assert agg["obstacle_collision_rate"] == 0.25
    assert agg["person_collision_rate"] == 0.0
    assert agg["lost_rate"] == 0.25
    assert agg["success_rate"] == 0.5
    lower, upper = wilson_interval(2, 4)
    assert agg["success_rate_ci95"] == pytest.approx((upper - lower) / 2.0)
    for name in ("return_mean", "front_zone_frac", "bearing_err_mean_deg"):
        assert f"{name}_ci95" in agg
    assert all(type(v) is float for v in agg.values())
    json.dumps(agg)


def test_min_clearance_skips_infinite_episodes():
    inf = math.inf
    metrics = [
        episode_metrics(make_trace([0.0], clearance=[inf])),
        episode_metrics(make_trace([0.0], clearance=[0.4])),
        episode_metrics(make_trace([0.0], clearance=[0.6])),
    ]
    assert metrics[0]["min_clearance"] == inf
    agg = aggregate(metrics)
    assert agg["min_clearance_mean"] == pytest.approx(0.5)
    assert agg["min_clearance_mean_ci95"] == pytest.approx(12.7062 * 0.1, abs=1e-3)
    no_obstacles = aggregate(metrics[:1])
    assert math.isnan(no_obstacles["min_clearance_mean"])
    assert math.isnan(no_obstacles["min_clearance_mean_ci95"])


def test_aggregate_by_groups_in_sorted_order():
    metrics = [episode_metrics(make_trace([r])) for r in (1.0, 5.0, 3.0)]
    grouped = aggregate_by(metrics, ["b", "a", "b"], "route")
    assert list(grouped) == ["a", "b"]
    assert grouped["a"]["episodes"] == 1.0
    assert grouped["a"]["return_mean"] == 5.0
    assert grouped["b"]["return_mean"] == pytest.approx(2.0)


def test_aggregate_by_label_count_mismatch():
    metrics = [episode_metrics(make_trace([1.0]))]
    with pytest.raises(ValueError, match="route"):
        aggregate_by(metrics, ["a", "b"], "route")


def test_aggregate_empty_raises():
    with pytest.raises(ValueError, match="empty"):
        aggregate([])


def test_aggregate_missing_key_raises():
    metrics = episode_metrics(make_trace([1.0]))
    del metrics["lost"]
    with pytest.raises(ValueError, match="lost"):
        aggregate([metrics])


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"distance": [1.5, 1.5]}, "distance"),  # wrong length
        ({"bearing_deg": [0.0, math.nan, 0.0]}, "bearing_deg"),
        ({"clearance": [1.0, math.nan, 1.0]}, "clearance"),
        ({"reward": [math.inf, 0.0, 0.0]}, "reward"),
        ({"distance": [-1.0, 1.5, 1.5]}, "distance"),
        ({"lost": [0, 2, 0]}, "lost"),
        ({"person_collision": [[False, False, False]]}, "person_collision"),
    ],
)
def test_bad_inputs_name_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        make_trace([0.0, 0.0, 0.0], **overrides)


def test_empty_trace_raises():
    with pytest.raises(ValueError, match="reward.*empty"):
        make_trace([])


def test_trace_is_frozen():
    trace = make_trace([0.0])
    with pytest.raises(AttributeError):
        trace.route = "x"
    assert isinstance(trace.reward, np.ndarray)
