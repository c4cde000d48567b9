"""``DWAPlanner.plan`` for many agents at once, on obstacles seen by their lidars.

``plan_many`` is ``DWAPlanner.plan`` with a leading batch axis, line for line: the rollouts,
their clearance, admissibility and goal costs (``plan_rollouts``) and the scoring
(``dwa_choice``) are the compiled loops both planners share (``fa_marl.envs.kernels``), for
all B agents in one call each; the cost-to-go fallback (the line of sight is blocked) is one
stacked map for the agents that need it (``CostToGoBatch``), and the rare turn-out recovery
runs per agent through the single planner's own code. Each agent's lidar points (returns
within the planner's reach) come first in its row, padded after them (``lidar_point_batch``);
the kernels read each row's first ``real.sum()`` points, so each row's command is the one
``plan`` gives for that agent (``tests/test_batched_env.py``).
"""

from __future__ import annotations

import numpy as np

from fa_marl.envs.costmap import CostToGoBatch
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.planner import DWAPlanner


def lidar_point_batch(ranges: np.ndarray, angles: np.ndarray, max_range: float, reach: float):
    """Lidar returns (B, R) as obstacle points (B, P, 2) in each sensor's frame, within
    ``reach`` m, padded with +inf; and the mask (B, P) of real points (``lidar_points``)."""
    keep = (ranges < max_range - 1e-9) & (ranges < reach)
    count = keep.sum(1)
    width = int(count.max(initial=0))
    order = np.argsort(~keep, axis=1, kind="stable")[:, :width]  # kept rays first, in order
    r = np.take_along_axis(ranges, order, 1)
    a = angles[order]
    real = np.arange(width) < count[:, None]
    points = np.full(r.shape + (2,), np.inf)
    points[real, 0] = r[real] * np.cos(a[real])
    points[real, 1] = r[real] * np.sin(a[real])
    return points, real


def plan_many(
    planner: DWAPlanner,
    goal: np.ndarray,
    points: np.ndarray,
    real: np.ndarray,
    velocity: np.ndarray,
    goal_velocity: np.ndarray,
) -> np.ndarray:
    """Commands (B, 2) (m/s, rad/s) of ``planner.plan`` for B agents, all in each agent's frame.

    goal (B, 2); points (B, P, 2) obstacle points and real (B, P) their mask
    (``lidar_point_batch``); velocity (B, 2) current (v, w); goal_velocity (B, 2), m/s
    (zeros: a static goal, as ``plan``'s None).
    """
    cfg, lim = planner.config, planner.limits
    n_rows = len(goal)
    out = np.zeros((n_rows, 2))
    distance = np.hypot(goal[:, 0], goal[:, 1])
    goal_speed = np.hypot(goal_velocity[:, 0], goal_velocity[:, 1])
    rows = np.flatnonzero(~((distance < cfg.goal_tolerance) & (goal_speed < 0.05)))
    if not len(rows):
        return out
    goal, points, real = goal[rows], points[rows], real[rows]
    velocity, drift = velocity[rows], goal_velocity[rows]
    distance, goal_speed = distance[rows], goal_speed[rows]
    v, w = planner._v, planner._w
    here, blocked, admissible, end, heading_end, goal_heading, goal_cost, tightest, widest = (
        planner.rollout_parts(
            velocity,
            goal,
            distance,
            drift,
            np.ascontiguousarray(points[..., 0]),
            np.ascontiguousarray(points[..., 1]),
            real.sum(1),
        )
    )
    boxed_in = ~admissible.any(1)
    inflation = lim.radius + 0.02
    around = np.flatnonzero(blocked & ~boxed_in)
    if len(around):  # the body cannot pass along the line of sight: go by path length
        cost_to_go = CostToGoBatch(
            goal[around], points[around], real[around], inflation, half_width=planner.reach + 1.0
        )
        path_cost = cost_to_go(end[around])
        usable = (np.isfinite(path_cost) & admissible[around]).any(1)
        goal_cost[around[usable]] = path_cost[usable]
        goal_heading[around[usable]] = cost_to_go.descent_heading(end[around])[usable]
    best, boxed_in = planner.choose(
        goal_cost,
        goal_heading,
        heading_end,
        drift,
        goal_speed,
        tightest,
        widest,
        admissible,
        distance,
    )
    command = np.stack((v[best], w[best]), axis=1)
    stuck = (
        ~boxed_in
        & (np.abs(v[best]) < 1e-6)
        & (np.abs(velocity[:, 0]) < 0.05)
        & (distance > 3 * cfg.goal_tolerance)
    )
    for i in np.flatnonzero(stuck):
        turning = float(np.sign(velocity[i, 1]))
        command[i] = planner._turn_out(goal[i], _geometry(points[i], real[i]), here[i], turning)
    out[rows] = command
    return out


def _geometry(points: np.ndarray, real: np.ndarray) -> ObstacleGeometry:
    """One agent's real points as the single planner's ``ObstacleGeometry``."""
    circles = np.zeros((int(real.sum()), 3))
    circles[:, :2] = points[real]
    return ObstacleGeometry(circles, np.zeros((0, 4)))
