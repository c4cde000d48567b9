"""The pymunk world: two unicycle agents among obstacles, stepped at the control rate.

Both agents are DYNAMIC bodies, so obstacles and each other really stop them. Each is pulled
by a KINEMATIC control body through a pivot joint with bounded force, the pattern of
pymunk's tank demo: contacts always win over the drive, so an agent pressed into a wall stays
out of it (to about ``COLLISION_SLOP``) instead of sinking into it, as setting body velocities
directly does. Bodies have infinite moment: contacts never spin them, and the heading follows
the commanded turn rate exactly (a round body's rotation is not blocked by what it touches).

Index 0 is the robot, index 1 the person, in every (2, ...) array here.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pymunk
from pymunk._chipmunk import lib as _chipmunk

from fa_marl.config import AgentLimits, EnvConfig
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.kernels import box_rows, scene_clearance
from fa_marl.envs.scenario import Scenario

_step_space, _get_position, _get_angle = (
    _chipmunk.cpSpaceStep,
    _chipmunk.cpBodyGetPosition,
    _chipmunk.cpBodyGetAngle,
)
_set_velocity, _set_angular_velocity = (
    _chipmunk.cpBodySetVelocity,
    _chipmunk.cpBodySetAngularVelocity,
)

ROBOT, PERSON = 0, 1
COLLISION_SLOP = 0.002  #: allowed overlap before pymunk pushes shapes apart, m
_WALL_THICKNESS = 1.0  #: m; walls are boxes outside the arena
_DRIVE_ACCEL = 8.0  #: drive joints' force limit as a multiple of mass, m/s^2
_TYPE_ROBOT, _TYPE_PERSON, _TYPE_OBSTACLE = 1, 2, 3
CONTACT_KINDS = ("robot_obstacle", "robot_person", "person_obstacle")
#: the collision types of each contact kind, in ``CONTACT_KINDS``'s order
_CONTACT_PAIRS = (
    (_TYPE_ROBOT, _TYPE_OBSTACLE),
    (_TYPE_ROBOT, _TYPE_PERSON),
    (_TYPE_PERSON, _TYPE_OBSTACLE),
)


def _flag_contact(arbiter, space, data) -> None:
    data["hit"] = True


def _flag_contact_row(arbiter, space, data) -> None:
    row, kind = data
    row[kind] = True


class World:
    """The simulated scene of one episode.

    Poses are (x, y, theta) in the world frame; velocities are (v, w) in m/s and rad/s along
    each agent's heading.
    """

    def __init__(self, config: EnvConfig, scenario: Scenario) -> None:
        self.config = config
        self.scenario = scenario
        self.time = 0.0  #: s since reset
        self.space = pymunk.Space()
        self.space.collision_slop = COLLISION_SLOP
        self.limits = (config.robot, config.person)
        self.bodies: list[pymunk.Body] = []
        self.controls: list[pymunk.Body] = []
        for limits, pose, kind in (
            (config.robot, scenario.robot_start, _TYPE_ROBOT),
            (config.person, scenario.person_start, _TYPE_PERSON),
        ):
            self._add_agent(limits, pose, kind)
        self.command = np.zeros((2, 2))  #: the (v, w) each agent is being driven at
        self.velocity = np.zeros((2, 2))  #: measured over the last control step
        self._add_walls(scenario.arena_size)
        self._add_static_obstacles(scenario)
        self.moving_bodies = [self._add_moving(m) for m in scenario.moving]
        self._static_segments = scenario.box_segments()
        self._boxes = box_rows(scenario.boxes)  #: for ``clearance``
        self.contacts: dict[str, bool] = {}
        self._install_contact_handlers()
        # pymunk's Space.step checks new dynamic bodies' masses; ``step`` calls Chipmunk
        # directly, so let pymunk check them once here (a zero step moves nothing).
        self.space.step(0.0)

    # -- construction -------------------------------------------------------------------
    def _add_agent(self, limits: AgentLimits, pose: np.ndarray, kind: int) -> None:
        body = pymunk.Body(limits.mass, float("inf"))
        body.position = float(pose[0]), float(pose[1])
        body.angle = float(pose[2])
        shape = pymunk.Circle(body, limits.radius)
        shape.collision_type = kind
        shape.filter = pymunk.ShapeFilter(group=kind)
        shape.friction = 0.3
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = _DRIVE_ACCEL * limits.mass
        self.space.add(body, shape, control, pivot)
        self.bodies.append(body)
        self.controls.append(control)

    def _add_walls(self, size: float) -> None:
        t = _WALL_THICKNESS
        for cx, cy, w, h in (
            (size / 2, -t / 2, size + 2 * t, t),
            (size / 2, size + t / 2, size + 2 * t, t),
            (-t / 2, size / 2, t, size),
            (size + t / 2, size / 2, t, size),
        ):
            self._add_static_box(cx, cy, w, h, 0.0)

    def _add_static_obstacles(self, scenario: Scenario) -> None:
        for x, y, r in scenario.circles:
            shape = pymunk.Circle(self.space.static_body, float(r), (float(x), float(y)))
            self._add_obstacle_shape(shape)
        for x, y, w, h, angle in scenario.boxes:
            self._add_static_box(x, y, w, h, angle)

    def _add_static_box(self, cx, cy, w, h, angle) -> None:
        transform = pymunk.Transform.translation(float(cx), float(cy)).rotated(float(angle))
        shape = pymunk.Poly(
            self.space.static_body,
            [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)],
            transform=transform,
        )
        self._add_obstacle_shape(shape)

    def _add_moving(self, params: np.ndarray) -> pymunk.Body:
        x, y, radius, _, _, _ = params
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = float(x), float(y)
        shape = pymunk.Circle(body, float(radius))
        self.space.add(body)
        self._add_obstacle_shape(shape)
        return body

    def _add_obstacle_shape(self, shape: pymunk.Shape) -> None:
        shape.collision_type = _TYPE_OBSTACLE
        shape.friction = 0.3
        self.space.add(shape)

    def _install_contact_handlers(self) -> None:
        self.contacts = {kind: {"hit": False} for kind in CONTACT_KINDS}
        for kind, (a, b) in zip(CONTACT_KINDS, _CONTACT_PAIRS):
            self.space.on_collision(a, b, pre_solve=_flag_contact, data=self.contacts[kind])

    def flag_contacts_in(self, row: np.ndarray) -> None:
        """From now on, a contact of kind ``CONTACT_KINDS[k]`` sets ``row[k]`` (a bool array
        of 3, e.g. a batched env's row) instead of ``contacts``; whoever owns ``row`` clears
        it. ``step`` no longer reports contacts after this."""
        for k, (a, b) in enumerate(_CONTACT_PAIRS):
            self.space.on_collision(a, b, pre_solve=_flag_contact_row, data=(row, k))

    def __deepcopy__(self, memo):
        """A full copy of the simulator (pymunk's contact cache included).

        pymunk copies a collision handler's data dict rather than sharing it with the copied
        world, so the copy re-installs its handlers on its own flags.
        """
        clone = object.__new__(World)
        memo[id(self)] = clone
        clone.__dict__ = copy.deepcopy(self.__dict__, memo)
        clone._install_contact_handlers()
        return clone

    # -- stepping -----------------------------------------------------------------------
    def step(self, desired: np.ndarray) -> dict[str, bool]:
        """Advance one control step with the desired (v, w) of both agents, shape (2, 2).

        Commands are clipped to each agent's speed limits and slewed by its acceleration
        limits. Returns which contacts happened during the step. (Scalar Python on purpose:
        numpy's per-call overhead dominates on arrays of four numbers; Chipmunk's own calls
        through pymunk's binding, as pymunk's Python wrappers cost as much again, and a
        world never adds or removes bodies once built.)
        """
        dt = self.config.dt
        for flag in self.contacts.values():
            flag["hit"] = False
        start, commands = [], []
        for (v, w), (v_prev, w_prev), limits, body, control in zip(
            np.asarray(desired, dtype=float).tolist(),
            self.command.tolist(),
            self.limits,
            self.bodies,
            self.controls,
        ):
            v = min(max(v, -limits.max_reverse_speed), limits.max_speed)
            w = min(max(w, -limits.max_turn_rate), limits.max_turn_rate)
            dv, dw = limits.max_accel * dt, limits.max_turn_accel * dt
            v = min(max(v, v_prev - dv), v_prev + dv)
            w = min(max(w, w_prev - dw), w_prev + dw)
            commands.append((v, w))
            # Driving along the mid-step heading at v * sinc(w dt / 2) moves the body along
            # the exact chord of the unicycle arc, so the drive is set once per control step.
            half_turn = 0.5 * w * dt
            chord_speed = v * (math.sin(half_turn) / half_turn if half_turn else 1.0)
            position, angle = _get_position(body._body), _get_angle(body._body)
            start.append((position.x, position.y, angle))
            mid = angle + half_turn
            _set_velocity(control._body, (chord_speed * math.cos(mid), chord_speed * math.sin(mid)))
            _set_angular_velocity(body._body, w)
        self.command[:] = commands
        self.drive_moving_obstacles(self.time, dt)
        h = dt / self.config.substeps
        space = self.space._space
        for _ in range(self.config.substeps):
            _step_space(space, h)
        self.time += dt
        velocity = []
        for (x0, y0, a0), body in zip(start, self.bodies):
            position, angle = _get_position(body._body), _get_angle(body._body)
            mid = 0.5 * (a0 + angle)
            dx, dy = position.x - x0, position.y - y0
            velocity.append(((dx * math.cos(mid) + dy * math.sin(mid)) / dt, (angle - a0) / dt))
        self.velocity[:] = velocity
        return {kind: flag["hit"] for kind, flag in self.contacts.items()}

    def drive_moving_obstacles(self, t: float, dt: float) -> None:
        """Give each moving cylinder its mean velocity over [t, t + dt] (exact positions)."""
        for body, (_, _, _, amplitude, direction, omega) in zip(
            self.moving_bodies, self.scenario.moving
        ):
            speed = amplitude * (math.sin(omega * (t + dt)) - math.sin(omega * t)) / dt
            body.velocity = speed * math.cos(direction), speed * math.sin(direction)

    # -- reading ------------------------------------------------------------------------
    def poses(self) -> np.ndarray:
        """(2, 3) poses of robot and person; headings are unwrapped (continuous)."""
        r, p = self.bodies[0]._body, self.bodies[1]._body
        rp, pp = _get_position(r), _get_position(p)
        return np.array([[rp.x, rp.y, _get_angle(r)], [pp.x, pp.y, _get_angle(p)]])

    def own_shape_filter(self, agent: int) -> pymunk.ShapeFilter:
        """A query filter that skips agent ``agent``'s own body (for lidar queries)."""
        return pymunk.ShapeFilter(group=agent + 1)

    def moving_circles(self) -> np.ndarray:
        """(M, 3) current x, y, radius of the moving obstacles."""
        return np.array(
            [
                (b.position.x, b.position.y, m[2])
                for b, m in zip(self.moving_bodies, self.scenario.moving)
            ]
        ).reshape(-1, 3)

    def obstacle_geometry(self) -> ObstacleGeometry:
        """Obstacles (not walls, not agents) in the world frame, now."""
        circles = self.scenario.circles
        if len(self.moving_bodies):
            circles = np.concatenate((circles, self.moving_circles()))
        return ObstacleGeometry(circles, self._static_segments)

    def clearance(self, point: np.ndarray) -> float:
        """Distance (m) from a world point (2,) to the nearest obstacle or wall surface;
        negative inside an obstacle (by the depth, for cylinders and boxes)."""
        circles = self.scenario.circles
        if len(self.moving_bodies):
            circles = np.concatenate((circles, self.moving_circles()))
        return scene_clearance(
            float(point[0]), float(point[1]), self.scenario.arena_size, circles, self._boxes
        )

    def wall_segments(self) -> np.ndarray:
        """The arena's four inner wall faces (4, 4), world frame."""
        s = self.scenario.arena_size
        return np.array([[0, 0, s, 0], [s, 0, s, s], [s, s, 0, s], [0, s, 0, 0]], dtype=float)
