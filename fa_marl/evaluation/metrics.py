"""Follow-ahead metrics, per episode and aggregated with 95% confidence intervals.

The robot should stay ``best_distance`` (1.5 m by default) in front of a walking person; the
front zone is the task's own definition (``fa_marl.envs.reward.in_front_zone``).
Every episode is scored on its own: ``return`` is the sum of that episode's
rewards only. (The study we reimplement reported "cumulative reward per
episode" as a running sum across episodes that was never reset; we do not.)

Units: distances and clearances in metres, bearings in degrees, rewards in
the environment's reward units, lengths in steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fa_marl.envs.reward import in_front_zone

Z_975 = 1.959963984540054
"""Standard normal 0.975 quantile (two-sided 95%)."""

# Student-t 0.975 quantiles for 1..30 degrees of freedom.
_T_975 = (
    12.706204736,
    4.302652730,
    3.182446305,
    2.776445105,
    2.570581836,
    2.446911851,
    2.364624252,
    2.306004135,
    2.262157163,
    2.228138852,
    2.200985160,
    2.178812830,
    2.160368656,
    2.144786688,
    2.131449546,
    2.119905299,
    2.109815578,
    2.100922040,
    2.093024054,
    2.085963447,
    2.079613845,
    2.073873068,
    2.068657610,
    2.063898562,
    2.059538553,
    2.055529439,
    2.051830516,
    2.048407142,
    2.045229642,
    2.042272456,
)

_FLOAT_FIELDS = ("reward", "distance", "bearing_deg", "clearance")
_BOOL_FIELDS = ("obstacle_collision", "person_collision", "lost")
_FLAG_KEYS = ("obstacle_collision", "person_collision", "lost", "success")
_MEAN_KEYS = (
    "return",
    "reward_per_step",
    "front_zone_frac",
    "dist_err_mean",
    "bearing_err_mean_deg",
    "length",
)
_FRACTION_KEYS = ("front_zone_frac",)  #: per-episode means bounded in [0, 1]
EPISODE_KEYS = (*_MEAN_KEYS, *_FLAG_KEYS, "min_clearance")
"""Keys of the dict returned by :func:`episode_metrics`."""


@dataclass(frozen=True)
class EpisodeTrace:
    """Per-step record of ONE episode; every array has the same length T >= 1.

    Attributes:
        reward: per-step reward (float, reward units); finite.
        distance: robot-person centre distance (m); finite, >= 0.
        bearing_deg: robot bearing in the person's frame (degrees, signed,
            0 = straight ahead of the person); finite.
        obstacle_collision: per step, robot collided with an obstacle (bool).
        person_collision: per step, robot collided with the person (bool).
        lost: per step, the person is lost, i.e. distance > 5 m (bool).
        clearance: robot surface to nearest obstacle surface (m); not NaN,
            may be +inf when the scene has no obstacles.
        route: route label of the episode (metadata).
        density: crowd/obstacle density label of the episode (metadata).
        episode_id: episode index (metadata).
        best_distance: the desired robot-person distance (m) the episode ran with
            (``EnvConfig.best_distance``); the front zone and the distance error use it.

    Inputs are copied into 1-D numpy arrays (float64 or bool). Boolean fields
    also accept 0/1 numbers. Invalid input raises ``ValueError`` naming the
    field.
    """

    reward: np.ndarray
    distance: np.ndarray
    bearing_deg: np.ndarray
    obstacle_collision: np.ndarray
    person_collision: np.ndarray
    lost: np.ndarray
    clearance: np.ndarray
    route: str = ""
    density: str = ""
    episode_id: int = 0
    best_distance: float = 1.5

    def __post_init__(self) -> None:
        """Convert the per-step fields to arrays and validate them."""
        for name in _FLOAT_FIELDS:
            object.__setattr__(self, name, _as_float_array(name, getattr(self, name)))
        for name in _BOOL_FIELDS:
            object.__setattr__(self, name, _as_bool_array(name, getattr(self, name)))
        length = self.length
        for name in (*_FLOAT_FIELDS, *_BOOL_FIELDS):
            size = getattr(self, name).size
            if size != length:
                raise ValueError(
                    f"EpisodeTrace.{name}: length {size} differs from reward length {length}"
                )
        for name in ("reward", "distance", "bearing_deg"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"EpisodeTrace.{name}: values must be finite")
        if np.any(self.distance < 0.0):
            raise ValueError("EpisodeTrace.distance: values must be >= 0 m")
        if np.any(self.clearance == -np.inf):
            raise ValueError("EpisodeTrace.clearance: -inf is not allowed")

    @property
    def length(self) -> int:
        """Number of steps T in the episode."""
        return int(self.reward.size)


def _as_1d(name: str, values: object) -> np.ndarray:
    """Return ``values`` as a non-empty 1-D array, or raise naming ``name``."""
    array = np.array(values)
    if array.ndim != 1:
        raise ValueError(f"EpisodeTrace.{name}: expected a 1-D array, got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"EpisodeTrace.{name}: empty (need at least one step)")
    return array


def _as_float_array(name: str, values: object) -> np.ndarray:
    """Return ``values`` as a NaN-free 1-D float64 array."""
    array = _as_1d(name, values)
    try:
        array = array.astype(np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"EpisodeTrace.{name}: values must be numeric") from err
    if np.any(np.isnan(array)):
        raise ValueError(f"EpisodeTrace.{name}: contains NaN")
    return array


def _as_bool_array(name: str, values: object) -> np.ndarray:
    """Return ``values`` as a 1-D bool array; numbers must be exactly 0 or 1."""
    array = _as_1d(name, values)
    if array.dtype == np.bool_:
        return array
    if not np.issubdtype(array.dtype, np.number):
        raise ValueError(f"EpisodeTrace.{name}: values must be bool or 0/1")
    if np.any(np.isnan(array)):
        raise ValueError(f"EpisodeTrace.{name}: contains NaN")
    if not np.all((array == 0) | (array == 1)):
        raise ValueError(f"EpisodeTrace.{name}: values must be bool or 0/1")
    return array.astype(bool)


def episode_metrics(trace: EpisodeTrace) -> dict[str, float]:
    """Score one episode; all values are plain Python floats.

    Keys:
        return: sum of this episode's rewards (never carried across episodes).
        reward_per_step: mean reward per step.
        front_zone_frac: fraction of steps in the front zone
            (``|d - best_distance| < 0.5`` m and ``|bearing| < 25`` degrees).
        dist_err_mean: mean ``|d - best_distance|`` (m).
        bearing_err_mean_deg: mean ``|bearing|`` (degrees).
        obstacle_collision, person_collision, lost: 1.0 if the event happened
            at any step, else 0.0.
        success: 1.0 if none of the three events happened, else 0.0.
        min_clearance: minimum clearance over steps (m); +inf if no obstacles.
        length: number of steps T.
    """
    dist_err = np.abs(trace.distance - trace.best_distance)
    bearing_err = np.abs(trace.bearing_deg)
    in_front = in_front_zone(trace.distance, trace.bearing_deg, trace.best_distance)
    flags = {name: bool(np.any(getattr(trace, name))) for name in _BOOL_FIELDS}
    return {
        "return": float(np.sum(trace.reward)),
        "reward_per_step": float(np.mean(trace.reward)),
        "front_zone_frac": float(np.mean(in_front)),
        "dist_err_mean": float(np.mean(dist_err)),
        "bearing_err_mean_deg": float(np.mean(bearing_err)),
        **{name: float(hit) for name, hit in flags.items()},
        "success": float(not any(flags.values())),
        "min_clearance": float(np.min(trace.clearance)),
        "length": float(trace.length),
    }


def t_quantile_975(df: int) -> float:
    """Student-t 0.975 quantile for ``df`` >= 1 degrees of freedom.

    Exact table for df <= 30; beyond, the Cornish-Fisher expansion around the
    normal quantile (error below 1e-4), which tends to 1.96.
    """
    if df < 1:
        raise ValueError(f"df must be >= 1, got {df}")
    if df <= len(_T_975):
        return _T_975[df - 1]
    z = Z_975
    first = (z**3 + z) / (4.0 * df)
    second = (5.0 * z**5 + 16.0 * z**3 + 3.0 * z) / (96.0 * df**2)
    return z + first + second


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Return ``(mean, half_width)`` of a 95% Student-t interval for the mean.

    ``half_width = t_{0.975, n-1} * sd / sqrt(n)`` with the sample standard
    deviation (ddof=1). With n == 1 the half-width is NaN.
    """
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        raise ValueError("mean_ci95: values is empty")
    mean = float(np.mean(array))
    n = array.size
    if n == 1:
        return mean, math.nan
    sd = float(np.std(array, ddof=1))
    return mean, t_quantile_975(n - 1) * sd / math.sqrt(n)


