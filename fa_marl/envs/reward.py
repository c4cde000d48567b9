"""The robot's reward: LBGP's follow-ahead reward, plus an explicit obstacle term.

LBGP (Nikdel, Vaughan, Chen, ICRA 2021; payamn/follow_ahead_rl) left obstacle collisions
unpenalised ("TODO check for obstacle"). Here a step on which the robot touches an obstacle
or wall earns ``obstacle_reward`` (default -1, the lowest per-step reward) instead of the
follow-ahead terms.
"""

from __future__ import annotations

import numpy as np

FRONT_ZONE_DIST_TOL = 0.5
"""Front zone half-width in distance, m: ``|d - best_distance| < FRONT_ZONE_DIST_TOL``."""

FRONT_ZONE_BEARING_DEG = 25.0
"""Front zone half-angle, degrees: ``|bearing| < FRONT_ZONE_BEARING_DEG`` (0 = straight ahead
of the person). Both are LBGP's, the same band and cone its reward pays a bonus in."""


def in_front_zone(distance, bearing_deg, best_distance: float = 1.5):
    """True where the robot is in the person's front zone: within ``FRONT_ZONE_DIST_TOL`` m of
    ``best_distance`` and within ``FRONT_ZONE_BEARING_DEG`` of the person's heading.

    Works on floats (returns a bool) and on numpy arrays (elementwise).
    """
    return (abs(distance - best_distance) < FRONT_ZONE_DIST_TOL) & (
        abs(bearing_deg) < FRONT_ZONE_BEARING_DEG
    )


def lbgp_reward(
    distance: float,
    bearing_deg: float,
    person_collision: bool,
    best: float = 1.5,
) -> float:
    """LBGP's per-step reward, exactly as in its code, clipped to [-1, 1].

    distance: robot-person centre distance, m. bearing_deg: the robot's bearing in the
    person's frame, degrees, 0 = straight ahead of the person. person_collision: robot and
    person collided this step (LBGP: d < 0.3 m).
    """
    r = 0.0
    if person_collision:
        r -= 1.0
    error = abs(distance - best)
    if distance < 0.5:
        r = -1.3
    elif error < 0.5:
        r += 0.5 * (0.5 - error)
    elif distance >= best + 0.5:
        r -= 0.25 * (distance - (best + 0.5))
    elif distance < best - 0.5:
        r -= (best - 0.5 - distance) / (best - 0.5)
    bearing = abs(bearing_deg)
    if bearing < 25.0:
        r += 0.5 * (25.0 - bearing) / 25.0
    else:
        r -= 0.25 * bearing / 180.0
    if error < 0.5 and bearing < 25.0:
        r += 0.25
    return min(max(r, -1.0), 1.0)


def robot_reward(
    distance: float,
    bearing_deg: float,
    person_collision: bool,
    obstacle_collision: bool,
    best: float = 1.5,
    obstacle_reward: float = -1.0,
) -> float:
    """LBGP's reward, replaced by ``obstacle_reward`` on a robot-obstacle contact."""
    if obstacle_collision:
        return obstacle_reward
    return lbgp_reward(distance, bearing_deg, person_collision, best)


def robot_reward_array(
    distance,
    bearing_deg,
    person_collision,
    obstacle_collision,
    best: float = 1.5,
    obstacle_reward: float = -1.0,
):
    """``robot_reward`` elementwise on numpy arrays of any (broadcastable) shape.

    For planners that score many predicted states at once; ``tests/test_reward.py`` checks it
    against the scalar ``robot_reward`` it mirrors, branch by branch.
    """
    distance = np.asarray(distance, dtype=float)
    error = np.abs(distance - best)
    r = np.where(person_collision, -1.0, 0.0)
    r = r + np.select(
        [error < 0.5, distance >= best + 0.5, distance < best - 0.5],
        [
            0.5 * (0.5 - error),
            -0.25 * (distance - (best + 0.5)),
            -(best - 0.5 - distance) / (best - 0.5),
        ],
        0.0,
    )
    r = np.where(distance < 0.5, -1.3, r)
    bearing = np.abs(bearing_deg)
    r = r + np.where(bearing < 25.0, 0.5 * (25.0 - bearing) / 25.0, -0.25 * bearing / 180.0)
    r = r + np.where((error < 0.5) & (bearing < 25.0), 0.25, 0.0)
    r = np.clip(r, -1.0, 1.0)
    return np.where(obstacle_collision, obstacle_reward, r)
