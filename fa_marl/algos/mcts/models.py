"""What the search plans with: a forecast of the person, a model of the robot driving to a
goal, the obstacles, and the reward on the predicted states.

Frames and units: world frame, m, rad, s, unless a name says otherwise. A *forecast* is the
person's world pose (x, y, theta) at every control step from now (index 0) to the horizon
(index H). The person's walk is forecast once per decision and does not depend on the robot's
plan (the scripted person only reacts to the robot as an obstacle; the forecasts ignore that).

Person forecasts (``PersonForecaster``):

* ``hinn``: the HINN's poses at its horizons (0.5, 1, 2 s), interpolated linearly at every
  control step, continued at the last segment's velocity (heading held) beyond its longest
  horizon. Its input is the person's features with the person's lidar bins rebuilt from the
  ROBOT's lidar points (``scan="robot"``, the default: the person's own scan is privileged)
  or read from the person's scan (``scan="person"``).
* ``track``: the track model (``fa_marl.algos.mcts.track``): an MLP reading the person's
  tracked poses over the last 15 s (the forecaster records them, one per control step, from
  the episode's start) and predicting its poses every 0.5 s up to 5 s, interpolated and
  continued as the HINN's are. It sees the rhythm of a walk (a zig-zag's legs, a turn every
  5 s) that the HINN's 0.5 s of history cannot.
* ``cv``: constant velocity: straight along the person's current heading at its measured
  speed.
* ``oracle``: the simulator's own future: a copy of the live env rolled forward with a copy
  of the live episode's person policy walking (``Forecaster.person``, which the evaluation
  sets through the policy's ``set_person``; the scripted person when unset) and the robot
  holding the heuristic goal (as ``oracle`` does); the live env is never touched.

The robot model (``RobotModel``) is a unicycle pursuing the goal the way the navigation stack
does, within the robot's speed, turn-rate and acceleration limits. Like the stack's planner,
which scores its arcs against where a moving goal will be, it aims at the goal extrapolated
``lead_time`` s ahead at the goal's current velocity: turn rate ``turn_gain x bearing`` to
that point, speed ``min(v_max, goal_speed + sqrt(a d))`` (d: the distance to the goal now)
scaled by ``max(cos(bearing), 0)``, both slewed at the acceleration limits and integrated
along the chord of the arc as the world does. Fit to the stack on episodes of v1 re-drawn
with seed 2000 (``experiments/mcts/calibrate_robot_model.py``): 0.07, 0.12 and 0.24 m mean
position error at 0.5, 1 and 2 s (aiming at the goal itself: 0.11, 0.23, 0.50 m).
It does not steer around obstacles (the navigation stack does):
a goal whose straight approach crosses an obstacle scores the collision, which is the price
of a cheap model. Obstacles are the robot's lidar points (its own sensing), or the true
geometry for the oracle.

The score of a predicted step is the env's reward (``robot_reward_array``: LBGP's terms, the
obstacle term) on the predicted robot and person; a predicted collision (robot-obstacle,
robot-person) or loss of the person ends the episode in the model, and every later step of
the horizon scores -1 (the lowest reward), so ending an episode is never a way out of a bad
stretch. With ``obstacle_contact="penalty"`` a robot-obstacle contact only scores its step
(the obstacle reward) and the model's robot drives on. ``zone_bonus`` adds a weight to every
step the model puts the robot in the person's front zone (0 by default: the env's reward).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fa_marl.algos.predictors import interpolate_track
from fa_marl.config import EnvConfig
from fa_marl.envs.geometry import ObstacleGeometry, from_frame, wrap_angle
from fa_marl.envs.lidar import lidar_points
from fa_marl.envs.reward import in_front_zone, robot_reward_array
from fa_marl.envs.world import PERSON, ROBOT

PERSON_MODELS = ("hinn", "track", "cv", "oracle")
OBSTACLE_CONTACTS = ("end", "penalty")
LEAF_GOALS = ("default", "hold")
ROBOT_MODELS = ("unicycle", "mlp")


class RobotModel:
    """The navigation stack driving robot_0 toward a goal, as a batched unicycle.

    Args:
        config: the env config (robot limits, dt).
        turn_gain: heading gain, rad/s per rad of bearing to the aim point.
        lead_time: how far ahead the moving goal is extrapolated for aiming, s.
    """

    n_sectors = 0  #: reads no obstacle sectors (as ``LearnedRobotModel.n_sectors``)

    def __init__(self, config: EnvConfig, turn_gain: float = 0.8, lead_time: float = 1.5):
        self.config = config
        self.turn_gain = turn_gain
        self.lead_steps = lead_time / config.dt

    def step(
        self,
        state: np.ndarray,
        goal: np.ndarray,
        goal_next: np.ndarray,
        points: np.ndarray | None = None,
        person: np.ndarray | None = None,
    ) -> None:
        """Advance ``state`` (B, 5: x, y, theta, v, w; updated in place) one control step
        toward ``goal`` (B, 2), which moves to ``goal_next`` (B, 2) during the step.
        ``points`` and ``person`` (what a learned model may steer around) are ignored."""
        lim, dt = self.config.robot, self.config.dt
        x, y, th, v, w = state.T
        distance = np.hypot(goal[:, 0] - x, goal[:, 1] - y)
        aim = goal + (goal_next - goal) * self.lead_steps
        dx, dy = aim[:, 0] - x, aim[:, 1] - y
        c, s = np.cos(th), np.sin(th)
        bearing = np.arctan2(c * dy - s * dx, c * dx + s * dy)
        goal_speed = np.hypot(*(goal_next - goal).T) / dt
        speed = np.minimum(lim.max_speed, goal_speed + np.sqrt(lim.max_accel * distance))
        v_target = speed * np.clip(np.cos(bearing), 0.0, 1.0)
        w_target = np.clip(self.turn_gain * bearing, -lim.max_turn_rate, lim.max_turn_rate)
        dv, dw = lim.max_accel * dt, lim.max_turn_accel * dt
        v_new = np.clip(v_target, v - dv, v + dv)
        w_new = np.clip(w_target, w - dw, w + dw)
        advance_unicycle(state, v_new, w_new, dt)


def advance_unicycle(state: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> None:
    """Drive ``state`` (B, 5: x, y, theta, v, w; in place) one step of ``dt`` s at the
    commands (v, w) along the chord of the arc, as the world integrates the unicycle; (v, w)
    become the state's."""
    half = 0.5 * w * dt
    chord = v * np.sinc(half / np.pi) * dt
    theta = state[:, 2].copy()
    state[:, 0] += chord * np.cos(theta + half)
    state[:, 1] += chord * np.sin(theta + half)
    state[:, 2] = theta + 2 * half
    state[:, 3] = v
    state[:, 4] = w


