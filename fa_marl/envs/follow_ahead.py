"""``FollowAheadEnv``: the follow-ahead task as a PettingZoo ParallelEnv.

Two agents, always both present: ``robot_0`` tries to stay ``best_distance`` (1.5 m) in front
of ``human_0``, inside a cone around the person's heading; ``human_0`` walks a route. The
person is driven by whatever acts for ``human_0``: ``ScriptedHuman`` (the navigation stack
on its route), a learned adversary, or a user.

Frames: "world" is the arena's (origin at a corner); "person" is the person's current frame
(origin at the person, x along its heading); each agent's own frame likewise.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from fa_marl.config import EnvConfig
from fa_marl.envs.geometry import ObstacleGeometry, from_frame, to_frame
from fa_marl.envs.lidar import Lidar, cast_rays_pymunk, lidar_points, ray_angles
from fa_marl.envs.observation import human_layout, robot_layout
from fa_marl.envs.planner import DWAPlanner
from fa_marl.envs.reward import in_front_zone, robot_reward
from fa_marl.envs.scenario import ROUTE_STEP, Scenario, generate_scenario
from fa_marl.envs.step_kernels import guidance_points, nearest_route_index, observe, record_pose
from fa_marl.envs.world import CONTACT_KINDS, PERSON, ROBOT, World

ROBOT_AGENT, HUMAN_AGENT = "robot_0", "human_0"
AGENTS = (ROBOT_AGENT, HUMAN_AGENT)
_AGENT_SET = frozenset(AGENTS)
INFO_KEYS = (
    "distance",
    "bearing_deg",
    "in_front_zone",
    "person_collision",
    "robot_obstacle_collision",
    "person_obstacle_collision",
    "lost",
    "robot_clearance",
    "route_progress",
    "route_done",
    "step",
)


class ActionError(ValueError):
    """An action dict that cannot be applied; the message names the agent and the problem."""


class FollowAheadEnv(ParallelEnv):
    """The parallel follow-ahead environment.

    Args:
        config: the environment's config (default ``EnvConfig()``).
        render_mode: ``"human"``, ``"rgb_array"`` or None.
        max_cycles: overrides ``config.max_steps`` (PettingZoo's name for the time limit).
        render_options: keyword arguments for ``fa_marl.envs.render.Renderer``: ``scale``
            (px per m), ``show_lidar`` (True: rays, ``"hits"``: hit points only, False),
            ``show_trails`` (the walked paths), ``policy`` and ``seed`` (shown in the overlay).

    Actions are ``Box(-1, 1, (2,))`` for both agents. Finite values outside [-1, 1] are
    clipped; NaN, infinities, wrong shapes, unknown or missing agents raise ``ActionError``.
    robot_0's action means velocities (``robot_action="velocity"``: linear and angular,
    scaled to its limits) or a goal (``"goal"``: a point ``goal_range * a`` in the person's
    frame that the navigation stack drives to).
    """

    metadata = {
        "name": "follow_ahead_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        render_options: dict[str, Any] | None = None,
    ) -> None:
        config = config or EnvConfig()
        if max_cycles is not None:
            config = config.replace(max_steps=int(max_cycles))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.config = config
        self.render_mode = render_mode
        self.render_options = dict(render_options or {})
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.robot_layout = robot_layout(config)
        self.human_layout = human_layout(config)
        self._observation_spaces = {
            ROBOT_AGENT: _obs_box(self.robot_layout.size, self.robot_layout.slices["lidar"]),
            HUMAN_AGENT: _obs_box(self.human_layout.size, self.human_layout.slices["lidar"]),
        }
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._action_spaces = {ROBOT_AGENT: box, HUMAN_AGENT: copy.deepcopy(box)}
        n_state = 13 + 2 * config.guidance_waypoints + 5 * config.max_obstacles_in_state
        self.state_space = spaces.Box(-np.inf, np.inf, (n_state,), np.float32)
        self._ray_angles = ray_angles(config.lidar_rays, config.lidar_fov)
        stride = config.guidance_spacing / ROUTE_STEP
        self._guidance_offsets = np.round(
            stride * np.arange(1, config.guidance_waypoints + 1)
        ).astype(int)
        self._velocity_scale = np.array(
            [
                [config.robot.max_speed, config.robot.max_turn_rate],
                [config.person.max_speed, config.person.max_turn_rate],
            ]
        )
        self._planners = (
            DWAPlanner(config.robot, config.dt),
            DWAPlanner(config.person, config.dt, cruise_speed=config.scenario.person_speed),
        )
        self._scenario_rng = np.random.default_rng()
        self._renderer = None
        #: display-only marks for the renderer, set by whoever drives the episode and never
        #: read by the simulation: ``"goal_candidates"``, (N, 3) world x, y (m) and a value
        #: in [0, 1] per candidate goal of a planner (drawn as dots shaded by value)
        self.annotations: dict[str, Any] = {}
        self.scenario: Scenario | None = None
        self.world: World | None = None

    # -- PettingZoo API -----------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[_check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[_check_agent(agent)]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, float]]]:
        """Start an episode.

        ``seed`` seeds the scenario stream: ``reset(seed=s)`` always gives the same scenario,
        and later ``reset()`` calls continue that stream. ``options={"scenario": sc}`` runs a
        given ``Scenario`` instead (the evaluation suite does this).
        """
        if seed is not None:
            self._scenario_rng = np.random.default_rng(seed)
        options = options or {}
        scenario = options.get("scenario")
        if scenario is None:
            scenario = generate_scenario(self.config, int(self._scenario_rng.integers(2**31)))
        elif not isinstance(scenario, Scenario):
            raise TypeError(f"options['scenario'] must be a Scenario, got {type(scenario)}")
        self.scenario = scenario
        self.world = World(self.config, scenario)
        self.annotations = {}
        cfg = self.config
        self._lidar_scene = Lidar(
            self._ray_angles, cfg.lidar_range, scenario.circles, scenario.boxes, scenario.arena_size
        )
        self._agent_radii = np.array([cfg.robot.radius, cfg.person.radius])
        self._bodies = np.zeros((2, 3))
        self._bodies[:, 2] = self._agent_radii
        self._route_length = (len(scenario.route) - 1) * ROUTE_STEP
        self._progress_index = 0
        self.steps = 0
        self.prev_action = np.zeros(2, np.float32)
        self.robot_goal_world: np.ndarray | None = None
        times = -cfg.history_dt * np.arange(cfg.history_len - 1, -1, -1)
        self.history_times = times.copy()  #: s, relative to the episode start, oldest first
        poses = self._poses = self.world.poses()
        self.history = np.repeat(poses[:, None, :], cfg.history_len, axis=1)  #: (2, k, 3)
        self.agents = list(self.possible_agents)
        self._lidar = self._cast_lidar(poses)
        info = self._info(poses, dict.fromkeys(CONTACT_KINDS, False))
        self._last_info = info
        self._last_rewards = dict.fromkeys(AGENTS, 0.0)
        observations = self._observations(poses)
        if self.render_mode == "human":
            self.render()
        return observations, {a: dict(info) for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        robot_action, human_action = self._check_actions(actions)
        cfg = self.config
        poses = self._poses
        desired = np.empty((2, 2))
        desired[ROBOT] = self._robot_command(robot_action, poses)
        desired[PERSON] = _velocity_command(human_action, cfg.person)
        progress_before = self._progress_index
        contacts = self.world.step(desired)
        self.steps += 1
        self.prev_action = robot_action.astype(np.float32)
        poses = self._poses = self.world.poses()
        if self.steps % cfg.history_stride == 0:
            record_pose(self.history, self.history_times, poses, self.steps * cfg.dt)
        self._lidar = self._cast_lidar(poses)
        self._advance_progress(poses[PERSON])
        info = self._info(poses, contacts)
        self._last_info = info
        person_hit = bool(info["person_collision"])
        obstacle_hit = bool(info["robot_obstacle_collision"])
        rewards = {
            ROBOT_AGENT: robot_reward(
                info["distance"],
                info["bearing_deg"],
                person_hit,
                obstacle_hit,
                cfg.best_distance,
                cfg.obstacle_collision_reward,
            ),
            HUMAN_AGENT: (self._progress_index - progress_before) * ROUTE_STEP,
        }
        self._last_rewards = rewards
        terminated = (
            (cfg.terminate_on_person_collision and person_hit)
            or (cfg.terminate_on_obstacle_collision and obstacle_hit)
            or (cfg.terminate_on_lost and bool(info["lost"]))
        )
        route_done = cfg.truncate_on_route_end and bool(info["route_done"])
        truncated = not terminated and (self.steps >= cfg.max_steps or route_done)
        observations = self._observations(poses)
        infos = {a: dict(info) for a in self.agents}
        terminations = dict.fromkeys(self.agents, bool(terminated))
        truncations = dict.fromkeys(self.agents, bool(truncated))
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def observe(self, agent: str) -> np.ndarray:
        """``agent``'s observation of the current state: what the last ``reset`` or ``step``
        returned for it (recomputed; nothing in the env changes). For privileged policies
        that read the other agent's view."""
        if agent not in (ROBOT_AGENT, HUMAN_AGENT):
            raise KeyError(f"unknown agent {agent!r} (agents: {ROBOT_AGENT}, {HUMAN_AGENT})")
        return self._observations(self.world.poses())[agent]

    def state(self) -> np.ndarray:
        """The global state (float32, world units: m, rad, m/s), ``state_space``-shaped.

        robot then person: x, y, sin, cos of heading, v, w (12); route progress fraction;
        the next guidance points, world (x, y); obstacle slots of (present, x, y, bounding
        radius, kind: 0 cylinder, 1 box, 2 moving cylinder), zero-padded.
        """
        poses = self.world.poses()
        parts = []
        for i in (ROBOT, PERSON):
            x, y, th = poses[i]
            parts.append([x, y, math.sin(th), math.cos(th), *self.world.velocity[i]])
        parts.append([self._progress_index * ROUTE_STEP / max(self._route_length, 1e-9)])
        parts.append(self._guidance_world().ravel())
        slots = np.zeros((self.config.max_obstacles_in_state, 5))
        rows = [(1, x, y, r, 0) for x, y, r in self.scenario.circles]
        rows += [(1, x, y, 0.5 * math.hypot(w, h), 1) for x, y, w, h, _ in self.scenario.boxes]
        rows += [(1, x, y, r, 2) for x, y, r in self.world.moving_circles()]
        rows = rows[: len(slots)]
        if rows:
            slots[: len(rows)] = rows
        parts.append(slots.ravel())
        return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts]).astype(
            np.float32
        )

    def render(self):
        if self.render_mode is None:
            return None
        if self.world is None:
            raise RuntimeError("render() before reset()")
        if self._renderer is None:
            from fa_marl.envs.render import Renderer

            self._renderer = Renderer(
                self.config, self.render_mode, self.metadata["render_fps"], **self.render_options
            )
        return self._renderer.draw(self)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def last_info(self) -> dict[str, float]:
        """The info dict of the latest reset or step (the same for both agents)."""
        return dict(self._last_info)

    @property
    def last_rewards(self) -> dict[str, float]:
        """The rewards of the latest step (zeros after reset)."""
        return dict(self._last_rewards)

    @property
    def route_index(self) -> int:
        """Index into ``scenario.route`` of the person's progress (never decreases)."""
        return self._progress_index

    @property
    def lidar_ranges(self) -> np.ndarray:
        """The latest scans (2, R), m: row 0 robot, row 1 person; rays as ``ray_angles``."""
        return self._lidar

    @property
    def ray_angles(self) -> np.ndarray:
        """Ray directions (R,) in the scanning agent's frame, rad."""
        return self._ray_angles

    # -- snapshots ----------------------------------------------------------------------
    _SNAPSHOT_FIELDS = (
        "world",
        "scenario",
        "steps",
        "prev_action",
        "robot_goal_world",
        "history",
        "history_times",
        "agents",
        "_lidar",
        "_last_info",
        "_last_rewards",
        "_progress_index",
        "_lidar_scene",
        "_agent_radii",
        "_bodies",
        "_poses",
        "_route_length",
        "_scenario_rng",
    )

    def get_state(self) -> dict[str, Any]:
        """A snapshot of the whole simulator (pymunk world included), to ``set_state`` later.

        The live world is replaced by a copy of the snapshot's, so that continuing now and
        continuing from any restore of this snapshot start from identical pymunk states
        (pymunk's contact cache makes an original and its copy drift apart otherwise).
        """
        if self.world is None:
            raise RuntimeError("get_state() before reset()")
        snapshot = {name: copy.deepcopy(getattr(self, name)) for name in self._SNAPSHOT_FIELDS}
        self.world = copy.deepcopy(snapshot["world"])
        return snapshot

    def set_state(self, snapshot: dict[str, Any]) -> None:
        """Restore a ``get_state`` snapshot (which stays valid for further restores)."""
        missing = [name for name in self._SNAPSHOT_FIELDS if name not in snapshot]
        if missing:
            raise ValueError(f"not a FollowAheadEnv snapshot: missing {missing}")
        for name in self._SNAPSHOT_FIELDS:
            setattr(self, name, copy.deepcopy(snapshot[name]))

    # -- internals ----------------------------------------------------------------------
    def _check_actions(self, actions) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(actions, dict):
            raise ActionError(f"actions must be a dict keyed by agent, got {type(actions)}")
        if actions.keys() != _AGENT_SET:
            unknown = set(actions) - _AGENT_SET
            if unknown:
                raise ActionError(f"unknown agents {sorted(unknown)}; agents are {AGENTS}")
            missing = sorted(_AGENT_SET - set(actions))
            raise ActionError(f"missing actions for {missing}; every live agent must act")
        return _check_action(ROBOT_AGENT, actions[ROBOT_AGENT]), _check_action(
            HUMAN_AGENT, actions[HUMAN_AGENT]
        )

    def _robot_command(self, action: np.ndarray, poses: np.ndarray) -> tuple[float, float]:
        cfg = self.config
        if cfg.robot_action == "velocity":
            return _velocity_command(action, cfg.robot)
        goal_person = action.astype(float) * cfg.goal_range
        self.robot_goal_world = from_frame(goal_person, poses[PERSON])
        # The goal is held in the person's frame: it moves with the person's (v, w).
        v, w = self.world.velocity[PERSON]
        heading = poses[PERSON, 2]
        offset = self.robot_goal_world - poses[PERSON, :2]
        goal_velocity = v * np.array([math.cos(heading), math.sin(heading)])
        goal_velocity += w * np.array([-offset[1], offset[0]])
        return self.drive_to(self.robot_goal_world, ROBOT, goal_velocity)

    def drive_to(
        self, goal_world: np.ndarray, agent: int = ROBOT, goal_velocity: np.ndarray | None = None
    ) -> tuple[float, float]:
        """The navigation stack's (v, w) for robot (0) or person (1) toward a world point,
        optionally moving at ``goal_velocity`` (world frame, m/s).

        Obstacles come from the agent's lidar (``planner_obstacles="lidar"``) or from the
        true geometry, walls and the other agent (``"ground_truth"``).
        """
        pose = self.world.poses()[agent]
        goal = to_frame(np.asarray(goal_world, float), pose)
        if goal_velocity is not None:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            goal_velocity = np.array([[c, -s], [s, c]]).T @ goal_velocity
        planner = self._planners[agent]
        obstacles = self._obstacles_for_planner(agent, pose, planner.reach)
        return planner.plan(goal, obstacles, tuple(self.world.velocity[agent]), goal_velocity)

    def _obstacles_for_planner(self, agent: int, pose: np.ndarray, reach: float):
        if self.config.planner_obstacles == "lidar":
            return lidar_points(
                self._lidar[agent], self._ray_angles, self.config.lidar_range, reach
            )
        other = self.world.poses()[1 - agent]
        other_radius = (self.config.robot, self.config.person)[1 - agent].radius
        geometry = self.world.obstacle_geometry()
        circles = np.concatenate((geometry.circles, [[other[0], other[1], other_radius]]))
        local = circles.copy()
        local[:, :2] = to_frame(circles[:, :2], pose)
        segments = np.concatenate((geometry.segments, self.world.wall_segments()))
        seg_local = np.concatenate(
            (to_frame(segments[:, :2], pose), to_frame(segments[:, 2:], pose)), axis=1
        )
        return ObstacleGeometry(local, seg_local)

    def _cast_lidar(self, poses: np.ndarray) -> np.ndarray:
        """(2, R) ranges, m, for robot and person."""
        cfg = self.config
        if cfg.lidar_backend == "pymunk":
            return np.stack(
                [
                    cast_rays_pymunk(
                        self.world.space,
                        poses[i, :2],
                        poses[i, 2] + self._ray_angles,
                        cfg.lidar_range,
                        self.world.own_shape_filter(i),
                    )
                    for i in (ROBOT, PERSON)
                ]
            )
        bodies = self._bodies
        bodies[:, :2] = poses[:, :2]
        if len(self.world.moving_bodies):
            bodies = np.concatenate((bodies, self.world.moving_circles()))
        return self._lidar_scene.scan(poses, bodies)

    def _observations(self, poses: np.ndarray) -> dict[str, np.ndarray]:
        cfg = self.config
        rel_heading = (poses[ROBOT, 2] - poses[PERSON, 2] + math.pi) % (2 * math.pi) - math.pi
        robot, human = observe(
            poses,
            self.history,
            self.world.velocity,
            self._velocity_scale,
            self._lidar,
            cfg.lidar_range,
            self.prev_action,
            self._guidance_world(),
            cfg.position_scale,
            rel_heading,
        )
        return {ROBOT_AGENT: robot, HUMAN_AGENT: human}

    def _guidance_world(self) -> np.ndarray:
        """The next guidance points (n, 2) along the route, world frame."""
        return guidance_points(self.scenario.route, self._progress_index, self._guidance_offsets)

    def _advance_progress(self, person: np.ndarray) -> None:
        """Move the route index to the nearest route point up to 1.4 m ahead (never back)."""
        self._progress_index = nearest_route_index(
            self.scenario.route, self._progress_index, 15, person[0], person[1]
        )

    def _route_finished(self, x: float, y: float) -> bool:
        end_x, end_y = self.scenario.route[-1].tolist()
        return math.hypot(x - end_x, y - end_y) < self.config.route_end_tolerance

    def _info(self, poses: np.ndarray, contacts: dict[str, bool]) -> dict[str, float]:
        cfg = self.config
        (xr, yr, _), (xp, yp, heading) = poses.tolist()  # Python floats: cheaper scalars
        dx, dy = xr - xp, yr - yp
        distance = math.hypot(dx, dy)
        bearing = math.degrees(math.atan2(dy, dx) - heading)
        bearing = (bearing + 180.0) % 360.0 - 180.0  # degrees in the person's frame
        in_zone = in_front_zone(distance, bearing, cfg.best_distance)
        person_hit = contacts["robot_person"] or distance < cfg.person_collision_distance
        clearance = self.world.clearance((xr, yr))
        return {
            "distance": distance,
            "bearing_deg": float(bearing),
            "in_front_zone": float(in_zone),
            "person_collision": float(person_hit),
            "robot_obstacle_collision": float(contacts["robot_obstacle"]),
            "person_obstacle_collision": float(contacts["person_obstacle"]),
            "lost": float(distance > cfg.lost_distance),
            "robot_clearance": clearance - cfg.robot.radius,
            "route_progress": self._progress_index * ROUTE_STEP / max(self._route_length, 1e-9),
            "route_done": float(self._route_finished(xp, yp)),
            "step": float(self.steps),
        }


