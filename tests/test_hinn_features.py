"""The HINN's features and targets (``fa_marl.hinn.features``) against values recomputed here:
the person frame rotated by hand from poses recorded step by step, lidar bins as explicit
groups of rays, clearances from the scene's geometry, and the bad-input messages in full."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from contract_helpers import make_scenario

from fa_marl.config import EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.hinn.features import (
    FeatureSpec,
    horizon_steps,
    person_clearance,
    person_features,
    poses_from_targets,
    reduce_lidar,
    target_array,
)

GOAL = EnvConfig(robot_action="goal")


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def in_person_frame(point, person) -> tuple[float, float]:
    dx, dy = point[0] - person[0], point[1] - person[1]
    c, s = math.cos(person[2]), math.sin(person[2])
    return c * dx + s * dy, -s * dx + c * dy


def walked_env(config: EnvConfig = GOAL, steps: int = 8):
    """A person at heading 2.5 rad walking and turning left, a robot facing -1 rad beside it
    and a cylinder near the person; returns the env and the poses recorded at every step."""
    env = FollowAheadEnv(config)
    scenario = make_scenario(
        person_start=(10.0, 8.0, 2.5),
        robot_start=(11.0, 9.2, -1.0),
        circles=[(8.4, 9.6, 0.5)],
    )
    env.reset(seed=0, options={"scenario": scenario})
    poses = [env.world.poses().copy()]
    for _ in range(steps):
        env.step({"robot_0": np.array([0.2, -0.1]), "human_0": np.array([0.7, 0.8])})
        poses.append(env.world.poses().copy())
    return env, np.array(poses)


@pytest.mark.parametrize("spec", [FeatureSpec(), FeatureSpec(n_history=3, n_lidar_bins=8)])
def test_person_features_recomputed_from_the_recorded_poses_and_scan(spec):
    env, poses = walked_env()
    features = person_features(env, spec)
    named = dict(zip(spec.names, features.astype(float)))
    person, robot = poses[-1, 1], poses[-1, 0]
    assert abs(wrap(person[2] - 2.5)) > 0.1  # the person turned: frames differ by step
    v, w = env.world.velocity[1]
    want = {"v": v, "w": w, "sin_heading": math.sin(person[2]), "cos_heading": math.cos(person[2])}
    for i, past in enumerate(poses[-1 - spec.n_history : -1, 1]):
        want[f"hist_x{i}"], want[f"hist_y{i}"] = in_person_frame(past, person)
        want[f"hist_dtheta{i}"] = wrap(past[2] - person[2])
    want["robot_x"], want["robot_y"] = in_person_frame(robot, person)
    relative = wrap(robot[2] - person[2])
    want["robot_sin"], want["robot_cos"] = math.sin(relative), math.cos(relative)
    want["robot_v"], want["robot_w"] = env.world.velocity[0]
    rays, n = env.lidar_ranges[1], spec.n_lidar_bins
    for j in range(n):
        group = rays[round(j * len(rays) / n) : round((j + 1) * len(rays) / n)]
        want[f"lidar{j}"] = min(max(group.min() / GOAL.lidar_range, 1e-6), 1.0)
    assert set(want) == set(named)
    for name, value in want.items():
        assert named[name] == pytest.approx(value, abs=1e-5), name
    assert min(want[f"lidar{j}"] for j in range(spec.n_lidar_bins)) < 0.5  # the cylinder


def test_person_features_need_the_history_they_read_and_one_sample_per_step():
    env, _ = walked_env(GOAL.with_overrides({"history_len": 6}))
    assert person_features(env).shape == (45,)  # 6 = the current pose and 5 before it
    env, _ = walked_env(GOAL.with_overrides({"history_len": 5}))
    message = "HINN features need history_len >= 6 (the current pose and 5 before it), got 5"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        person_features(env)
    env, _ = walked_env(GOAL.with_overrides({"history_dt": 0.2}))
    with pytest.raises(
        ValueError,
        match=r"^HINN features assume history_dt == dt \(one sample per step\), got "
        r"history_dt=0\.2, dt=0\.1$",
    ):
        person_features(env)


def test_person_clearance_is_the_gap_between_the_person_and_the_cylinder():
    env, poses = walked_env(steps=0)
    person = poses[-1, 1]
    gap = math.hypot(person[0] - 8.4, person[1] - 9.6) - 0.5 - GOAL.person.radius
    assert person_clearance(env) == pytest.approx(gap, abs=1e-9)


def test_reduce_lidar_groups_rays_per_row_and_clips_to_its_range():
    ranges = np.array([[0.0, 5.0, 1.0, 7.0, 3.0], [8.0, 8.0, 8.0, 2.0, 8.0]])
    # 5 rays in 2 bins: rays 0-1 | 2-4 (the edge 2.5 rounds half to even, to 2)
    np.testing.assert_allclose(reduce_lidar(ranges, 6.0, 2), [[1e-6, 1 / 6], [1.0, 2 / 6]])
    np.testing.assert_allclose(reduce_lidar(ranges, 6.0, 1), [[1e-6], [2.0 / 6.0]])
    np.testing.assert_allclose(reduce_lidar(ranges[1], 4.0, 5), [1.0, 1.0, 1.0, 0.5, 1.0])
    for bins in (0, 6):
        with pytest.raises(
            ValueError, match=rf"^n_bins must lie in \[1, 5\] for 5 rays, got {bins}$"
        ):
            reduce_lidar(ranges, 6.0, bins)


def test_horizon_steps_take_positive_multiples_of_dt():
    np.testing.assert_array_equal(horizon_steps((0.1, 0.5, 2.0), 0.1), [1, 5, 20])
    np.testing.assert_array_equal(horizon_steps((0.1 + 5e-8,), 0.1), [1])  # rounding slack


@pytest.mark.parametrize(
    "horizons, dt",
    [((0.5, 0.25), 0.2), ((0.0, 0.4), 0.2), ((-0.2,), 0.2), ((0.1 + 2e-6,), 0.1)],
    ids=["not a multiple", "zero", "negative", "off by 2e-5 steps"],
)
def test_horizon_steps_refuse_anything_else_by_name(horizons, dt):
    message = f"horizons {list(horizons)} must be positive multiples of dt={dt}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        horizon_steps(horizons, dt)


def test_target_array_of_a_trajectory_without_a_full_future_is_empty_float32():
    trajectory = np.zeros((20, 3))
    empty = target_array(trajectory, (0.5, 2.0), 0.1)  # 20 poses, 2 s = 20 steps ahead
    assert empty.shape == (0, 2, 4) and empty.dtype == np.float32
    one = target_array(np.zeros((21, 3)), (0.5, 2.0), 0.1)
    assert one.shape == (1, 2, 4) and one.dtype == np.float32
    np.testing.assert_array_equal(one[0], [[0, 0, 0, 1], [0, 0, 0, 1]])


def test_poses_from_targets_on_batches_of_horizons():
    values = np.array([[[1.0, 2.0, 1.0, 0.0], [0.5, -1.0, 0.0, -1.0]]])  # (1, 2, 4)
    np.testing.assert_allclose(
        poses_from_targets(values), [[[1.0, 2.0, math.pi / 2], [0.5, -1.0, math.pi]]]
    )


def test_feature_spec_round_trips_through_its_dict():
    spec = FeatureSpec(n_history=3, n_lidar_bins=8, horizons=(0.5, 1.5))
    d = spec.to_dict()
    assert d == {"n_history": 3, "n_lidar_bins": 8, "horizons": [0.5, 1.5]}
    assert FeatureSpec.from_dict(d) == spec
    assert FeatureSpec.from_dict({"n_history": "4", "n_lidar_bins": 10.0, "horizons": ["1"]}) == (
        FeatureSpec(4, 10, (1.0,))
    )
