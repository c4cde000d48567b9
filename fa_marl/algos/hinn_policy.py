"""The HINN policy: the study's heuristic goal placed on the HINN's PREDICTED person pose.

Each step the Human Intent Neural Network (``fa_marl.hinn``) predicts where the person will
be ``lookahead`` s from now (in the person's current frame); the goal is ``ahead`` m in front
of (and ``left`` m beside) that predicted pose along the predicted heading, sent to the
navigation stack in goal mode. With a perfect predictor this is the ``oracle`` policy; with
the constant-offset assumption (lookahead 0) it is the ``heuristic``. (In the original study
the prediction never reached the robot; here it is the only thing that moves the goal.)

Privileged: the network's inputs are the person's features as recorded in the dataset
(``fa_marl.hinn.features.person_features``): the person's measured velocity, heading,
position history and its own 20-bin lidar. robot_0's observation holds the first ones but not
the person's lidar scan, so the policy reads the live env (the study used the person's laser
scan too). Route guidance is never used.

Loading goes through ``CheckpointedPolicy`` (``fa_marl.algos.checkpointed``): the checkpoint's
SHA-256 is checked against its manifest (``hinn_v1.json``), and the checkpoint's feature spec
must fit the env (history length and spacing, lidar rays for the bins). The HINN's own format
(``fa_marl.hinn.model.load_checkpoint``) is read by this class's ``read_payload``. A HINN
checkpoint without a manifest (``fa_marl.hinn.train.train`` alone writes none; the
``train-hinn`` command does) still loads, with ``describe()["manifest"]`` None.

``lookahead`` may be any value in [0, max horizon]: between the network's horizons (0.5,
1.0, 2.0 s) the predicted pose is interpolated linearly (position and heading), with the
current pose (0, 0, 0) at 0 s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointedPolicy, CheckpointMismatchError
from fa_marl.algos.policies import register_policy
from fa_marl.config import EnvConfig


@register_policy("hinn")
class HinnPolicy(CheckpointedPolicy):
    """Heuristic goal around the HINN-predicted person pose ``lookahead`` s ahead.

    Args:
        config: env config (``robot_action="goal"``).
        lookahead: prediction horizon used for the goal, s (default 1.0).
        ahead, left: goal offset in the predicted person's frame, m. Default ahead 1.0 m
            (``None``: ``best_distance``, 1.5 m, the heuristic's offset): with 1 s lookahead
            at walking speed the goal is then nominally as far ahead as the heuristic's, but
            turned toward where the person is going. Chosen on a tuning suite (v1 re-drawn
            with seed 1000, not v1 itself): front-zone fraction 0.57 vs 0.26 with ahead 1.5
            (the goal 2 m ahead outruns the zone) and 0.50 for the heuristic.
        checkpoint: HINN checkpoint path (default: the shipped ``hinn_v1.pt``).
        predictor: ``"hinn"`` (default, from ``checkpoint``), ``"cv"`` or ``"ctrv"`` (the
            baselines on the same measured (v, w): the same goal rule driven by a physics
            predictor, a control for what the learned prediction adds), or an object with
            ``predict(features (N, F)) -> (N, H, 4)`` and ``horizons`` (tests, other models).
    """

    action_mode = "goal"
    privileged = True
    method = "hinn"
    default_checkpoint = SHIPPED_DIR / "hinn_v1.pt"
    train_hint = (
        "train one with `fa-marl train-hinn --data DIR --out PATH` (the package ships "
        "fa_marl/checkpoints/hinn_v1.pt)"
    )
    #: ``fa_marl.hinn.train.train`` writes checkpoints without manifests (the CLI adds one)
    require_manifest = False

    def __init__(
        self,
        config: EnvConfig,
        lookahead: float = 1.0,
        ahead: float | None = 1.0,
        left: float = 0.0,
        checkpoint: str | None = None,
        predictor: Any = None,
    ) -> None:
        from fa_marl.hinn.features import FeatureSpec

        if predictor is None or predictor == "hinn":
            super().__init__(config, checkpoint)  # verifies and loads; sets self.predictor
        else:
            self.init_unloaded(config)
            if isinstance(predictor, str):
                predictor = KinematicPredictor(predictor)
            self.predictor = predictor
        predictor = self.predictor
        self.horizons = np.asarray(predictor.horizons, dtype=float)
        spec = getattr(getattr(predictor, "config", None), "features", None)
        self.spec = spec if spec is not None else FeatureSpec(horizons=tuple(self.horizons))
        if not (math.isfinite(lookahead) and 0 <= lookahead <= self.horizons.max() + 1e-9):
            raise ValueError(
                f"lookahead must lie in [0, {self.horizons.max():g}] s (the predictor's "
                f"horizons {self.horizons.tolist()}), got {lookahead}"
            )
        self.lookahead = float(lookahead)
        self.ahead = config.best_distance if ahead is None else float(ahead)
        self.left = float(left)
        self.last_prediction: np.ndarray | None = None  #: (x, y, theta) at lookahead

    def predicted_pose(self, env: Any) -> np.ndarray:
        """The predicted person pose (x, y, theta) at ``lookahead`` s, current person frame."""
        from fa_marl.hinn.features import person_features, poses_from_targets

        features = person_features(env, self.spec)
        out = np.asarray(self.predictor.predict(features[None]), dtype=float)[0]  # (H, 4)
        return interpolate_pose(poses_from_targets(out), self.horizons, self.lookahead)

    def goal(self, pose: np.ndarray) -> np.ndarray:
        """The goal (person frame, m) ``ahead``/``left`` of a predicted pose."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return pose[:2] + np.array([self.ahead * c - self.left * s, self.ahead * s + self.left * c])

    # -- checkpoint (CheckpointedPolicy hooks) -------------------------------------------
    def read_payload(self, path):
        """The HINN's own format: ``(net, checkpoint dict)``, validated by the HINN's loader
        (``weights_only=True``, keys, shapes, finite weights)."""
        from fa_marl.hinn.model import load_checkpoint

        return load_checkpoint(path)

    def load_payload(self, payload) -> None:
        from fa_marl.hinn.model import HinnPredictor

        net, _ = payload
        self.predictor = HinnPredictor(net)
        self.check_features(net.config.features)

    def check_env(self, path, manifest) -> None:
        """The HINN reads the person's features, not robot_0's observation, and predicts the
        same whatever robot action mode collected its data: the fit check is the feature
        spec's (``check_features``, run on the checkpoint's own spec once it is loaded)."""

    def check_features(self, spec) -> None:
        """Refuse an env whose history or lidar cannot produce the checkpoint's features."""
        cfg, path = self.config, self.checkpoint
        problems = []
        if cfg.history_len < spec.n_history + 1:
            problems.append(f"history_len >= {spec.n_history + 1} (the env has {cfg.history_len})")
        if cfg.history_stride != 1:
            problems.append(f"history_dt == dt (the env has {cfg.history_dt} vs {cfg.dt})")
        if cfg.lidar_rays < spec.n_lidar_bins:
            problems.append(
                f"lidar_rays >= {spec.n_lidar_bins} bins (the env has {cfg.lidar_rays})"
            )
        if problems:
            raise CheckpointMismatchError(f"HINN checkpoint {path} needs {'; '.join(problems)}")

    def describe(self) -> dict[str, Any]:
        if self.checkpoint is None:
            return {"predictor": type(self.predictor).__name__}
        return super().describe()

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if env is None or getattr(env, "world", None) is None:
            raise ValueError(
                "the hinn policy is privileged: act() needs the live, reset env (it reads the "
                "person's lidar and history)"
            )
        pose = self.predicted_pose(env)
        self.last_prediction = pose
        return np.clip(self.goal(pose) / self.config.goal_range, -1.0, 1.0)


class KinematicPredictor:
    """CV or CTRV on the features' measured (v, w), in ``HinnPredictor``'s output format."""

    horizons = np.array([0.5, 1.0, 2.0])

    def __init__(self, kind: str) -> None:
        if kind not in ("cv", "ctrv"):
            raise ValueError(f"predictor must be 'hinn', 'cv', 'ctrv' or an object, got {kind!r}")
        self.kind = kind

    def predict(self, features: np.ndarray) -> np.ndarray:
        from fa_marl.algos.predictors import ctrv_predict, cv_predict
        from fa_marl.hinn.features import V_INDEX, W_INDEX

        f = np.asarray(features, dtype=float)
        v, w = f[:, V_INDEX], f[:, W_INDEX]
        p = cv_predict(v, self.horizons) if self.kind == "cv" else ctrv_predict(v, w, self.horizons)
        return np.stack((p[..., 0], p[..., 1], np.sin(p[..., 2]), np.cos(p[..., 2])), axis=-1)


def interpolate_pose(poses: np.ndarray, horizons: np.ndarray, t: float) -> np.ndarray:
    """Pose (3,) at time ``t`` (at most the last horizon) from poses (H, 3) at ``horizons``
    and (0, 0, 0) at 0 s; linear in x, y and the (unwrapped) heading."""
    from fa_marl.algos.predictors import interpolate_track

    return interpolate_track(poses, horizons, np.array([min(t, horizons[-1])]))[0]
