"""The navigation stack's local planner: a vectorised Dynamic Window Approach (DWA).

It plays the role ROS's TEB planner played in the study: given a goal and the obstacles around
an agent, it picks the next (v, w) command. Everything is in the agent's own frame (origin at
its centre, x along its heading), so the same planner serves the robot's goal-mode action and
the scripted person, from lidar points or ground-truth geometry alike.

Each call samples a fixed grid of target velocities (v, w) over the agent's whole velocity
range, rolls every target out over the horizon the way the world will execute it (the
command ramps toward the target at the acceleration limits, then holds it), discards
rollouts that come closer than ``safety_margin`` to an obstacle before the agent could brake,
and scores the rest on their free part by distance and heading to the goal, clearance and
speed (the Dynamic Window Approach, Fox, Burgard and Thrun 1997, with the window widened to
the whole range and acceleration in the rollout; a fixed sample set keeps the choice
consistent from one step to the next, where a one-step window made it flip-flop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fa_marl.config import AgentLimits, ConfigError
from fa_marl.envs.costmap import CostToGo, sight_line
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.kernels import (
    dwa_choice,
    free_parts,
    plan_rollouts,
    rollout_positions,
    rollout_profiles,
)


@dataclass(frozen=True)
class PlannerConfig:
    """DWA parameters, named for what they mean physically."""

    horizon: float = 2.0  #: how far ahead each arc is rolled out, s
    rollout_dt: float = 0.25  #: spacing of the rollout's check points, s
    n_speeds: int = 7  #: linear-velocity samples across the dynamic window
    n_turns: int = 11  #: angular-velocity samples across the dynamic window
    safety_margin: float = 0.08  #: minimum free space kept between body and obstacle, m
    comfort_clearance: float = 0.5  #: clearance beyond which obstacles no longer cost, m
    goal_tolerance: float = 0.1  #: closer than this to the goal, the agent stops, m
    goal_weight: float = 1.0  #: cost per m of remaining distance at the arc's end
    heading_weight: float = 0.3  #: cost per rad of heading error to the goal at the arc's end
    clearance_weight: float = 0.6  #: cost per m of clearance below comfort_clearance
    speed_weight: float = 0.3  #: cost per (m/s) of deviation from the desired speed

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
        cfg = self.config
        #: the fastest the planner drives, m/s (default: the agent's limit)
        self.cruise_speed = min(cruise_speed or limits.max_speed, limits.max_speed)
        speeds = np.linspace(-limits.max_reverse_speed, self.cruise_speed, cfg.n_speeds)
        # Turn rates are denser near zero (quadratic spacing): gentle corrections exist, so
        # the agent does not weave around a straight line between coarse turn samples.
        unit = np.linspace(-1.0, 1.0, cfg.n_turns)
        turns = limits.max_turn_rate * np.sign(unit) * unit**2
        self._v, self._w = (a.ravel() for a in np.meshgrid(speeds, turns, indexing="ij"))
        #: the distinct turn rates, and each target's (a rollout's headings depend on it alone)
        self._turns, self._turn_of = np.unique(self._w, return_inverse=True)
        n_points = int(round(cfg.horizon / cfg.rollout_dt))
        self._times = np.arange(1, n_points + 1) * cfg.rollout_dt
        #: obstacles farther than this from the agent cannot matter within the horizon, m
        self.reach = limits.max_speed * cfg.horizon + limits.radius + cfg.comfort_clearance
        #: ``free_parts``' braking: the speed change in one control step, the step (s) and
        #: twice the deceleration (m/s^2)
        self._stop = np.array([limits.max_accel * dt, dt, 2 * limits.max_accel])
        #: ``rollout_profiles``' slew limits: the speed and turn-rate change the limits allow
        #: by the middle of each check interval (m/s, rad/s), (K,)
        mid = self._times - cfg.rollout_dt / 2
        self._v_step, self._w_step = limits.max_accel * mid, limits.max_turn_accel * mid
        #: ``dwa_choice``'s goal, heading, clearance and speed weights
        self._weights = np.array(
            [cfg.goal_weight, cfg.heading_weight, cfg.clearance_weight, cfg.speed_weight]
        )

    def rollouts(self, velocity: tuple[float, float]):
        """Positions (N, K, 2), headings (N, K) and arc lengths (N, K) of every target's
        rollout from the current (v, w), in the agent's frame, at ``self._times``."""
        points, heading, length = rollouts(self, np.array([velocity], float))
        return points[0], heading[0], length[0]

    def plan(
        self,
        goal: np.ndarray,
        obstacles: ObstacleGeometry,
        velocity: tuple[float, float],
        goal_velocity: np.ndarray | None = None,
    ) -> tuple[float, float]:
        """The next (v, w) command (m/s, rad/s) toward ``goal`` (2,), all in the agent's frame.

        ``velocity`` is the agent's current (v, w); ``obstacles`` are in the agent's frame.
        ``goal_velocity`` (2,), m/s in the agent's frame, makes the goal a moving target that
        rollouts are scored against where it will be (a goal held in a walking person's
        frame moves with the person); default: a static goal.
        """
        cfg, lim = self.config, self.limits
        distance = float(np.hypot(goal[0], goal[1]))
        goal_speed = 0.0 if goal_velocity is None else float(np.hypot(*goal_velocity))
        if distance < cfg.goal_tolerance and goal_speed < 0.05:
            return 0.0, 0.0  # at the goal: stop (the world brakes at the limits)
        v, w = self._v, self._w
        drift = np.zeros(2) if goal_velocity is None else np.asarray(goal_velocity, float)
        if obstacles.is_point_cloud():  # lidar points: the compiled loops plan_many uses
            parts = self._parts_on_points(goal, distance, drift, obstacles.circles, velocity)
        else:
            parts = self._parts_on_geometry(goal, drift, obstacles, velocity)
        here, blocked, admissible, end, heading_end, goal_heading, goal_cost, tightest, widest = (
            parts
        )
        if not np.count_nonzero(admissible):  # (cheaper than .any() on 77 values)
            # Boxed in: take the target whose rollout stays most open.
            best = int(widest.argmax())
            return float(v[best]), float(w[best])
        # The map only blocks what the body cannot pass (2 cm to spare): the cells an agent
        # close to an obstacle stands in still lead somewhere, and a person walking up to a
        # robot that stays just ahead of it keeps its straight line.
        inflation = lim.radius + 0.02
        if blocked:  # the body cannot pass along the line of sight
            # Around an obstacle: score by path length, not straight-line distance, and head
            # where that path leads.
            cost_to_go = CostToGo(goal, obstacles, inflation, half_width=self.reach + 1.0)
            path_cost = cost_to_go(end)
            if np.count_nonzero(np.isfinite(path_cost[admissible])):
                goal_cost = path_cost
                goal_heading = cost_to_go.descent_heading(end)
        best = int(
            self.choose(
                goal_cost[None],
                goal_heading[None],
                heading_end[None],
                drift[None],
                np.array([goal_speed]),
                tightest[None],
                widest[None],
                admissible[None],
                np.array([distance]),
            )[0][0]
        )
        if abs(v[best]) < 1e-6 and abs(velocity[0]) < 0.05 and distance > 3 * cfg.goal_tolerance:
            return self._turn_out(goal, obstacles, here, float(np.sign(velocity[1])))
        return float(v[best]), float(w[best])

    def _parts_on_points(self, goal, distance, drift, cloud, velocity):
        """``rollout_parts`` for this agent on lidar points (circles (P, 3) of radius 0):
        free space here (m), blocked line of sight, then its per-rollout arrays (N, ...)."""
        here, blocked, *parts = self.rollout_parts(
            np.array([velocity], float),
            goal[None],
            np.array([distance]),
            drift[None],
            np.ascontiguousarray(cloud[None, :, 0]),
            np.ascontiguousarray(cloud[None, :, 1]),
            np.array([len(cloud)]),
        )
        return (float(here[0]), bool(blocked[0])) + tuple(part[0] for part in parts)

    def rollout_parts(self, velocity, goal, distance, drift, px, py, counts):
        """``plan_rollouts`` for B agents with this planner's targets and limits: current
        (v, w) (B, 2); goal (B, 2), its distance (B,) and drift (B, 2), each agent's frame;
        lidar points (px, py) (B, P), the first counts (B,) of each row real."""
        lim, cfg = self.limits, self.config
        return plan_rollouts(
            np.ascontiguousarray(velocity[:, 0]),
            np.ascontiguousarray(velocity[:, 1]),
            self._v,
            self._turns,
            self._turn_of,
            self._v_step,
            self._w_step,
            cfg.rollout_dt,
            self._times,
            goal,
            distance,
            drift,
            px,
            py,
            counts,
            lim.radius,
            self.reach,
            cfg.safety_margin,
            self._stop,
        )

    def choose(
        self,
        goal_cost,
        goal_heading,
        heading_end,
        drift,
        goal_speed,
        tightest,
        widest,
        admissible,
        distance,
    ):
        """``dwa_choice`` for B agents with this planner's weights, on ``plan_rollouts``'
        arrays (B, N) (``widest``: its tightest clearance over all check points): the target
        indices (B,) and whether each was boxed in (B,). The desired speed is the cruise
        speed, or less where braking at half the acceleration limit must stop at the goal
        (``distance`` (B,), m) with the goal's speed (``goal_speed`` (B,), m/s) to spare."""
        desired_speed = np.minimum(
            self.cruise_speed, goal_speed + np.sqrt(2 * self.limits.max_accel * 0.5 * distance)
        )
        return dwa_choice(
            goal_cost,
            goal_heading,
            heading_end,
            drift,
            goal_speed,
            tightest,
            widest,
            admissible,
            self._v,
            desired_speed,
            self._weights,
            self.config.comfort_clearance,
        )

    def _parts_on_geometry(self, goal, drift, obstacles, velocity):
        """``_parts_on_points`` on obstacle primitives (``ObstacleGeometry.clearance``)."""
        lim, cfg = self.limits, self.config
        points, heading, length = self.rollouts(velocity)
        sight = sight_line(goal, self.reach)
        queries = np.concatenate((np.zeros((1, 2)), sight, points.reshape(-1, 2)))
        free = obstacles.clearance(queries) - lim.radius
        here, sight_free = float(free[0]), free[1 : 1 + len(sight)]
        clearance = free[1 + len(sight) :].reshape(points.shape[:2])  # (N, K)
        # Inside the margin already (pushed, or an obstacle came close), moves that do not
        # close in further stay allowed, so the agent can always turn or back out. Each
        # rollout is scored on its free part only: one through an obstacle ends at it.
        moving_goal = goal + np.outer(self._times, drift)  # where the goal is, (K, 2)
        threshold = np.array([min(cfg.safety_margin, here - 1e-3)])
        # Admissible: the rollout stays clear until the agent, braking one control step from
        # now, would have stopped. Rollouts that pass the goal within the horizon are scored
        # by their closest approach.
        admissible, end, heading_end, to_goal, goal_cost, tightest, tightest_all = (
            part[0]
            for part in free_parts(
                points[None],
                heading[None],
                length[None],
                clearance[None],
                threshold,
                moving_goal[None],
                self._v,
                np.array([velocity[0]], float),
                self._stop,
            )
        )
        goal_heading = np.arctan2(to_goal[:, 1], to_goal[:, 0])
        blocked = bool((sight_free <= 0.02).any())
        return (
            here,
            blocked,
            admissible,
            end,
            heading_end,
            goal_heading,
            goal_cost,
            tightest,
            tightest_all,
        )

    def _turn_out(self, goal: np.ndarray, obstacles: ObstacleGeometry, here: float, turning: float):
        """Recovery when standing still is the best move: turn on the spot toward the
        direction, closest to the goal's, in which a step forward does not close in on
        anything (ROS move_base's rotate recovery, aimed)."""
        directions = np.linspace(-np.pi, np.pi, 24, endpoint=False)
        step = 0.1 * np.stack((np.cos(directions), np.sin(directions)), axis=1)
        opens = obstacles.clearance(step) - self.limits.radius >= here - 1e-3
        if not opens.any():
            return 0.0, 0.0
        goal_bearing = np.arctan2(goal[1], goal[0])
        # Hysteresis: keep turning the way the agent already turns, or DWA's rotations and
        # this recovery can cancel each other out step after step.
        same_way = (np.sign(directions) == turning) & (turning != 0)
        alignment = np.cos(directions - goal_bearing) + 0.5 * same_way
        alignment = np.where(opens, alignment, -np.inf)
        target = directions[int(alignment.argmax())]
        if abs(target) < np.pi / 24:  # already facing it: creep forward
            return min(0.1, self.limits.max_speed), 0.0
        turn = np.clip(3.0 * target, -self.limits.max_turn_rate, self.limits.max_turn_rate)
        return 0.0, float(turn)


def rollouts(planner: DWAPlanner, velocity: np.ndarray):
    """``DWAPlanner.rollouts`` for B current velocities (B, 2) (m/s, rad/s): positions
    (B, N, K, 2), headings (B, N, K) and arc lengths (B, N, K), each agent's frame."""
    h = planner.config.rollout_dt
    v, heading, heading_mid, length = rollout_profiles(
        np.ascontiguousarray(velocity[:, 0]),
        np.ascontiguousarray(velocity[:, 1]),
        planner._v,
        planner._turns,
        planner._turn_of,
        planner._v_step,
        planner._w_step,
        h,
    )
    points = rollout_positions(v, planner._turn_of, np.cos(heading_mid), np.sin(heading_mid), h)
    return points, heading, length