def _obs_box(size: int, lidar: slice) -> spaces.Box:
    low = np.full(size, -1.0, np.float32)
    low[lidar] = 0.0
    return spaces.Box(low, np.ones(size, np.float32), dtype=np.float32)


def _check_agent(agent: str) -> str:
    if agent not in AGENTS:
        raise KeyError(f"unknown agent {agent!r}; agents are {AGENTS}")
    return agent


def _check_action(agent: str, action) -> np.ndarray:
    """The action as a float array (2,), clipped to [-1, 1]; bad input raises ActionError."""
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError) as err:
        raise ActionError(f"{agent}: action is not numeric ({err})") from None
    if a.shape != (2,):
        raise ActionError(f"{agent}: action must have shape (2,), got {a.shape}")
    x, y = float(a[0]), float(a[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ActionError(f"{agent}: action must be finite, got {[x, y]}")
    return np.array((min(max(x, -1.0), 1.0), min(max(y, -1.0), 1.0)))


def _velocity_command(action: np.ndarray, limits) -> tuple[float, float]:
    """Map a velocity action in [-1, 1]^2 to (v, w), m/s and rad/s."""
    a0, a1 = float(action[0]), float(action[1])
    v = a0 * (limits.max_speed if a0 >= 0 else limits.max_reverse_speed)
    return v, a1 * limits.max_turn_rate
