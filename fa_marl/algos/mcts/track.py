"""The track model: a learned forecast of the person's next seconds from its tracked poses.

The HINN sees the last 0.5 s of the person's walk; a turn that comes seconds later is
invisible to it. The scripted people (and people in general) walk in rhythms a longer
track shows: a zig-zag's legs have one length per route, the random route turns every 5 s.
The track model is an MLP that reads the person's tracked poses over the last
``history_s`` s and predicts its poses at every ``sample_dt`` up to ``horizon_s`` s ahead.

It reads only what robot_0 tracks of the person: its pose each control step (robot_0's
observation holds it) and its measured speed and turn rate. No scan, no route, no map.

Frames and units: features and targets are in the person's CURRENT frame (origin at the
person, x along its heading, y to its left), m, rad, s.

Feature vector (``TrackSpec.n_features``, 152 by default, float32):

==========================  =====  ====================================================
name                        count  meaning
==========================  =====  ====================================================
v, w                        2      measured linear (m/s) and angular (rad/s) speed
past{k}_x, past{k}_y        2K     the tracked position k x ``sample_dt`` s ago, k = 1..K
past{k}_sin, past{k}_cos    2K     (sin, cos) of its heading relative to the current one
past{k}_valid               K      1 if the track reaches back that far, else 0 (and the
                                   four values above are 0: the episode had not begun)
robot{k}_x, robot{k}_y      2K+2   only with ``robot_history``: the robot's position k x
                                   ``sample_dt`` s ago, k = 0..K (0 where invalid)
robot_sin, robot_cos        2      only with ``robot_history``: the robot's current
                                   heading relative to the person's
==========================  =====  ====================================================

``robot_history``: the features also read the robot's own poses (robot_0 knows them) over
the same window. A person that reacts to the robot (the learned adversary turns away from
it) is then forecast from where the robot has been and is; a scripted walker ignores it.

Targets (``(J, 4)``, J = ``horizon_s / sample_dt``): the pose j x ``sample_dt`` s ahead,
j = 1..J, as (x, y, sin dtheta, cos dtheta), current frame.

Mirror symmetry: a walk reflected across the person's heading (y -> -y, every heading
change and the turn rate negated) is as likely as the walk itself (left and right curves,
zig-zags starting either way). ``mirror_features`` / ``mirror_targets`` reflect a sample; a
``symmetric`` net predicts the mean of its forecast and the reflection of its forecast for
the reflected input, so its forecast of a reflected walk is the reflected forecast.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from fa_marl.envs.geometry import to_frame

CHECKPOINT_FORMAT = "fa_marl.track_model/1"


@dataclass(frozen=True)
class TrackSpec:
    """What the track model reads and predicts (stored in its checkpoint)."""

    history_s: float = 15.0
    """How far back the features reach, s: 2-3 zig-zag legs (5-8 s each at 0.5 m/s), 3
    random-route legs (5 s)."""
    sample_dt: float = 0.5
    """Spacing of the past samples and of the predicted poses, s."""
    horizon_s: float = 5.0
    """How far ahead it predicts, s: the search's tree (2 s) and its leaf rollout (3 s)."""
    robot_history: bool = False
    """Whether the features also hold the robot's poses over the window (module doc)."""

    def __post_init__(self) -> None:
        for key in ("history_s", "sample_dt", "horizon_s"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"track model {key} must be > 0 s, got {value}")
        for key in ("history_s", "horizon_s"):
            ratio = getattr(self, key) / self.sample_dt
            if abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"track model {key} must be a multiple of sample_dt")
        if not isinstance(self.robot_history, bool):
            raise ValueError(
                f"track model robot_history must be true or false, got {self.robot_history!r}"
            )

    @property
    def n_past(self) -> int:
        return round(self.history_s / self.sample_dt)

    @property
    def horizons(self) -> np.ndarray:
        """(J,) the prediction times, s."""
        return self.sample_dt * np.arange(1, round(self.horizon_s / self.sample_dt) + 1)

    @property
    def n_person_features(self) -> int:
        """Features of the person's own track (the first ones)."""
        return 2 + 5 * self.n_past

    @property
    def n_features(self) -> int:
        robot = 2 * (self.n_past + 1) + 2 if self.robot_history else 0
        return self.n_person_features + robot

    def stride(self, dt: float) -> int:
        """Control steps per ``sample_dt``."""
        ratio = self.sample_dt / dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"sample_dt {self.sample_dt} s is not a multiple of dt {dt} s")
        return round(ratio)

    def to_dict(self) -> dict:
        return asdict(self)


