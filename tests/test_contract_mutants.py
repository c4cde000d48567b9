"""Tests written to kill surviving mutants of the mutation run (tools/mutation/run.sh).

Each test names the contract it pins; docs/mutation/triage.md maps survivors to them.
"""

import math

import numpy as np
import pytest

from fa_marl.envs.reward import lbgp_reward, robot_reward
from fa_marl.evaluation import metrics as M
from tests.contract_helpers import ref_lbgp


@pytest.mark.parametrize("best", [1.5, 2.5])
@pytest.mark.parametrize("offset", [-1.0, -0.5, 0.0, 0.5])  # d = best + offset (and d = 0.5)
@pytest.mark.parametrize("bearing", [0.0, 24.999, 25.0, -25.0, 180.0])
@pytest.mark.parametrize("hit", [False, True])
def test_reward_at_every_boundary_of_the_formula(best, offset, bearing, hit):
    # The paper's strict inequalities at their exact boundaries (d = 0.5, best +- 0.5,
    # |a| = 25): a "<" turned "<=" changes the value at one of these points.
    for d in (best + offset, 0.5):
        assert lbgp_reward(d, bearing, hit, best) == pytest.approx(ref_lbgp(d, bearing, hit, best))


def test_reward_boundary_values_by_hand():
    assert lbgp_reward(0.5, 0.0, False) == pytest.approx(-0.5 + 0.5)  # not the -1.3 branch
    assert lbgp_reward(1.0, 0.0, False) == pytest.approx(0.5)  # no distance term, no bonus
    assert lbgp_reward(2.0, 0.0, False) == pytest.approx(0.5)
    assert lbgp_reward(1.5, 25.0, False) == pytest.approx(0.25 - 0.25 * 25 / 180)  # no bonus
    assert lbgp_reward(1.5, 0.0, False) == 1.0  # the maximum: 0.25 + 0.5 + 0.25


def test_robot_reward_passes_the_best_distance_on():
    assert robot_reward(2.5, 0.0, False, False, best=2.5) == 1.0
    assert robot_reward(1.5, 0.0, False, False, best=2.5) == pytest.approx(ref_lbgp(1.5, 0, 0, 2.5))
    assert robot_reward(1.5, 0.0, False, True, best=2.5, obstacle_reward=-0.25) == -0.25


# -- fa_marl/evaluation/metrics.py ---------------------------------------------------------


def _trace(**overrides):
    fields = dict(
        reward=[0.5, 0.5],
        distance=[1.5, 1.5],
        bearing_deg=[0.0, 0.0],
        obstacle_collision=[0, 0],
        person_collision=[0, 0],
        lost=[0, 0],
        clearance=[1.0, 1.0],
    )
    fields.update(overrides)
    return M.EpisodeTrace(**fields)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"distance": [-0.1, 1.0]}, "EpisodeTrace.distance: values must be >= 0 m"),
        ({"clearance": [-np.inf, 1.0]}, "EpisodeTrace.clearance: -inf is not allowed"),
        ({"reward": ["a", "b"]}, "EpisodeTrace.reward: values must be numeric"),
        ({"lost": ["yes", "no"]}, "EpisodeTrace.lost: values must be bool or 0/1"),
        ({"lost": [np.nan, 0.0]}, "EpisodeTrace.lost: contains NaN"),
        ({"lost": [2, 0]}, "EpisodeTrace.lost: values must be bool or 0/1"),
    ],
)
def test_trace_errors_name_the_field_exactly(overrides, message):
    with pytest.raises(ValueError) as err:
        _trace(**overrides)
    assert str(err.value) == message


def test_trace_accepts_zero_distance_and_minus_finite_clearance():
    trace = _trace(distance=[0.0, 1.5], clearance=[-0.01, np.inf])
    assert M.episode_metrics(trace)["min_clearance"] == -0.01


