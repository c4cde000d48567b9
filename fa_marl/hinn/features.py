"""The person's features and prediction targets, shared by the dataset and the HINN policy.

Everything here is expressed in the person's CURRENT frame (origin at the person, x along its
heading, y to its left) except the heading itself, which the study gave the network in the
world frame as (sin, cos). Units: m, rad, s.

Feature vector (``FEATURE_NAMES``, 45 values by default, float32):

=====================  =====  ==========================================================
name                   count  meaning
=====================  =====  ==========================================================
v, w                   2      the person's measured linear (m/s) and angular (rad/s) speed
                              over the last control step (``env.world.velocity[1]``)
sin_heading,           2      the person's world heading as (sin, cos), as in the study
cos_heading
hist_x{i}, hist_y{i}   10     the 5 history positions before the current one (oldest
                              first, ``history_dt`` = 0.1 s apart), person frame, m
hist_dtheta{i}         5      their headings relative to the current heading, rad
robot_x, robot_y       2      the robot's position in the person frame, m (the person
                              reacts to the robot: it is an obstacle in its lidar)
robot_sin, robot_cos   2      the robot's heading relative to the person's, (sin, cos)
robot_v, robot_w       2      the robot's measured (v, w)
lidar{j}               20     the person's 64 lidar rays reduced to 20 bins (min over
                              each group of consecutive rays, angles as
                              ``env.ray_angles``), divided by ``lidar_range``: values in
                              (0, 1], 1 = nothing within range; no sentinel values
=====================  =====  ==========================================================

The person's lidar is not part of robot_0's observation: a policy that uses these features
is privileged (it reads the person's scan and history from the live env), as the study's
HINN was (it used the person's laser scan too). Route guidance is deliberately NOT a
feature: a robot cannot know where the person means to go.

Targets (``target_array``): for each horizon h in ``HORIZONS`` (0.5, 1.0, 2.0 s) the person's
pose h seconds later in the current person frame as (x, y, sin dtheta, cos dtheta).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fa_marl.envs.geometry import to_frame, wrap_angle

HORIZONS: tuple[float, ...] = (0.5, 1.0, 2.0)  #: default prediction horizons, s
N_HISTORY = 5  #: past positions in the features
N_LIDAR_BINS = 20  #: reduced lidar bins
NEAR_OBSTACLE_DISTANCE = 1.0  #: m, person surface to obstacle/wall surface: "near obstacle"
TARGET_NAMES = ("x", "y", "sin_dtheta", "cos_dtheta")
ROBOT_INDEX, PERSON_INDEX = 0, 1


@dataclass(frozen=True)
class FeatureSpec:
    """What ``person_features`` computes; stored with datasets and checkpoints."""

    n_history: int = N_HISTORY
    n_lidar_bins: int = N_LIDAR_BINS
    horizons: tuple[float, ...] = HORIZONS

    def to_dict(self) -> dict:
        d = asdict(self)
        d["horizons"] = list(self.horizons)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> FeatureSpec:
        return cls(
            n_history=int(d["n_history"]),
            n_lidar_bins=int(d["n_lidar_bins"]),
            horizons=tuple(float(h) for h in d["horizons"]),
        )

    @property
    def names(self) -> list[str]:
        return feature_names(self.n_history, self.n_lidar_bins)

    @property
    def n_features(self) -> int:
        return len(self.names)


def feature_names(n_history: int = N_HISTORY, n_lidar_bins: int = N_LIDAR_BINS) -> list[str]:
    names = ["v", "w", "sin_heading", "cos_heading"]
    for i in range(n_history):
        names += [f"hist_x{i}", f"hist_y{i}"]
    names += [f"hist_dtheta{i}" for i in range(n_history)]
    names += ["robot_x", "robot_y", "robot_sin", "robot_cos", "robot_v", "robot_w"]
    names += [f"lidar{j}" for j in range(n_lidar_bins)]
    return names


FEATURE_NAMES = feature_names()
V_INDEX, W_INDEX = 0, 1  #: where (v, w) sit in the feature vector


def reduce_lidar(ranges: np.ndarray, lidar_range: float, n_bins: int = N_LIDAR_BINS) -> np.ndarray:
    """Reduce a scan (..., R) to (..., n_bins): min over groups of consecutive rays / range.

    Bin ``j`` takes the rays from ``round(j R / n_bins)`` up to ``round((j + 1) R / n_bins)``
    (numpy's rounding, half to even; R rays): sizes differ by at most one. Values are clipped
    to (0, 1], 1 meaning nothing seen within ``lidar_range``.
    """
    ranges = np.asarray(ranges, dtype=float)
    n_rays = ranges.shape[-1]
    if not 1 <= n_bins <= n_rays:
        raise ValueError(f"n_bins must lie in [1, {n_rays}] for {n_rays} rays, got {n_bins}")
    edges = np.linspace(0, n_rays, n_bins + 1).round().astype(int)
    reduced = np.minimum.reduceat(ranges, edges[:-1], axis=-1) / lidar_range
    return np.clip(reduced, 1e-6, 1.0)


def person_features(env, spec: FeatureSpec | None = None) -> np.ndarray:
    """The person's feature vector (float32, ``FEATURE_NAMES`` order) from a live env.

    Call it after ``reset`` or ``step``: it reads ``env.world`` (poses, measured velocities),
    ``env.history`` and ``env.lidar_ranges``.
    """
    spec = spec or FeatureSpec()
    cfg = env.config
    k = spec.n_history
    if cfg.history_len < k + 1:
        raise ValueError(
            f"HINN features need history_len >= {k + 1} (the current pose and {k} before it), "
            f"got {cfg.history_len}"
        )
    if cfg.history_stride != 1:
        raise ValueError(
            f"HINN features assume history_dt == dt (one sample per step), got "
            f"history_dt={cfg.history_dt}, dt={cfg.dt}"
        )
    world = env.world
    poses = world.poses()
    person, robot = poses[PERSON_INDEX], poses[ROBOT_INDEX]
    velocity = world.velocity
    past = env.history[PERSON_INDEX, -(k + 1) : -1]  # (k, 3) world, oldest first
    out = np.empty(spec.n_features, dtype=np.float32)
    out[0:2] = velocity[PERSON_INDEX]
    out[2] = math.sin(person[2])
    out[3] = math.cos(person[2])
    i = 4
    out[i : i + 2 * k] = to_frame(past[:, :2], person).ravel()
    i += 2 * k
    out[i : i + k] = wrap_angle(past[:, 2] - person[2])
    i += k
    out[i : i + 2] = to_frame(robot[:2], person)
    rel = float(wrap_angle(robot[2] - person[2]))
    out[i + 2] = math.sin(rel)
    out[i + 3] = math.cos(rel)
    out[i + 4 : i + 6] = velocity[ROBOT_INDEX]
    i += 6
    out[i:] = reduce_lidar(env.lidar_ranges[PERSON_INDEX], cfg.lidar_range, spec.n_lidar_bins)
    return out


def person_clearance(env) -> float:
    """The person's surface distance (m) to the nearest obstacle or wall surface."""
    person = env.world.poses()[PERSON_INDEX]
    return float(env.world.clearance(person[:2])) - env.config.person.radius


def horizon_steps(horizons, dt: float) -> np.ndarray:
    """Horizons (s) as whole control steps; a horizon that is not a multiple of dt raises."""
    steps = np.asarray(horizons, dtype=float) / dt
    rounded = np.round(steps).astype(int)
    if np.any(np.abs(steps - rounded) > 1e-6) or np.any(rounded < 1):
        raise ValueError(f"horizons {list(horizons)} must be positive multiples of dt={dt}")
    return rounded


def target_array(trajectory: np.ndarray, horizons, dt: float) -> np.ndarray:
    """Targets (N, H, 4) for every step of a recorded trajectory that has a full future.

    ``trajectory`` (T, 3) holds the person's world poses at steps 0..T-1 (step 0 = reset);
    sample t's targets are the poses at t + h/dt in the frame of pose t, as
    (x, y, sin dtheta, cos dtheta). N = T - max(h)/dt (later steps have no full future).
    """
    trajectory = np.asarray(trajectory, dtype=float)
    steps = horizon_steps(horizons, dt)
    n = len(trajectory) - int(steps.max())
    if n <= 0:
        return np.zeros((0, len(steps), 4), dtype=np.float32)
    origin = trajectory[:n]  # (N, 3)
    c, s = np.cos(origin[:, 2]), np.sin(origin[:, 2])
    out = np.empty((n, len(steps), 4))
    for j, k in enumerate(steps):
        future = trajectory[k : k + n]
        dx, dy = future[:, 0] - origin[:, 0], future[:, 1] - origin[:, 1]
        out[:, j, 0] = c * dx + s * dy
        out[:, j, 1] = -s * dx + c * dy
        dtheta = future[:, 2] - origin[:, 2]
        out[:, j, 2] = np.sin(dtheta)
        out[:, j, 3] = np.cos(dtheta)
    return out.astype(np.float32)


def poses_from_targets(values: np.ndarray) -> np.ndarray:
    """(..., 4) (x, y, sin, cos) -> (..., 3) (x, y, theta) with theta = atan2(sin, cos)."""
    values = np.asarray(values, dtype=float)
    theta = np.arctan2(values[..., 2], values[..., 3])
    return np.concatenate((values[..., :2], theta[..., None]), axis=-1)