def track_features(
    track: np.ndarray,
    index: np.ndarray,
    velocity: np.ndarray,
    spec: TrackSpec,
    dt: float,
    robot: np.ndarray | None = None,
) -> np.ndarray:
    """The features (N, F) at steps ``index`` (N,) of a track.

    Args:
        track: (T, 3) the person's tracked world poses, one per control step, oldest first.
        index: the steps whose features to compute (the "now" of each sample).
        velocity: (N, 2) the measured (v, w) at those steps.
        spec: the ``TrackSpec``.
        dt: control step, s.
        robot: (T, 3) the robot's world poses at the same steps (``spec.robot_history``
            needs them; otherwise they are ignored).
    """
    index = np.asarray(index, dtype=int)
    if spec.robot_history and (robot is None or np.shape(robot) != np.shape(track)):
        raise ValueError(
            "this track model reads the robot's poses too (robot_history): pass them, one "
            f"per person pose, got {None if robot is None else np.shape(robot)} for a track "
            f"of {np.shape(track)}"
        )
    stride, k = spec.stride(dt), spec.n_past
    now = track[index]  # (N, 3)
    back = index[:, None] - stride * np.arange(1, k + 1)[None, :]  # (N, K)
    valid = back >= 0
    past = track[np.maximum(back, 0)]  # (N, K, 3)
    c, s = np.cos(now[:, 2])[:, None], np.sin(now[:, 2])[:, None]
    dx, dy = past[..., 0] - now[:, None, 0], past[..., 1] - now[:, None, 1]
    dtheta = past[..., 2] - now[:, None, 2]
    blocks = (c * dx + s * dy, -s * dx + c * dy, np.sin(dtheta), np.cos(dtheta))
    out = np.zeros((len(index), spec.n_features), dtype=np.float32)
    out[:, :2] = velocity
    for b, values in enumerate(blocks):
        out[:, 2 + b * k : 2 + (b + 1) * k] = np.where(valid, values, 0.0)
    out[:, 2 + 4 * k : 2 + 5 * k] = valid
    if spec.robot_history:
        robot = np.asarray(robot, dtype=float)
        steps = np.concatenate((index[:, None], back), axis=1)  # (N, K + 1): now, then past
        seen = np.concatenate((np.ones((len(index), 1), bool), valid), axis=1)
        where = robot[np.maximum(steps, 0)]
        rx, ry = where[..., 0] - now[:, None, 0], where[..., 1] - now[:, None, 1]
        first = spec.n_person_features
        out[:, first : first + k + 1] = np.where(seen, c * rx + s * ry, 0.0)
        out[:, first + k + 1 : first + 2 * k + 2] = np.where(seen, -s * rx + c * ry, 0.0)
        heading = robot[index, 2] - now[:, 2]
        out[:, first + 2 * k + 2], out[:, first + 2 * k + 3] = np.sin(heading), np.cos(heading)
    return out


TARGET_MIRROR = np.array([1.0, -1.0, -1.0, 1.0])
"""A target's (x, y, sin dtheta, cos dtheta) times this is the target reflected across the
person's heading."""


def feature_mirror(spec: TrackSpec) -> np.ndarray:
    """(F,) signs: features times these are the features of the track reflected across the
    person's heading (the turn rate, the past samples' y and the sines of their heading
    changes negated)."""
    k, sign = spec.n_past, np.ones(spec.n_features)
    sign[1] = -1.0
    sign[2 + k : 2 + 3 * k] = -1.0  # the y block, then the sin block
    if spec.robot_history:
        first = spec.n_person_features
        sign[first + k + 1 : first + 2 * k + 2] = -1.0  # the robot's y block
        sign[first + 2 * k + 2] = -1.0  # its heading's sine
    return sign


def mirror_features(features: np.ndarray, spec: TrackSpec) -> np.ndarray:
    """The features (N, F) of the same tracks reflected across the person's heading."""
    return (features * feature_mirror(spec)).astype(np.asarray(features).dtype)


def mirror_targets(targets: np.ndarray) -> np.ndarray:
    """Targets (..., J, 4) reflected across the person's heading: y and sin dtheta negated."""
    return (targets * TARGET_MIRROR).astype(np.asarray(targets).dtype)


def track_targets(track: np.ndarray, spec: TrackSpec, dt: float, index: np.ndarray) -> np.ndarray:
    """The targets (N, J, 4) at steps ``index``: the poses ``spec.horizons`` later in the frame
    of the pose at ``index`` (the track must reach that far: ``index + J stride < T``)."""
    index = np.asarray(index, dtype=int)
    stride = spec.stride(dt)
    ahead = index[:, None] + stride * np.arange(1, len(spec.horizons) + 1)[None, :]
    if len(index) and ahead.max() >= len(track):
        raise ValueError("track_targets: a sample's future runs past the track's end")
    now, future = track[index], track[ahead]
    out = np.empty((len(index), len(spec.horizons), 4), dtype=np.float32)
    for i in range(len(index)):
        out[i, :, :2] = to_frame(future[i, :, :2], now[i])
    dtheta = future[..., 2] - now[:, None, 2]
    out[..., 2], out[..., 3] = np.sin(dtheta), np.cos(dtheta)
    return out