class Rollout:
    """One decision's planning model: scores batches of goal sequences.

    Args:
        config: the env config.
        robot_state: robot_0's (x, y, theta, v, w) now (its own odometry and command).
        forecast: (H + 1, 3) the person's world poses, now to the horizon.
        obstacles: what the robot may collide with, world frame.
        goals: (A + 1, 2) goal offsets in the person's frame, m; row A is the rollout
            policy's default goal (taken where a path's action is -1).
        period: control steps per tree level.
        robot_model: the ``RobotModel``.
        collision_margin: extra clearance kept from obstacles, m.
        obstacle_contact: what a predicted robot-obstacle contact does in the model: ``end``
            (the episode ends there: every later step scores -1) or ``penalty`` (the step
            scores the obstacle reward and the robot drives on, as the navigation stack,
            which steers around what the model drives through, would).
        zone_bonus: added to a step's score where the robot is in the front zone.
        leaf_goal: below a path's last action, down to the tree's depth: ``default`` (the
            default goal) or ``hold`` (the path's last action); the ``tail`` after the
            tree's depth is the default goal either way.
        leads: (A + 1,) int: per goal, how many control steps later the forecast pose is
            that the goal's offset is taken around (the last pose beyond the horizon);
            None: 0 for every goal.
        stack_points: (P, 2) world points the navigation stack steers around, held fixed
            over the horizon (``stack_points``), given to the robot model with
            the forecast person's position at every step; read only by a learned model
            with obstacle sectors, which requires them. None: no points.
    """

    def __init__(
        self,
        config: EnvConfig,
        robot_state: np.ndarray,
        forecast: np.ndarray,
        obstacles: ObstacleGeometry,
        goals: np.ndarray,
        period: int,
        robot_model: RobotModel,
        collision_margin: float = 0.05,
        obstacle_contact: str = "end",
        zone_bonus: float = 0.0,
        leaf_goal: str = "default",
        leads: np.ndarray | None = None,
        stack_points: np.ndarray | None = None,
    ) -> None:
        if obstacle_contact not in OBSTACLE_CONTACTS:
            raise ValueError(
                f"obstacle_contact must be one of {OBSTACLE_CONTACTS}, got {obstacle_contact!r}"
            )
        if leaf_goal not in LEAF_GOALS:
            raise ValueError(f"leaf_goal must be one of {LEAF_GOALS}, got {leaf_goal!r}")
        self.obstacle_ends = obstacle_contact == "end"
        self.hold_leaf = leaf_goal == "hold"
        self.zone_bonus = zone_bonus
        self.config = config
        self.robot_state = np.asarray(robot_state, float)
        self.forecast = np.asarray(forecast, float)
        self.obstacles = obstacles
        self.goals = np.asarray(goals, float)
        self.period = period
        self.robot_model = robot_model
        self.stack_points = stack_points
        self.robot_clearance = config.robot.radius + collision_margin
        self.contact_distance = max(
            config.person_collision_distance, config.robot.radius + config.person.radius
        )
        self.horizon = len(self.forecast) - 1
        # The goal offset turned into the world frame at every step, around the forecast
        # pose its lead later: (H + 1, A + 1, 2).
        lead = np.zeros(len(self.goals), int) if leads is None else np.asarray(leads, int)
        if lead.shape != (len(self.goals),) or (lead < 0).any():
            raise ValueError(f"leads must be {len(self.goals)} step counts >= 0, got {leads}")
        at = np.minimum(np.arange(self.horizon + 1)[:, None] + lead[None], self.horizon)
        pose = self.forecast[at]  # (H + 1, A + 1, 3)
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        gx, gy = self.goals[:, 0], self.goals[:, 1]
        self.goal_world = np.stack(
            (pose[..., 0] + c * gx - s * gy, pose[..., 1] + s * gx + c * gy), axis=-1
        )

    def evaluate(self, paths: np.ndarray) -> np.ndarray:
        """Per-step rewards (B, H) of the goal sequences ``paths`` (B, depth) (action
        indices per tree level; -1 below the path's last action: the default goal, or that
        action with ``leaf_goal="hold"``)."""
        paths = np.asarray(paths)
        if self.hold_leaf:  # a path is a prefix: -1 only after its last action
            last = np.maximum((paths >= 0).sum(axis=1) - 1, 0)
            held = paths[np.arange(len(paths)), last]
            paths = np.where(paths < 0, held[:, None], paths)
        actions = np.where(paths < 0, len(self.goals) - 1, paths)
        per_step = np.repeat(actions, self.period, axis=1)  # (B, depth x period)
        tail = self.horizon - per_step.shape[1]  # the leaf's rollout: the default goal
        per_step = np.pad(per_step, ((0, 0), (0, tail)), constant_values=len(self.goals) - 1)
        rewards, _ = self.simulate(per_step)
        return rewards

    def simulate(self, per_step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewards (B, H) and robot states (B, H, 5) for goal indices per step (B, H)."""
        cfg = self.config
        b = len(per_step)
        state = np.repeat(self.robot_state[None], b, axis=0)
        rewards = np.empty((b, self.horizon))
        states = np.empty((b, self.horizon, 5))
        ended = np.zeros(b, dtype=bool)
        for t in range(self.horizon):
            goal = self.goal_world[t, per_step[:, t]]
            goal_next = self.goal_world[t + 1, per_step[:, t]]
            self.robot_model.step(state, goal, goal_next, self.stack_points, self.forecast[t, :2])
            states[:, t] = state
            person = self.forecast[t + 1]
            dx, dy = state[:, 0] - person[0], state[:, 1] - person[1]
            distance = np.hypot(dx, dy)
            bearing = np.degrees(wrap_angle(np.arctan2(dy, dx) - person[2]))
            hit_person = distance < self.contact_distance
            hit_obstacle = self.obstacles.clearance(state[:, :2]) < self.robot_clearance
            r = robot_reward_array(
                distance,
                bearing,
                hit_person,
                hit_obstacle,
                cfg.best_distance,
                cfg.obstacle_collision_reward,
            )
            if self.zone_bonus:
                zone = in_front_zone(distance, bearing, cfg.best_distance) & ~hit_obstacle
                r = r + self.zone_bonus * zone
            rewards[:, t] = np.where(ended, -1.0, r)
            ended |= hit_person | (distance > cfg.lost_distance)
            if self.obstacle_ends:
                ended |= hit_obstacle
        return rewards, states


# -- person forecasts --------------------------------------------------------------------
class PersonForecaster:
    """The person's world poses (H + 1, 3) over the next ``steps`` control steps.

    Args:
        kind: ``hinn``, ``track``, ``cv`` or ``oracle`` (see the module doc).
        config: the env config.
        hinn: a loaded ``HinnPolicy`` (for ``kind="hinn"``): its predictor and feature spec.
        track_model: a loaded ``TrackPredictor`` (for ``kind="track"``).
        scan: ``robot`` (the person's lidar bins rebuilt from robot_0's lidar points) or
            ``person`` (the person's own scan, privileged), for ``kind="hinn"``.
    """

    def __init__(
        self,
        kind: str,
        config: EnvConfig,
        hinn: Any = None,
        scan: str = "robot",
        track_model: Any = None,
    ):
        if kind not in PERSON_MODELS:
            raise ValueError(f"person_model must be one of {PERSON_MODELS}, got {kind!r}")
        if scan not in ("robot", "person"):
            raise ValueError(f"scan must be 'robot' or 'person', got {scan!r}")
        if kind == "hinn" and hinn is None:
            raise ValueError("the hinn person model needs a loaded HINN")
        if kind == "track" and track_model is None:
            raise ValueError("the track person model needs a loaded track model")
        self.kind, self.config, self.hinn, self.scan = kind, config, hinn, scan
        self.track_model = track_model
        self.person: Any = None  #: the live episode's person policy (``oracle``; None: scripted)
        self.track: list[np.ndarray] = []  #: the person's tracked world poses, oldest first
        self.robot_track: list[np.ndarray] = []  #: the robot's own poses at the same steps
        self._track_len = 1
        if track_model is not None:
            spec = track_model.spec
            self._track_len = spec.stride(config.dt) * spec.n_past + 1

    def reset(self) -> None:
        """Forget the track (a new episode)."""
        self.track, self.robot_track = [], []

    def observe(self, env: Any) -> None:
        """Record the person's tracked pose and the robot's own of this control step (call
        once per step)."""
        poses = env.world.poses()
        self.track.append(np.array(poses[PERSON], dtype=float))
        self.robot_track.append(np.array(poses[ROBOT], dtype=float))
        del self.track[: -self._track_len], self.robot_track[: -self._track_len]

    def __call__(self, env: Any, steps: int) -> np.ndarray:
        poses = env.world.poses()
        person = poses[PERSON]
        if self.kind == "oracle":
            from fa_marl.algos.oracle import simulated_person_future
            from fa_marl.algos.policies import heuristic_action

            heuristic = heuristic_action(self.config, self.config.best_distance)
            return simulated_person_future(env, steps, heuristic, self.person)
        times = self.config.dt * np.arange(steps + 1)
        if self.kind == "cv":
            v = float(env.world.velocity[PERSON][0])
            local = np.zeros((steps + 1, 3))
            local[:, 0] = v * times
        elif self.kind == "track":
            local = self._track_local(env, poses, times)
        else:
            local = self._hinn_local(env, times)
        world = np.empty_like(local)
        world[:, :2] = from_frame(local[:, :2], person)
        world[:, 2] = person[2] + local[:, 2]
        return world

    def _track_local(self, env: Any, poses: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The model's forecast at ``times``, person frame; ``poses``: both agents' now."""
        track, robot = self.track, self.robot_track
        if not track or not np.array_equal(track[-1], poses[PERSON]):  # step not observed yet
            track = track + [np.array(poses[PERSON], dtype=float)]
            robot = robot + [np.array(poses[ROBOT], dtype=float)]
        model = self.track_model
        poses = model.predict(
            np.array(track), env.world.velocity[PERSON], self.config.dt, np.array(robot)
        )
        return interpolate_track(poses, model.horizons, times)

    def _hinn_local(self, env: Any, times: np.ndarray) -> np.ndarray:
        from fa_marl.hinn.features import person_features, poses_from_targets

        features = person_features(env, self.hinn.spec)
        if self.scan == "robot":
            n_bins = self.hinn.spec.n_lidar_bins
            features[-n_bins:] = rebuilt_person_bins(env, n_bins)
        out = np.asarray(self.hinn.predictor.predict(features[None]), dtype=float)[0]
        poses = poses_from_targets(out)  # (H, 3) person frame at the HINN's horizons
        return interpolate_track(poses, np.asarray(self.hinn.horizons, float), times)


def rebuilt_person_bins(env: Any, n_bins: int) -> np.ndarray:
    """The person's reduced lidar (``reduce_lidar``'s bins, / lidar_range, in (0, 1])
    rebuilt from what robot_0 senses: its lidar hit points (less those on the person's body)
    and its own body, seen from the person's tracked pose. A bin's value is its nearest
    point's distance; bins that hold no point read 1 (nothing within range). Obstacles
    hidden from the robot are missing and a surface is only as dense as the robot's rays
    hit it."""
    cfg = env.config
    poses = env.world.poses()
    robot, person = poses[ROBOT], poses[PERSON]
    angles = np.asarray(env.ray_angles, float)
    points = lidar_points(env.lidar_ranges[ROBOT], angles, cfg.lidar_range, cfg.lidar_range)
    world = from_frame(points.circles[:, :2], robot)
    rel = world - person[:2]
    distance = np.hypot(rel[:, 0], rel[:, 1])
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - person[2]
    # The robot's rays that hit the person's own body are not in the person's scan.
    off_body = distance > cfg.person.radius + 0.05
    distance, bearing = distance[off_body], bearing[off_body]
    # The robot's own body: the near side of its disc, toward the person.
    to_robot = robot[:2] - person[:2]
    distance = np.append(distance, np.hypot(*to_robot) - cfg.robot.radius)
    bearing = np.append(bearing, math.atan2(to_robot[1], to_robot[0]) - person[2])
    # Each point falls into the person's nearest ray, each ray into its reduce_lidar bin.
    n_rays = len(angles)
    step = angles[1] - angles[0] if n_rays > 1 else 2 * math.pi
    ray = np.rint((wrap_angle(bearing) - angles[0]) / step).astype(int) % n_rays
    edges = np.linspace(0, n_rays, n_bins + 1).round().astype(int)
    bin_of_ray = np.searchsorted(edges, np.arange(n_rays), side="right") - 1
    bins = np.full(n_bins, cfg.lidar_range)
    seen = (distance > 0) & (distance < cfg.lidar_range)
    np.minimum.at(bins, bin_of_ray[ray[seen]], distance[seen])
    return np.clip(bins / cfg.lidar_range, 1e-6, 1.0)


def stack_points(env: Any) -> np.ndarray:
    """(P, 2) world points of what the stack steers around, as the model sees them at a
    decision: robot_0's lidar hit points, less those on the person's body (the model places
    the person at its forecast pose instead)."""
    world = robot_obstacles(env).circles[:, :2]
    person = env.world.poses()[PERSON]
    return world[np.hypot(*(world - person[:2]).T) > env.config.person.radius + 0.05]


def robot_obstacles(env: Any, ground_truth: bool = False) -> ObstacleGeometry:
    """Obstacles for the model, world frame: robot_0's lidar hit points (its own sensing),
    or (``ground_truth``) the true obstacles and walls (the oracle)."""
    cfg = env.config
    if ground_truth:
        geometry = env.world.obstacle_geometry()  # moving cylinders where they are now
        segments = np.concatenate((geometry.segments, env.world.wall_segments()))
        return ObstacleGeometry(geometry.circles, segments)
    robot = env.world.poses()[ROBOT]
    angles = np.asarray(env.ray_angles, float)
    points = lidar_points(env.lidar_ranges[ROBOT], angles, cfg.lidar_range, cfg.lidar_range)
    circles = points.circles.copy()
    circles[:, :2] = from_frame(circles[:, :2], robot)
    return ObstacleGeometry(circles, np.zeros((0, 4)))
