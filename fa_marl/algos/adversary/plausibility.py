"""Is a person policy still a plausible pedestrian? Motion statistics of walked episodes.

Computed from the person's world poses alone (what any person policy leaves behind), so a
scripted and a learned person are measured the same way. Per episode: completion (the
route's end reached), mean speed, path length over route length, and the per-step speed,
turn rate and their changes; over a set of episodes: the completion rate, the means, the
50th/95th percentiles of |turn rate|, |speed change| and |turn-rate change| over all steps,
and the person-obstacle collision rate. A person that stands still (speed 0, completion 0)
or spins (|turn rate| at its limit, path far longer than the route) shows at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WalkedEpisode:
    """One episode of a person: poses (T + 1, 3) world x, y (m), heading (rad, unwrapped),
    every ``dt`` s; the route's length (m); whether it reached the route's end; whether it
    touched an obstacle."""

    poses: np.ndarray
    dt: float
    route_length: float
    completed: bool
    obstacle_collision: bool = False


def motion(poses: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Per step (T,): speed (m/s, along the path), turn rate (rad/s); per step after the
    first (T - 1,): speed change and turn-rate change (per step, m/s and rad/s)."""
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 2:
        raise ValueError(f"poses must have shape (T + 1, 3) with T >= 1, got {poses.shape}")
    if not np.isfinite(poses).all():
        raise ValueError("poses must be finite")
    step = np.diff(poses, axis=0)
    speed = np.hypot(step[:, 0], step[:, 1]) / dt
    turn = step[:, 2] / dt
    return {
        "speed": speed,
        "turn_rate": turn,
        "speed_change": np.diff(speed),
        "turn_change": np.diff(turn),
        "path_length": float(np.hypot(step[:, 0], step[:, 1]).sum()),
    }


def plausibility_report(episodes: Sequence[WalkedEpisode]) -> dict[str, float]:
    """The report over ``episodes`` (see the module docstring); every value a float."""
    if not episodes:
        raise ValueError("plausibility_report needs at least one episode")
    short = [i for i, e in enumerate(episodes) if not e.route_length > 0]
    if short:
        raise ValueError(f"episodes {short} have no route length (must be > 0 m)")
    moves = [motion(e.poses, e.dt) for e in episodes]
    turn = np.abs(np.concatenate([m["turn_rate"] for m in moves]))
    speed_change = np.abs(np.concatenate([m["speed_change"] for m in moves]))
    turn_change = np.abs(np.concatenate([m["turn_change"] for m in moves]))

    def percentile(values: np.ndarray, q: float) -> float:
        return float(np.percentile(values, q)) if len(values) else 0.0

    return {
        "episodes": float(len(episodes)),
        "completion_rate": float(np.mean([e.completed for e in episodes])),
        "mean_speed": float(np.mean([m["speed"].mean() for m in moves])),
        "path_over_route": float(
            np.mean([m["path_length"] / e.route_length for m, e in zip(moves, episodes)])
        ),
        "turn_rate_p50": percentile(turn, 50),
        "turn_rate_p95": percentile(turn, 95),
        "speed_change_p95": percentile(speed_change, 95),
        "turn_change_p95": percentile(turn_change, 95),
        "obstacle_collision_rate": float(np.mean([e.obstacle_collision for e in episodes])),
    }


def walked_episodes(results, dt: float) -> list[WalkedEpisode]:
    """The person's side of evaluated episodes (``EpisodeResult``s)."""
    return [
        WalkedEpisode(
            poses=r.person_poses,
            dt=dt,
            route_length=r.route_length,
            completed=r.end_reason == "route_end",
            obstacle_collision=r.person_obstacle_collision,
        )
        for r in results
    ]