def test_front_zone_follows_the_episode_best_distance():
    trace = M.EpisodeTrace(
        reward=[0.0, 0.0],
        distance=[2.5, 2.8],
        bearing_deg=[0.0, 0.0],
        obstacle_collision=[0, 0],
        person_collision=[0, 0],
        lost=[0, 0],
        clearance=[1.0, 1.0],
        best_distance=2.5,
    )
    result = M.episode_metrics(trace)
    assert result["front_zone_frac"] == 1.0  # both in the zone around 2.5 m, none around 1.5
    assert result["dist_err_mean"] == pytest.approx(0.15)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: M.t_quantile_975(0), "df must be >= 1, got 0"),
        (lambda: M.mean_ci95([]), "mean_ci95: values is empty"),
        (lambda: M.wilson_interval(0, 0), "wilson_interval: n must be >= 1, got 0"),
        (lambda: M.wilson_interval(4, 3), "wilson_interval: successes must be in [0, 3]"),
        (lambda: M.rate_ci95([]), "rate_ci95: flags is empty"),
        (lambda: M.aggregate([]), "aggregate: metrics_list is empty (need >= 1 episode)"),
        (lambda: M.aggregate_by([], [], "route"), "aggregate_by(route): metrics_list is empty"),
    ],
)
def test_metric_errors_say_exactly_what_is_wrong(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert str(err.value) == message


@pytest.mark.parametrize("df", [31, 45, 100, 1000])
def test_t_quantile_beyond_the_table_is_the_cornish_fisher_expansion(df):
    z = 1.959963984540054
    expected = z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
    assert M.t_quantile_975(df) == pytest.approx(expected, rel=1e-13)
    exact = {31: 2.039513446, 45: 2.014103389, 100: 1.983971519, 1000: 1.962339081}[df]
    assert abs(M.t_quantile_975(df) - exact) < 1e-4


def _wilson(k, n, z=1.959963984540054):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _episode(front, flag):
    return {
        "return": 1.0,
        "reward_per_step": 0.1,
        "front_zone_frac": front,
        "dist_err_mean": 0.2,
        "bearing_err_mean_deg": 5.0,
        "length": 10.0,
        "obstacle_collision": flag,
        "person_collision": 0.0,
        "lost": 0.0,
        "success": 1.0 - flag,
        "min_clearance": 0.5,
    }


def test_aggregate_bounds_the_fraction_interval_and_gives_wilson_bounds():
    episodes = [_episode(0.1, 1.0), _episode(0.2, 0.0), _episode(0.95, 0.0)]
    out = M.aggregate(episodes)
    values = np.array([0.1, 0.2, 0.95])
    half = 4.302652730 * values.std(ddof=1) / math.sqrt(3)  # t(0.975, df = 2)
    assert out["front_zone_frac_ci95"] == pytest.approx(half)
    assert out["front_zone_frac_ci95_low"] == pytest.approx(max(0.0, values.mean() - half))
    assert out["front_zone_frac_ci95_high"] == pytest.approx(min(1.0, values.mean() + half))
    assert out["front_zone_frac_ci95_low"] == 0.0 and out["front_zone_frac_ci95_high"] == 1.0
    tight = M.aggregate([_episode(0.5, 0.0), _episode(0.52, 0.0), _episode(0.51, 0.0)])
    half = 4.302652730 * np.std([0.5, 0.52, 0.51], ddof=1) / math.sqrt(3)
    assert tight["front_zone_frac_ci95_low"] == pytest.approx(0.51 - half)
    assert tight["front_zone_frac_ci95_high"] == pytest.approx(0.51 + half)
    low, high = _wilson(1, 3)
    assert out["obstacle_collision_rate_ci95_low"] == pytest.approx(low)
    assert out["obstacle_collision_rate_ci95_high"] == pytest.approx(high)
    low, high = _wilson(2, 3)
    assert out["success_rate_ci95_low"] == pytest.approx(low)
    assert out["success_rate_ci95_high"] == pytest.approx(high)
    one = M.aggregate([_episode(0.4, 0.0)])  # n = 1: no interval
    assert math.isnan(one["front_zone_frac_ci95_low"])
    assert math.isnan(one["front_zone_frac_ci95_high"])


def test_aggregate_by_accepts_a_single_episode():
    groups = M.aggregate_by([_episode(0.3, 0.0)], ["straight"], "route")
    assert list(groups) == ["straight"] and groups["straight"]["episodes"] == 1.0
