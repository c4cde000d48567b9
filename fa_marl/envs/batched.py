"""``BatchedFollowAheadEnv``: N follow-ahead episodes stepped together in one process.

Each env keeps its own pymunk ``World`` (the physics stays pymunk, one space per env); the
rest of a step runs for all N envs at once: the command limits, the lidar and the robots'
clearance (``BatchedLidar``), the goal-mode robot's navigation stack (``plan_many``),
infos, rewards and episode ends in array operations; observations, route progress and
guidance points through the single env's compiled kernels, env by env in one call
(``fa_marl.envs.step_kernels``). Env ``i`` reset with seed ``s`` and driven
with the same actions reproduces ``FollowAheadEnv`` reset with ``seed=s`` (later resets
continue each env's scenario stream, as the single env's unseeded resets do) over whole
episodes: observations bit for bit, rewards, episode ends, infos and poses to 1e-9
(``tests/test_batched_env.py``).

Arrays: agents are index 0 (robot_0) and 1 (human_0) on the agent axis, as in
``fa_marl.envs.world``; poses (N, 2, 3) world frame (m, rad); velocities (N, 2, 2) (m/s,
rad/s). Observations are float32 (N, size) in the single env's layouts.

A finished env stays finished (``done``) until it is reset: ``reset(mask=done)`` restarts
only those (the faces in ``fa_marl.envs.batched_faces`` reset them automatically).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from pymunk._chipmunk import lib as _chipmunk

from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs.batched_lidar import BatchedLidar
from fa_marl.envs.batched_planner import lidar_point_batch, plan_many
from fa_marl.envs.follow_ahead import HUMAN_AGENT, INFO_KEYS, ROBOT_AGENT, ActionError
from fa_marl.envs.lidar import ray_angles
from fa_marl.envs.observation import human_layout, robot_layout
from fa_marl.envs.planner import DWAPlanner
from fa_marl.envs.reward import in_front_zone, robot_reward_array
from fa_marl.envs.scenario import ROUTE_STEP, Scenario, generate_scenario
from fa_marl.envs.step_kernels import guidance_envs, nearest_route_indices, observe_envs
from fa_marl.envs.world import CONTACT_KINDS, PERSON, ROBOT, World


class BatchedFollowAheadEnv:
    """N parallel follow-ahead envs with the single env's dynamics, arrays in and out.

    Args:
        config: shared by all envs (default ``EnvConfig()``); the planner must read lidar
            obstacles (``planner_obstacles="lidar"``, the default).
        num_envs: N >= 1.
    """

    def __init__(self, config: EnvConfig | None = None, num_envs: int = 1) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        config = config or EnvConfig()
        config.validate()
        if config.planner_obstacles != "lidar":
            raise ConfigError(
                "the batched env plans on lidar obstacles only; got "
                f"planner_obstacles={config.planner_obstacles!r} (use FollowAheadEnv)"
            )
        if config.lidar_backend != "analytic":
            raise ConfigError(
                f"the batched env casts the analytic lidar; got lidar_backend="
                f"{config.lidar_backend!r} (use FollowAheadEnv for the pymunk reference)"
            )
        self.config = config
        self.num_envs = n = int(num_envs)
        self.robot_layout = robot_layout(config)
        self.human_layout = human_layout(config)
        self.ray_angles = ray_angles(config.lidar_rays, config.lidar_fov)
        self._lidar = BatchedLidar(self.ray_angles, config.lidar_range, n)
        self.planners = (
            DWAPlanner(config.robot, config.dt),
            DWAPlanner(config.person, config.dt, cruise_speed=config.scenario.person_speed),
        )
        limits = (config.robot, config.person)
        self._max_speed = np.array([lim.max_speed for lim in limits])
        self._max_reverse = np.array([lim.max_reverse_speed for lim in limits])
        self._max_turn = np.array([lim.max_turn_rate for lim in limits])
        self._dv = np.array([lim.max_accel * config.dt for lim in limits])
        self._dw = np.array([lim.max_turn_accel * config.dt for lim in limits])
        self._radii = np.array([lim.radius for lim in limits])
        self._velocity_scale = np.stack((self._max_speed, self._max_turn), axis=1)
        stride = config.guidance_spacing / ROUTE_STEP
        self._guidance_offsets = np.round(
            stride * np.arange(1, config.guidance_waypoints + 1)
        ).astype(int)
        k = config.history_len
        self.worlds: list[World | None] = [None] * n
        self._handles: list[tuple | None] = [None] * n  #: Chipmunk pointers of each world
        self.scenarios: list[Scenario | None] = [None] * n
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self.steps = np.zeros(n, int)
        self.done = np.ones(n, bool)  #: envs whose episode has ended (or never started)
        self.poses = np.zeros((n, 2, 3))
        self.velocity = np.zeros((n, 2, 2))  #: measured over the last control step
        self.command = np.zeros((n, 2, 2))  #: the (v, w) each agent is being driven at
        self.prev_action = np.zeros((n, 2), np.float32)
        self.robot_goal_world = np.full((n, 2), np.nan)  #: NaN until a goal action
        self.history = np.zeros((n, 2, k, 3))
        self.history_times = np.zeros((n, k))
        self.lidar_ranges = np.zeros((n, 2, config.lidar_rays))
        self.progress = np.zeros(n, int)  #: index into each route
        self._route = np.full((n, 1, 2), np.inf)  #: routes, inf-padded
        self._route_last = np.zeros(n, int)
        self._route_length = np.ones(n)
        self._moving = np.full((n, 0, 3), np.nan)  #: moving cylinders now: x, y, radius
        #: the contacts of each env's last step, set by its world's contact handlers
        self._contacts = np.zeros((n, len(CONTACT_KINDS)), bool)
        self._moving_worlds: dict[int, World] = {}  #: the worlds with moving obstacles
        self.last_info: dict[str, np.ndarray] = {}

    # -- reset --------------------------------------------------------------------------
    def reset(
        self,
        seed: int | Sequence[int | None] | None = None,
        mask: np.ndarray | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Start new episodes in the envs of ``mask`` (N,) bool (default: all).

        ``seed``: an int s seeds env i with s + i; a sequence gives each env its seed (None:
        continue its stream). ``options={"scenarios": [...]}``: a Scenario (or None) per env.
        Returns the observations and infos of all N envs.
        """
        n = self.num_envs
        mask = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != (n,):
            raise ValueError(f"mask must have shape ({n},), got {mask.shape}")
        never_started = [i for i in range(n) if self.worlds[i] is None and not mask[i]]
        if never_started:
            raise ValueError(f"envs {never_started} have never been reset; include them in mask")
        seeds = _per_env(seed, n, "seed")
        scenarios = _per_env((options or {}).get("scenarios"), n, "options['scenarios']")
        for i, scenario in enumerate(scenarios):  # all checked before any env changes
            if scenario is not None and not isinstance(scenario, Scenario):
                raise TypeError(f"env {i}: a scenario must be a Scenario, got {type(scenario)}")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = np.random.default_rng(seeds[i])
            scenario = scenarios[i]
            if scenario is None:
                scenario = generate_scenario(self.config, int(self._rngs[i].integers(2**31)))
            self._start(i, scenario)
        self._read_moving_circles()
        self.lidar_ranges = self._scan()
        self._contacts[mask] = False
        self.last_info = self._info()
        return self._observations(), dict(self.last_info)

    def _start(self, i: int, scenario: Scenario) -> None:
        cfg = self.config
        world = World(cfg, scenario)
        self.worlds[i], self.scenarios[i] = world, scenario
        self._handles[i] = (
            world.space._space,
            *(body._body for body in world.bodies),
            *(body._body for body in world.controls),
        )
        world.flag_contacts_in(self._contacts[i])
        if world.moving_bodies:
            self._moving_worlds[i] = world
        else:
            self._moving_worlds.pop(i, None)
        self._lidar.set_scene(i, scenario.circles, scenario.boxes, scenario.arena_size)
        self._moving = _fit(self._moving, i, np.zeros((len(scenario.moving), 3)))
        route = scenario.route
        if len(route) > self._route.shape[1]:
            grown = np.full((self.num_envs, len(route), 2), np.inf)
            grown[:, : self._route.shape[1]] = self._route
            self._route = grown
        self._route[i] = np.inf
        self._route[i, : len(route)] = route
        self._route_last[i] = len(route) - 1
        self._route_length[i] = (len(route) - 1) * ROUTE_STEP
        self.progress[i] = 0
        self.steps[i] = 0
        self.done[i] = False
        self.prev_action[i] = 0.0
        self.robot_goal_world[i] = np.nan
        self.velocity[i] = 0.0
        self.command[i] = 0.0
        self.poses[i] = world.poses()
        self.history[i] = self.poses[i][:, None, :]
        self.history_times[i] = -cfg.history_dt * np.arange(cfg.history_len - 1, -1, -1)

    # -- step ---------------------------------------------------------------------------
    def step(self, robot_actions: np.ndarray, human_actions: np.ndarray):
        """Advance every env one control step with actions (N, 2) per agent, in [-1, 1].

        Finite values outside [-1, 1] are clipped; a wrong shape, or NaN/inf in any env's
        action, raises ``ActionError`` naming the env, before any env moves. Returns
        observations (dict agent -> (N, size)), rewards (dict agent -> (N,)), terminated
        (N,), truncated (N,) and infos (dict key -> (N,)).
        """
        if self.done.any():
            raise RuntimeError(
                f"envs {np.flatnonzero(self.done).tolist()} have finished their episodes; "
                "reset them first (reset(mask=env.done))"
            )
        robot = self._check(ROBOT_AGENT, robot_actions)
        human = self._check(HUMAN_AGENT, human_actions)
        cfg = self.config
        desired = np.empty((self.num_envs, 2, 2))
        desired[:, ROBOT] = self._robot_command(robot)
        desired[:, PERSON] = _velocity_command(human, cfg.person)
        before = self.progress.copy()
        self._advance_physics(desired)
        self.steps += 1
        self.prev_action[:] = robot
        self._record_history()
        self.lidar_ranges = self._scan()
        self._advance_progress()
        info = self.last_info = self._info()
        person_hit = info["person_collision"] > 0
        obstacle_hit = info["robot_obstacle_collision"] > 0
        rewards = {
            ROBOT_AGENT: robot_reward_array(
                info["distance"],
                info["bearing_deg"],
                person_hit,
                obstacle_hit,
                cfg.best_distance,
                cfg.obstacle_collision_reward,
            ),
            HUMAN_AGENT: (self.progress - before) * ROUTE_STEP,
        }
        terminated = (
            (cfg.terminate_on_person_collision & person_hit)
            | (cfg.terminate_on_obstacle_collision & obstacle_hit)
            | (cfg.terminate_on_lost & (info["lost"] > 0))
        )
        route_done = cfg.truncate_on_route_end & (info["route_done"] > 0)
        truncated = ~terminated & ((self.steps >= cfg.max_steps) | route_done)
        self.done = terminated | truncated
        return self._observations(), rewards, terminated, truncated, dict(info)

    def _check(self, agent: str, actions) -> np.ndarray:
        try:
            a = np.asarray(actions, dtype=float)
        except (TypeError, ValueError) as err:
            raise ActionError(f"{agent}: actions are not numeric ({err})") from None
        if a.shape != (self.num_envs, 2):
            raise ActionError(
                f"{agent}: actions must have shape ({self.num_envs}, 2), got {a.shape}"
            )
        bad = ~np.isfinite(a).all(1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ActionError(
                f"env {i}: {agent} action must be finite, got {a[i].tolist()} "
                f"(envs with bad actions: {np.flatnonzero(bad).tolist()}; no env was stepped)"
            )
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def _robot_command(self, action: np.ndarray) -> np.ndarray:
        """(N, 2) desired (v, w) of the robots: velocities, or the navigation stack's toward
        each goal held in the person's frame (it moves with the person's (v, w))."""
        cfg = self.config
        if cfg.robot_action == "velocity":
            return _velocity_command(action, cfg.robot)
        person = self.poses[:, PERSON]
        c, s = np.cos(person[:, 2]), np.sin(person[:, 2])
        gx, gy = action[:, 0] * cfg.goal_range, action[:, 1] * cfg.goal_range
        goal_world = np.stack((gx * c - gy * s + person[:, 0], gx * s + gy * c + person[:, 1]), 1)
        self.robot_goal_world = goal_world
        v, w = self.velocity[:, PERSON, 0], self.velocity[:, PERSON, 1]
        offset = goal_world - person[:, :2]
        goal_velocity = np.stack((v * c - w * offset[:, 1], v * s + w * offset[:, 0]), 1)
        return self.drive_to(goal_world, ROBOT, goal_velocity)

    def drive_to(self, goal_world: np.ndarray, agent: int, goal_velocity: np.ndarray):
        """The navigation stack's (v, w) (N, 2) for agent ``agent`` of every env toward
        world points (N, 2) moving at ``goal_velocity`` (N, 2), world frame, m/s."""
        pose = self.poses[:, agent]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        dx, dy = goal_world[:, 0] - pose[:, 0], goal_world[:, 1] - pose[:, 1]
        goal = np.stack((dx * c + dy * s, dy * c - dx * s), 1)
        gvx, gvy = goal_velocity[:, 0], goal_velocity[:, 1]
        goal_velocity = np.stack((c * gvx + s * gvy, c * gvy - s * gvx), 1)
        planner = self.planners[agent]
        points, real = lidar_point_batch(
            self.lidar_ranges[:, agent], self.ray_angles, self.config.lidar_range, planner.reach
        )
        return plan_many(planner, goal, points, real, self.velocity[:, agent], goal_velocity)

    def _advance_physics(self, desired: np.ndarray) -> None:
        """The world's command limits for all envs at once, then each env's pymunk space."""
        cfg, dt = self.config, self.config.dt
        prev = self.command
        v = np.minimum(np.maximum(desired[..., 0], -self._max_reverse), self._max_speed)
        w = np.minimum(np.maximum(desired[..., 1], -self._max_turn), self._max_turn)
        v = np.minimum(np.maximum(v, prev[..., 0] - self._dv), prev[..., 0] + self._dv)
        w = np.minimum(np.maximum(w, prev[..., 1] - self._dw), prev[..., 1] + self._dw)
        self.command = np.stack((v, w), axis=-1)
        # The drive along the chord of each unicycle arc (see World.step).
        half_turn = 0.5 * w * dt
        with np.errstate(invalid="ignore", divide="ignore"):
            chord_speed = v * np.where(half_turn != 0, np.sin(half_turn) / half_turn, 1.0)
        start = self.poses.copy()
        mid = start[..., 2] + half_turn
        drives = np.stack((chord_speed * np.cos(mid), chord_speed * np.sin(mid), w), axis=-1)
        h = dt / cfg.substeps
        substeps = range(cfg.substeps)
        self._contacts[:] = False  # each world's pre-solve handlers set its row
        for world in self._moving_worlds.values():  # only these worlds read their clock
            world.drive_moving_obstacles(world.time, dt)
            world.time += dt
        poses = []
        # Chipmunk's own calls through pymunk's binding: pymunk's Python wrappers cost twice
        # as much per call here, and these envs never add or remove bodies mid-step.
        set_velocity, set_turn, step_space = (
            _chipmunk.cpBodySetVelocity,
            _chipmunk.cpBodySetAngularVelocity,
            _chipmunk.cpSpaceStep,
        )
        get_position, get_angle = _chipmunk.cpBodyGetPosition, _chipmunk.cpBodyGetAngle
        for handles, (vx_r, vy_r, w_r, vx_p, vy_p, w_p) in zip(
            self._handles, drives.reshape(-1, 6).tolist()
        ):
            space, robot, person, robot_drive, person_drive = handles
            set_velocity(robot_drive, (vx_r, vy_r))
            set_turn(robot, w_r)
            set_velocity(person_drive, (vx_p, vy_p))
            set_turn(person, w_p)
            for _ in substeps:
                step_space(space, h)
            rp, pp = get_position(robot), get_position(person)
            poses.append((rp.x, rp.y, get_angle(robot), pp.x, pp.y, get_angle(person)))
        self.poses = np.array(poses).reshape(-1, 2, 3)
        self._read_moving_circles()
        mid = 0.5 * (start[..., 2] + self.poses[..., 2])
        dx, dy = self.poses[..., 0] - start[..., 0], self.poses[..., 1] - start[..., 1]
        self.velocity = np.stack(
            ((dx * np.cos(mid) + dy * np.sin(mid)) / dt, (self.poses[..., 2] - start[..., 2]) / dt),
            axis=-1,
        )

    def _read_moving_circles(self) -> None:
        """Update ``_moving`` (N, M, 3), NaN-padded, from each env's pymunk bodies."""
        for i, world in self._moving_worlds.items():
            self._moving[i, : len(world.moving_bodies)] = world.moving_circles()

    def _record_history(self) -> None:
        cfg = self.config
        due = self.steps % cfg.history_stride == 0
        if due.any():
            self.history[due, :, :-1] = self.history[due, :, 1:]
            self.history[due, :, -1] = self.poses[due]
            self.history_times[due, :-1] = self.history_times[due, 1:]
            self.history_times[due, -1] = self.steps[due] * cfg.dt

    def _scan(self) -> np.ndarray:
        """(N, 2, R) ranges, m, for robot and person in every env."""
        n = self.num_envs
        circles = np.empty((n, 2 + self._moving.shape[1], 3))
        circles[:, :2, :2] = self.poses[..., :2]
        circles[:, :2, 2] = self._radii
        circles[:, 2:] = self._moving
        return self._lidar.scan(self.poses, circles)

    def _advance_progress(self) -> None:
        """Each route index moves to the nearest route point up to 1.4 m ahead (never back)."""
        self.progress = nearest_route_indices(
            self._route, self._route_last, self.progress, 15, self.poses[:, PERSON, :2]
        )

    def route_finished(self) -> np.ndarray:
        """(N,) bool: each person is within ``route_end_tolerance`` of its route's end."""
        end = self._route[np.arange(self.num_envs), self._route_last]
        person = self.poses[:, PERSON]
        near = np.hypot(person[:, 0] - end[:, 0], person[:, 1] - end[:, 1])
        return near < self.config.route_end_tolerance

    def _guidance_world(self) -> np.ndarray:
        """(N, n, 2) the next guidance points along each route, world frame."""
        return guidance_envs(self._route, self._route_last, self.progress, self._guidance_offsets)

    # -- outputs ------------------------------------------------------------------------
    def _observations(self) -> dict[str, np.ndarray]:
        """robot_0's and human_0's observations (N, size), float32, as ``FollowAheadEnv``
        (its compiled ``observe``, env by env)."""
        cfg, n, poses = self.config, self.num_envs, self.poses
        rel_heading = (poses[:, ROBOT, 2] - poses[:, PERSON, 2] + math.pi) % (2 * math.pi) - math.pi
        robot = np.empty((n, self.robot_layout.size), np.float32)
        human = np.empty((n, self.human_layout.size), np.float32)
        observe_envs(
            poses,
            self.history,
            self.velocity,
            self._velocity_scale,
            self.lidar_ranges,
            cfg.lidar_range,
            self.prev_action,
            self._guidance_world(),
            cfg.position_scale,
            rel_heading,
            robot,
            human,
        )
        return {ROBOT_AGENT: robot, HUMAN_AGENT: human}

    def _info(self) -> dict[str, np.ndarray]:
        """The single env's info values, each an array (N,)."""
        cfg, poses = self.config, self.poses
        xp, yp, heading = poses[:, PERSON, 0], poses[:, PERSON, 1], poses[:, PERSON, 2]
        dx, dy = poses[:, ROBOT, 0] - xp, poses[:, ROBOT, 1] - yp
        distance = np.hypot(dx, dy)
        bearing = np.degrees(np.arctan2(dy, dx) - heading)
        bearing = (bearing + 180.0) % 360.0 - 180.0
        contacts = self._contacts
        person_hit = contacts[:, 1] | (distance < cfg.person_collision_distance)
        info = {
            "distance": distance,
            "bearing_deg": bearing,
            "in_front_zone": in_front_zone(distance, bearing, cfg.best_distance).astype(float),
            "person_collision": person_hit.astype(float),
            "robot_obstacle_collision": contacts[:, 0].astype(float),
            "person_obstacle_collision": contacts[:, 2].astype(float),
            "lost": (distance > cfg.lost_distance).astype(float),
            "robot_clearance": self._lidar.clearance(poses[:, ROBOT, :2], self._moving)
            - cfg.robot.radius,
            "route_progress": self.progress * ROUTE_STEP / np.maximum(self._route_length, 1e-9),
            "route_done": self.route_finished().astype(float),
            "step": self.steps.astype(float),
        }
        assert tuple(info) == INFO_KEYS
        return info


def _velocity_command(action: np.ndarray, limits) -> np.ndarray:
    """Velocity actions (N, 2) in [-1, 1] as (v, w) (N, 2), m/s and rad/s."""
    a0 = action[:, 0]
    v = a0 * np.where(a0 >= 0, limits.max_speed, limits.max_reverse_speed)
    return np.stack((v, action[:, 1] * limits.max_turn_rate), axis=1)


def _per_env(value, n: int, name: str) -> list:
    """An int seed (s -> s + i), a per-env sequence or None, as a list of N entries."""
    if value is None:
        return [None] * n
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return [int(value) + i for i in range(n)]
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f"{name} must be an int, a sequence of {n} entries or None")
    if len(value) != n:
        raise ValueError(f"{name} needs one entry per env ({n}), got {len(value)}")
    return list(value)


def _fit(stack: np.ndarray, env: int, rows: np.ndarray) -> np.ndarray:
    """``stack`` (N, P, k) with env ``env``'s rows replaced by ``rows`` (p, k), NaN-padded;
    grown along P when ``rows`` is longer."""
    rows = np.asarray(rows, float).reshape(-1, stack.shape[2])
    if len(rows) > stack.shape[1]:
        grown = np.full((stack.shape[0], len(rows), stack.shape[2]), np.nan)
        grown[:, : stack.shape[1]] = stack
        stack = grown
    stack[env] = np.nan
    stack[env, : len(rows)] = rows
    return stack
