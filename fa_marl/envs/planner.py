"""The navigation stack's local planner: a vectorised Dynamic Window Approach (DWA).

It plays the role ROS's TEB planner played in the study: given a goal and the obstacles around
an agent, it picks the next (v, w) command. Everything is in the agent's own frame (origin at
its centre, x along its heading), so the same planner serves the robot's goal-mode action and
the scripted person, from lidar points or ground-truth geometry alike.

Each call samples a grid of (v, w) inside the dynamic window (what the acceleration limits
reach within one control step), rolls every pair out as a constant-velocity arc over the
horizon in closed form, discards arcs that come closer than ``safety_margin`` to an obstacle
before they could brake, and scores the rest by distance to the goal, heading to the goal,
clearance and speed (Fox, Burgard, Thrun 1997).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fa_marl.config import AgentLimits, ConfigError
from fa_marl.envs.geometry import ObstacleGeometry


@dataclass(frozen=True)
class PlannerConfig:
    """DWA parameters, named for what they mean physically."""

    horizon: float = 2.0  #: how far ahead each arc is rolled out, s
    rollout_dt: float = 0.2  #: spacing of the rollout's check points, s
    n_speeds: int = 7  #: linear-velocity samples across the dynamic window
    n_turns: int = 11  #: angular-velocity samples across the dynamic window
    safety_margin: float = 0.08  #: minimum free space kept between body and obstacle, m
    comfort_clearance: float = 0.5  #: clearance beyond which obstacles no longer cost, m
    goal_tolerance: float = 0.1  #: closer than this to the goal, the agent stops, m
    goal_weight: float = 1.0  #: cost per m of remaining distance at the arc's end
    heading_weight: float = 0.3  #: cost per rad of heading error to the goal at the arc's end
    clearance_weight: float = 0.6  #: cost per m of clearance below comfort_clearance
    speed_weight: float = 0.3  #: cost per (m/s) of deviation from the desired speed
    window_steps: float = 1.0  #: the dynamic window spans this many control steps

    def validate(self) -> None:
        if not (self.horizon > 0 and 0 < self.rollout_dt <= self.horizon):
            raise ConfigError("planner needs horizon > 0 and 0 < rollout_dt <= horizon")
        if self.n_speeds < 2 or self.n_turns < 2:
            raise ConfigError("planner needs n_speeds >= 2 and n_turns >= 2")
        if self.safety_margin < 0 or self.goal_tolerance <= 0:
            raise ConfigError("planner needs safety_margin >= 0 and goal_tolerance > 0")


class DWAPlanner:
    """Plans (v, w) for one agent with the given limits and control step ``dt`` (s)."""

    def __init__(
        self,
        limits: AgentLimits,
        dt: float,
        config: PlannerConfig | None = None,
        cruise_speed: float | None = None,
    ):
        self.config = config or PlannerConfig()
        self.config.validate()
        self.limits = limits
        self.dt = dt
        #: the speed the agent settles at far from the goal, m/s (default: its limit)
        self.cruise_speed = min(cruise_speed or limits.max_speed, limits.max_speed)
        cfg = self.config
        self._times = np.arange(1, int(round(cfg.horizon / cfg.rollout_dt)) + 1) * cfg.rollout_dt
        self._unit = np.linspace(-1.0, 1.0, cfg.n_speeds), np.linspace(-1.0, 1.0, cfg.n_turns)
        #: obstacles farther than this from the agent cannot matter within the horizon, m
        self.reach = limits.max_speed * cfg.horizon + limits.radius + cfg.comfort_clearance

    def plan(
        self,
        goal: np.ndarray,
        obstacles: ObstacleGeometry,
        velocity: tuple[float, float],
    ) -> tuple[float, float]:
        """The next (v, w) command (m/s, rad/s) toward ``goal`` (2,), all in the agent's frame.

        ``velocity`` is the agent's current (v, w); ``obstacles`` are in the agent's frame.
        """
        cfg, lim = self.config, self.limits
        distance = float(np.hypot(goal[0], goal[1]))
        v_now, w_now = velocity
        span = cfg.window_steps * self.dt
        v_low = max(-lim.max_reverse_speed, v_now - lim.max_accel * span)
        v_high = min(lim.max_speed, v_now + lim.max_accel * span)
        w_low = max(-lim.max_turn_rate, w_now - lim.max_turn_accel * span)
        w_high = min(lim.max_turn_rate, w_now + lim.max_turn_accel * span)
        vs = v_low + (v_high - v_low) * (self._unit[0] + 1) / 2
        ws = w_low + (w_high - w_low) * (self._unit[1] + 1) / 2
        v, w = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        if distance < cfg.goal_tolerance:
            # At the goal: brake as hard as the window allows, keep clear.
            return float(np.clip(0.0, v_low, v_high)), float(np.clip(0.0, w_low, w_high))
        points, heading = _arcs(v, w, self._times)  # (N, K, 2), (N, K)
        clearance = obstacles.clearance(points) - lim.radius  # (N, K)
        blocked = clearance < cfg.safety_margin
        # An arc is admissible if it stays clear until the agent could have braked to rest.
        first_block = np.where(blocked.any(1), self._times[blocked.argmax(1)], np.inf)
        brake_time = np.abs(v) / lim.max_accel + self.dt
        admissible = first_block > brake_time
        if not admissible.any():
            # Boxed in: rotate or back away toward the most open arc.
            return float(v[clearance.min(1).argmax()]), float(w[clearance.min(1).argmax()])
        end = points[:, -1]
        to_goal = goal - end
        goal_cost = np.hypot(to_goal[:, 0], to_goal[:, 1])
        # Arcs that pass the goal within the horizon are scored by their closest approach.
        approach = np.hypot(points[..., 0] - goal[0], points[..., 1] - goal[1]).min(1)
        goal_cost = np.minimum(goal_cost, approach + 0.05)
        heading_error = np.abs(
            np.angle(np.exp(1j * (np.arctan2(to_goal[:, 1], to_goal[:, 0]) - heading[:, -1])))
        )
        heading_error = np.where(goal_cost < 0.3, 0.0, heading_error)
        tight = np.clip(cfg.comfort_clearance - clearance.min(1), 0.0, None)
        desired_speed = min(self.cruise_speed, np.sqrt(2 * lim.max_accel * 0.5 * distance))
        cost = (
            cfg.goal_weight * goal_cost
            + cfg.heading_weight * heading_error
            + cfg.clearance_weight * tight
            + cfg.speed_weight * np.abs(desired_speed - v)
        )
        cost = np.where(admissible, cost, np.inf)
        best = int(cost.argmin())
        return float(v[best]), float(w[best])


def _arcs(v: np.ndarray, w: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, K, 2) and headings (N, K) of unicycle arcs from the origin, heading 0.

    Closed form without division by w: x = v t sinc(w t), y = v t sin(w t / 2) sinc(w t / 2).
    """
    wt = w[:, None] * times
    vt = v[:, None] * times
    x = vt * np.sinc(wt / np.pi)
    y = vt * np.sin(wt / 2) * np.sinc(wt / (2 * np.pi))
    return np.stack((x, y), axis=-1), wt
