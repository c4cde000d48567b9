"""The HINN policy's goal rule on hand-built predictions (offsets to the side, clipping, the
features it asks for), its checkpoint's fit checks with their messages in full, the
kinematic controls against CV and CTRV written out here, and each refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fa_marl.algos.checkpointed import CheckpointMismatchError
from fa_marl.algos.hinn_policy import HinnPolicy, KinematicPredictor, interpolate_pose
from fa_marl.config import EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.hinn.features import FeatureSpec, person_features
from fa_marl.hinn.model import HinnNet, ModelConfig, checkpoint_dict
from tests.helpers import exactly

GOAL = EnvConfig(robot_action="goal")


class Fixed:
    """Predicts the given poses (x, y, theta) at horizons 0.5, 1 and 2 s and records the
    features it was given."""

    horizons = np.array([0.5, 1.0, 2.0])

    def __init__(self, poses, spec: FeatureSpec | None = None, dtype=float, then=None):
        self.poses = np.asarray(poses, dtype=float)
        self.dtype, self.then = dtype, then  # the output rounded to dtype, then cast to then
        self.seen = []
        if spec is not None:
            self.config = type("Config", (), {"features": spec})()

    def predict(self, features):
        self.seen.append(np.array(features))
        p = self.poses
        out = np.stack((p[:, 0], p[:, 1], np.sin(p[:, 2]), np.cos(p[:, 2])), -1)[None]
        out = out.astype(self.dtype)
        return out if self.then is None else out.astype(self.then)


POSES = [[0.3, 0.1, 0.2], [0.6, 0.3, 0.5], [1.0, 0.9, 1.1]]


@pytest.fixture()
def env():
    e = FollowAheadEnv(GOAL)
    e.reset(seed=1)
    return e


def test_the_goal_is_the_offset_turned_by_the_predicted_heading(env):
    policy = HinnPolicy(GOAL, lookahead=1.0, ahead=1.2, left=0.7, predictor=Fixed(POSES))
    x, y, th = 0.6, 0.3, 0.5
    goal = (
        x + 1.2 * math.cos(th) - 0.7 * math.sin(th),
        y + 1.2 * math.sin(th) + 0.7 * math.cos(th),
    )
    np.testing.assert_allclose(policy.act(np.zeros(111), env), np.array(goal) / 5.0, atol=1e-12)
    np.testing.assert_allclose(policy.last_prediction, [x, y, th], atol=1e-12)
    right = HinnPolicy(GOAL, lookahead=1.0, ahead=0.0, left=-1.0, predictor=Fixed(POSES))
    expected = (x + math.sin(th), y - math.cos(th))
    np.testing.assert_allclose(right.act(np.zeros(111), env), np.array(expected) / 5.0, atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_goals_beyond_the_goal_range_are_clipped(env, sign):
    far = [[sign * 9.0, sign * 8.0, 0.0]] * 3
    policy = HinnPolicy(GOAL, lookahead=1.0, predictor=Fixed(far))
    np.testing.assert_array_equal(policy.act(np.zeros(111), env), [sign, sign])


def test_a_float32_prediction_is_used_in_double_precision(env):
    # a float32 prediction, and the same numbers handed over as float64
    policy = HinnPolicy(GOAL, lookahead=1.5, predictor=Fixed(POSES, dtype=np.float32))
    same = Fixed(POSES, dtype=np.float32, then=np.float64)
    reference = HinnPolicy(GOAL, lookahead=1.5, predictor=same)
    pose = policy.predicted_pose(env)
    assert pose.dtype == np.float64
    # converted first: every later step in float64, bit for bit the reference's
    np.testing.assert_array_equal(pose, reference.predicted_pose(env))


def test_the_features_asked_for_are_the_predictors_spec(env):
    spec = FeatureSpec(n_history=3, n_lidar_bins=8)
    predictor = Fixed(POSES, spec)
    policy = HinnPolicy(GOAL, predictor=predictor)
    assert policy.spec == spec
    policy.act(np.zeros(111), env)
    (seen,) = predictor.seen
    assert seen.shape == (1, spec.n_features)
    np.testing.assert_array_equal(seen[0], person_features(env, spec))
    plain = HinnPolicy(GOAL, predictor=Fixed(POSES))  # no spec of its own: the horizons'
    assert plain.spec == FeatureSpec(horizons=(0.5, 1.0, 2.0))


def test_interpolation_between_horizons_and_beyond_the_last():
    poses = np.array(POSES)
    horizons = np.array([0.5, 1.0, 2.0])
    np.testing.assert_allclose(interpolate_pose(poses, horizons, 0.25), [0.15, 0.05, 0.1])
    np.testing.assert_allclose(interpolate_pose(poses, horizons, 1.5), [0.8, 0.6, 0.8])
    np.testing.assert_allclose(interpolate_pose(poses, horizons, 3.0), POSES[2])


def test_lookahead_bounds_are_the_predictors_horizons():
    assert HinnPolicy(GOAL, lookahead=2.0, predictor=Fixed(POSES)).lookahead == 2.0
    assert HinnPolicy(GOAL, lookahead=2.0 + 1e-9, predictor=Fixed(POSES)).lookahead > 2.0
    assert HinnPolicy(GOAL, lookahead=0.0, predictor=Fixed(POSES)).lookahead == 0.0
    for bad in (2.01, -0.1, math.nan, math.inf):
        message = (
            f"lookahead must lie in [0, 2] s (the predictor's horizons [0.5, 1.0, 2.0]), got {bad}"
        )
        with pytest.raises(ValueError, match=exactly(message)):
            HinnPolicy(GOAL, lookahead=bad, predictor=Fixed(POSES))


def test_integer_horizons_are_read_as_seconds():
    predictor = Fixed(POSES)
    predictor.horizons = [1, 2, 4]
    message = "lookahead must lie in [0, 4] s (the predictor's horizons [1.0, 2.0, 4.0]), got 5"
    with pytest.raises(ValueError, match=exactly(message)):
        HinnPolicy(GOAL, lookahead=5, predictor=predictor)


def test_the_named_hinn_predictor_is_the_shipped_checkpoint():
    by_name = HinnPolicy(GOAL, predictor="hinn")
    assert by_name.describe()["checkpoint"].endswith("hinn_v1.pt")
    assert len(by_name.predictor.weights) == 4  # three hidden layers and the output


def test_defaults_one_second_and_one_metre_ahead():
    policy = HinnPolicy(GOAL, predictor=Fixed(POSES))
    assert policy.last_prediction is None
    assert (policy.lookahead, policy.ahead, policy.left) == (1.0, 1.0, 0.0)
    assert (
        HinnPolicy(GOAL.replace(best_distance=1.3), ahead=None, predictor=Fixed(POSES)).ahead == 1.3
    )


def test_describe_names_a_predictor_without_a_checkpoint():
    assert HinnPolicy(GOAL, predictor=Fixed(POSES)).describe() == {"predictor": "Fixed"}
    assert HinnPolicy(GOAL, predictor="cv").describe() == {"predictor": "KinematicPredictor"}


class NoWorld:
    world = None


@pytest.mark.parametrize("live", [None, object(), NoWorld()], ids=["none", "no world", "not reset"])
def test_act_needs_the_live_reset_env(live):
    policy = HinnPolicy(GOAL, predictor=Fixed(POSES))
    message = (
        "the hinn policy is privileged: act() needs the live, reset env (it reads the "
        "person's lidar and history)"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        policy.act(np.zeros(111), live)


# -- the kinematic controls --------------------------------------------------------------------
def features_with(v: float, w: float) -> np.ndarray:
    f = np.zeros((1, FeatureSpec().n_features))
    f[0, 0], f[0, 1] = v, w
    return f


def test_cv_walks_straight_at_the_measured_speed():
    cv = KinematicPredictor("cv")
    assert cv.kind == "cv"
    out = cv.predict(features_with(0.5, 0.4))  # the turn rate is ignored
    expected = [[0.25, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]
    np.testing.assert_allclose(out[0], expected, atol=1e-12)


def test_ctrv_walks_the_arc_of_the_measured_turn():
    ctrv = KinematicPredictor("ctrv")
    v, w = 0.5, 0.4
    out = ctrv.predict(features_with(v, w))
    for row, t in zip(out[0], (0.5, 1.0, 2.0)):
        th = w * t
        expected = [v / w * math.sin(th), v / w * (1 - math.cos(th)), math.sin(th), math.cos(th)]
        np.testing.assert_allclose(row, expected, atol=1e-12)


def test_features_as_lists_are_read_as_numbers():
    out = KinematicPredictor("cv").predict([[0.4, 0.0] + [0.0] * (FeatureSpec().n_features - 2)])
    np.testing.assert_allclose(out[0, :, 0], [0.2, 0.4, 0.8])


def test_an_unknown_kinematic_kind_is_refused():
    message = "predictor must be 'hinn', 'cv', 'ctrv' or an object, got 'CV'"
    with pytest.raises(ValueError, match=exactly(message)):
        HinnPolicy(GOAL, predictor="CV")


# -- checkpoints -------------------------------------------------------------------------------
def small_checkpoint(path):
    """A one-hidden-layer HINN (the shipped one has three) with the default features."""
    torch.manual_seed(0)
    net = HinnNet(ModelConfig(hidden=(8,)))
    torch.save(checkpoint_dict(net), path)
    return net


def test_the_given_checkpoint_is_the_one_loaded(tmp_path):
    path = tmp_path / "small.pt"
    small_checkpoint(path)
    policy = HinnPolicy(GOAL, checkpoint=str(path))
    assert len(policy.predictor.weights) == 2  # one hidden layer: not the shipped (3 hidden)
    assert policy.describe()["checkpoint"] == str(path)


@pytest.mark.parametrize(
    ("changes", "needs"),
    [
        ({"history_len": 5}, "history_len >= 6 (the env has 5)"),
        ({"history_dt": 0.2}, "history_dt == dt (the env has 0.2 vs 0.1)"),
        ({"lidar_rays": 19}, "lidar_rays >= 20 bins (the env has 19)"),
        (
            {"history_len": 4, "history_dt": 0.3, "lidar_rays": 8},
            "history_len >= 6 (the env has 4); history_dt == dt (the env has 0.3 vs 0.1); "
            "lidar_rays >= 20 bins (the env has 8)",
        ),
    ],
)
def test_an_env_that_cannot_feed_the_checkpoint_is_refused(tmp_path, changes, needs):
    path = tmp_path / "small.pt"
    small_checkpoint(path)  # 5 history samples, 20 lidar bins
    with pytest.raises(
        CheckpointMismatchError, match=exactly(f"HINN checkpoint {path} needs {needs}")
    ):
        HinnPolicy(GOAL.replace(**changes), checkpoint=str(path))


def test_an_env_exactly_at_the_checkpoints_needs_is_accepted(tmp_path):
    path = tmp_path / "small.pt"
    small_checkpoint(path)
    policy = HinnPolicy(GOAL.replace(history_len=6, lidar_rays=20), checkpoint=str(path))
    env = FollowAheadEnv(policy.config)
    env.reset(seed=0)
    assert policy.act(np.zeros(1), env).shape == (2,)