def wilson_interval(successes: int, n: int, z: float = Z_975) -> tuple[float, float]:
    """Wilson score interval ``(lower, upper)`` for ``successes`` out of ``n``."""
    if n < 1:
        raise ValueError(f"wilson_interval: n must be >= 1, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: successes must be in [0, {n}]")
    p = successes / n
    z2_n = z * z / n
    centre = (p + z2_n / 2.0) / (1.0 + z2_n)
    half = z / (1.0 + z2_n) * math.sqrt(p * (1.0 - p) / n + z2_n / (4.0 * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_ci95(flags: Sequence[float]) -> tuple[float, float]:
    """Return ``(rate, half_width)``: the Wilson half-width ``(upper-lower)/2``."""
    array = np.asarray(flags, dtype=np.float64)
    if array.size == 0:
        raise ValueError("rate_ci95: flags is empty")
    successes = int(np.count_nonzero(array))
    lower, upper = wilson_interval(successes, array.size)
    return successes / array.size, (upper - lower) / 2.0


def _column(metrics_list: Sequence[dict[str, float]], key: str) -> np.ndarray:
    """Collect ``key`` from every episode dict, raising if any lacks it."""
    try:
        return np.array([m[key] for m in metrics_list], dtype=np.float64)
    except KeyError as err:
        raise ValueError(f"aggregate: an episode dict is missing key {key!r}") from err


def _finite_mean_ci95(values: np.ndarray) -> tuple[float, float]:
    """:func:`mean_ci95` over the finite values only; ``(nan, nan)`` if none."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return math.nan, math.nan
    return mean_ci95(finite)


def aggregate(metrics_list: Sequence[dict[str, float]]) -> dict[str, float]:
    """Aggregate per-episode dicts (from :func:`episode_metrics`) with 95% CIs.

    Returns plain floats (NaN allowed):
        episodes: number of episodes n.
        return_mean, reward_per_step, front_zone_frac, dist_err_mean,
        bearing_err_mean_deg, length_mean: means over episodes, each with a
            ``<key>_ci95`` Student-t half-width (NaN when n == 1).
        obstacle_collision_rate, person_collision_rate, lost_rate,
        success_rate: fraction of episodes with the flag, each with a
            ``<key>_ci95`` that is the Wilson score half-width
            ``(upper - lower) / 2`` at z = 1.96.
        ``<key>_ci95_low`` and ``<key>_ci95_high`` for the bounded quantities
            (``front_zone_frac`` and the rates): the interval's ends, inside
            [0, 1] (the t interval clipped to [0, 1]; Wilson's own ends), so a
            fraction's interval never runs past its bounds on small groups.
        min_clearance_mean (+ ``_ci95``): mean of the per-episode minimum
            clearance (m) over episodes with FINITE clearance only (episodes
            without obstacles report +inf and are skipped); NaN if there are
            none, half-width NaN if there is only one.

    Raises ValueError for an empty list or a dict missing a key.
    """
    if len(metrics_list) == 0:
        raise ValueError("aggregate: metrics_list is empty (need >= 1 episode)")
    out: dict[str, float] = {"episodes": float(len(metrics_list))}
    mean_names = {"return": "return_mean", "length": "length_mean"}
    for key in _MEAN_KEYS:
        name = mean_names.get(key, key)
        out[name], out[f"{name}_ci95"] = mean_ci95(_column(metrics_list, key))
    for key in _FRACTION_KEYS:
        mean, half = out[key], out[f"{key}_ci95"]
        out[f"{key}_ci95_low"] = max(0.0, mean - half) if math.isfinite(half) else math.nan
        out[f"{key}_ci95_high"] = min(1.0, mean + half) if math.isfinite(half) else math.nan
    for key in _FLAG_KEYS:
        name = f"{key}_rate"
        column = _column(metrics_list, key)
        out[name], out[f"{name}_ci95"] = rate_ci95(column)
        successes = int(np.count_nonzero(column))
        out[f"{name}_ci95_low"], out[f"{name}_ci95_high"] = wilson_interval(successes, column.size)
    clearance = _column(metrics_list, "min_clearance")
    out["min_clearance_mean"], out["min_clearance_mean_ci95"] = _finite_mean_ci95(clearance)
    return {key: float(value) for key, value in out.items()}


def aggregate_by(
    metrics_list: Sequence[dict[str, float]],
    keys: Sequence[str],
    key_name: str,
) -> dict[str, dict[str, float]]:
    """Group episodes by label and :func:`aggregate` each group.

    ``keys[i]`` is the label (e.g. route) of ``metrics_list[i]``; ``key_name``
    names the label kind in error messages. Groups are returned in sorted
    label order as ``{label: aggregate(group)}``.
    """
    if len(keys) != len(metrics_list):
        raise ValueError(
            f"aggregate_by: {len(keys)} {key_name} labels for {len(metrics_list)} episodes"
        )
    if len(metrics_list) == 0:
        raise ValueError(f"aggregate_by({key_name}): metrics_list is empty")
    groups: dict[str, list[dict[str, float]]] = {}
    for label, metrics in zip(keys, metrics_list, strict=True):
        groups.setdefault(label, []).append(metrics)
    return {label: aggregate(groups[label]) for label in sorted(groups)}