class TrackNet(nn.Module):
    """MLP from the features to the targets, with the data's normalisation stored as buffers.

    The output is the residual over constant velocity (``x = v t``, ``y = 0``, heading
    unchanged), normalised per target: the net learns what a straight walk does not predict.
    ``symmetric``: the forecast is averaged with the reflected forecast of the reflected
    input (module doc), which makes it mirror-symmetric by construction.
    """

    def __init__(
        self, spec: TrackSpec, hidden: tuple[int, ...] = (256, 256), symmetric: bool = False
    ) -> None:
        super().__init__()
        self.spec, self.hidden, self.symmetric = spec, tuple(hidden), bool(symmetric)
        # Not buffers: a checkpoint holds the weights and the normalisation only.
        self._feature_sign = torch.tensor(feature_mirror(spec), dtype=torch.float32)
        self._target_sign = torch.tensor(TARGET_MIRROR, dtype=torch.float32)
        n_in, n_out = spec.n_features, 4 * len(spec.horizons)
        layers: list[nn.Module] = []
        for width in self.hidden:
            layers += [nn.Linear(n_in, width), nn.ReLU()]
            n_in = width
        layers.append(nn.Linear(n_in, n_out))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("horizons", torch.tensor(spec.horizons, dtype=torch.float32))
        self.register_buffer("in_mean", torch.zeros(spec.n_features))
        self.register_buffer("in_std", torch.ones(spec.n_features))
        self.register_buffer("out_mean", torch.zeros(n_out))
        self.register_buffer("out_std", torch.ones(n_out))

    def cv_targets(self, features: torch.Tensor) -> torch.Tensor:
        """(N, J, 4) the constant-velocity targets."""
        out = torch.zeros(len(features), len(self.horizons), 4, dtype=features.dtype)
        out[..., 0] = features[:, :1] * self.horizons
        out[..., 3] = 1.0
        return out

    def fit_normalisation(self, features: torch.Tensor, targets: torch.Tensor) -> None:
        residual = (targets - self.cv_targets(features)).flatten(1)
        self.in_mean.copy_(features.mean(0))
        self.in_std.copy_(features.std(0).clamp_min(1e-3))
        self.out_mean.copy_(residual.mean(0))
        self.out_std.copy_(residual.std(0).clamp_min(1e-3))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(N, F) -> (N, J, 4) predicted targets."""
        if not self.symmetric:
            return self._forecast(features)
        n = len(features)
        both = self._forecast(torch.cat((features, features * self._feature_sign)))
        return 0.5 * (both[:n] + both[n:] * self._target_sign)

    def _forecast(self, features: torch.Tensor) -> torch.Tensor:
        h = self.mlp((features - self.in_mean) / self.in_std) * self.out_std + self.out_mean
        return self.cv_targets(features) + h.view(len(features), -1, 4)


def pose_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(N, J) position error, m."""
    return (pred[..., :2] - target[..., :2]).norm(dim=-1)


def track_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared position error (m^2) plus the heading's (sin, cos) squared error."""
    return ((pred - target) ** 2).sum(-1).mean()


class TrackPredictor:
    """Numpy inference of one ``TrackNet`` for a single live track (no torch call per step).

    ``predict(track (T, 3), velocity (2,), dt, robot=None) -> (J, 3)`` poses (x, y, theta)
    in the current person frame at ``spec.horizons``; ``robot`` (T, 3), the robot's world
    poses at the track's steps, for a model with ``spec.robot_history``.
    """

    def __init__(self, net: TrackNet) -> None:
        self.spec, self.symmetric = net.spec, net.symmetric
        sd = {k: v.detach().double().numpy() for k, v in net.state_dict().items()}
        names = [n for n, m in net.mlp.named_children() if isinstance(m, nn.Linear)]
        self.weights = [(sd[f"mlp.{n}.weight"].T.copy(), sd[f"mlp.{n}.bias"]) for n in names]
        self.in_mean, self.in_std = sd["in_mean"], sd["in_std"]
        self.out_mean, self.out_std = sd["out_mean"], sd["out_std"]
        self.horizons = self.spec.horizons

    def predict(
        self,
        track: np.ndarray,
        velocity: np.ndarray,
        dt: float,
        robot: np.ndarray | None = None,
    ) -> np.ndarray:
        track = np.asarray(track, dtype=float)
        now = np.array([len(track) - 1])
        x = track_features(track, now, np.asarray(velocity, float)[None], self.spec, dt, robot)
        if self.symmetric:
            x = np.concatenate((x, mirror_features(x, self.spec)))
        h = (x.astype(float) - self.in_mean) / self.in_std
        for i, (w, b) in enumerate(self.weights):
            h = h @ w + b
            if i < len(self.weights) - 1:
                np.maximum(h, 0.0, out=h)
        out = (h * self.out_std + self.out_mean).reshape(len(x), -1, 4)
        out[..., 0] += float(velocity[0]) * self.horizons
        out[..., 3] += 1.0
        out = 0.5 * (out[0] + mirror_targets(out[1])) if self.symmetric else out[0]
        theta = np.arctan2(out[:, 2], out[:, 3])
        return np.column_stack((out[:, :2], theta))
