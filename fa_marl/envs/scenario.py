"""Seeded scenarios: arena, obstacle layout, the person's route and both start poses.

``generate_scenario(config, seed)`` is a pure function of its arguments: same seed, same
scenario. Routes are polylines sampled every ``ROUTE_STEP`` m in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, ConfigError, EnvConfig, ScenarioConfig
from fa_marl.envs.geometry import box_corners, polygon_edges

ROUTE_STEP = 0.1  #: spacing of route samples, m
_WALL_MARGIN = 1.0  #: routes and start poses keep this far from the walls, m


@dataclass(frozen=True)
class Scenario:
    """One episode's world, all in the world frame (origin at the arena's corner).

    circles: (C, 3) x, y, radius. boxes: (B, 5) centre x, y, width, height, angle.
    moving: (M, 6) centre x, y, radius, amplitude (m), direction (rad), angular frequency
    (rad/s): a moving cylinder sits at centre + amplitude * sin(omega t) * (cos, sin)(dir).
    route: (N, 2). Poses are (x, y, theta).
    """

    seed: int
    arena_size: float
    route_type: str
    start_placement: str
    route: np.ndarray
    person_start: np.ndarray
    robot_start: np.ndarray
    circles: np.ndarray
    boxes: np.ndarray
    moving: np.ndarray

    @property
    def n_obstacles(self) -> int:
        return len(self.circles) + len(self.boxes) + len(self.moving)

    def box_segments(self) -> np.ndarray:
        """All box edges as segments (4B, 4)."""
        if not len(self.boxes):
            return np.zeros((0, 4))
        return np.concatenate([polygon_edges(box_corners(*b)) for b in self.boxes])


def generate_scenario(config: EnvConfig, seed: int) -> Scenario:
    """Sample a scenario from ``config.scenario``; deterministic in ``seed``."""
    sc = config.scenario
    rng = np.random.default_rng(seed)
    route_type = sc.route_type or ROUTE_TYPES[rng.integers(len(ROUTE_TYPES))]
    placement = sc.start_placement or START_PLACEMENTS[rng.integers(len(START_PLACEMENTS))]
    route, person_start, robot_start = _place_route(sc, route_type, placement, rng)
    n_static = int(rng.integers(sc.n_obstacles[0], sc.n_obstacles[1] + 1))
    keep_clear = (person_start, robot_start, route[-1])  # the route's end stays reachable
    circles, boxes, moving = _place_obstacles(config, route, keep_clear, n_static, rng)
    return Scenario(
        seed=int(seed),
        arena_size=sc.arena_size,
        route_type=route_type,
        start_placement=placement,
        route=route,
        person_start=person_start,
        robot_start=robot_start,
        circles=circles,
        boxes=boxes,
        moving=moving,
    )


def route_shape(sc: ScenarioConfig, route_type: str, rng: np.random.Generator) -> np.ndarray:
    """A route (N, 2) in its own frame: starts at the origin heading along +x."""
    n = int(math.ceil(sc.route_length / ROUTE_STEP)) + 1
    s = np.arange(n) * ROUTE_STEP
    if route_type == "straight":
        heading = np.zeros(n)
    elif route_type in ("left_curve", "right_curve"):
        radius = rng.uniform(4.0, 8.0)
        straight = rng.uniform(1.0, 3.0)
        sign = 1.0 if route_type == "left_curve" else -1.0
        heading = sign * np.maximum(0.0, s - straight) / radius
    elif route_type == "zigzag":
        leg = rng.uniform(2.5, 4.0)
        angle = rng.uniform(0.5, 0.8)
        first = rng.choice([-1.0, 1.0])
        heading = first * angle * np.where((s // leg) % 2 == 0, 1.0, -1.0)
    elif route_type == "random":
        leg = sc.person_speed * sc.random_heading_period
        turns = rng.uniform(-math.pi / 2, math.pi / 2, size=int(n * ROUTE_STEP / leg) + 2)
        turns[0] = 0.0
        heading = np.cumsum(turns)[(s // leg).astype(int)]
    else:
        raise ConfigError(f"unknown route type {route_type!r}; expected one of {ROUTE_TYPES}")
    steps = ROUTE_STEP * np.stack((np.cos(heading[:-1]), np.sin(heading[:-1])), axis=1)
    return np.concatenate((np.zeros((1, 2)), np.cumsum(steps, axis=0)))


def robot_offset(sc: ScenarioConfig, placement: str, rng: np.random.Generator) -> np.ndarray:
    """The robot's start position in the person's start frame, m."""
    d = sc.start_offset
    offsets = {"ahead": (d, 0.0), "beside_left": (0.0, d), "beside_right": (0.0, -d)}
    offsets["behind"] = (-d, 0.0)
    if placement == "far":
        bearing = rng.uniform(-math.pi, math.pi)
        return sc.far_distance * np.array([math.cos(bearing), math.sin(bearing)])
    return np.array(offsets[placement])


def _place_route(sc, route_type, placement, rng):
    """Rotate and translate a route shape (and the robot's start) into the arena."""
    for _ in range(200):
        shape = route_shape(sc, route_type, rng)
        offset = robot_offset(sc, placement, rng)
        theta0 = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(theta0), math.sin(theta0)
        rot = np.array([[c, -s], [s, c]])
        points = np.concatenate((shape, offset[None])) @ rot.T
        low, high = points.min(0), points.max(0)
        room = sc.arena_size - 2 * _WALL_MARGIN - (high - low)
        if np.any(room < 0):
            continue
        shift = _WALL_MARGIN - low + rng.uniform(0, 1, 2) * room
        points = points + shift
        route = points[:-1]
        person_start = np.array([route[0, 0], route[0, 1], theta0])
        robot_start = np.array([points[-1, 0], points[-1, 1], theta0])
        return route, person_start, robot_start
    raise ConfigError(
        f"a {route_type} route of {sc.route_length} m does not fit a {sc.arena_size} m arena"
    )


def _place_obstacles(config, route, starts, n_static, rng):
    """Rejection-sample non-overlapping obstacles near the route.

    Every pair of obstacles (by bounding circle), and every obstacle and wall, keep
    ``min_gap`` of free space, wide enough for either agent: the layout is passable. The
    route itself keeps ``route_clearance`` (the person walks past obstacles, as a pedestrian
    on a path does); what is beside it is what the robot, walking ahead, must get around.
    """
    sc = config.scenario
    agent_radius = max(config.robot.radius, config.person.radius)
    placed: list[tuple[float, float, float]] = []  # bounding circles (x, y, r)
    circles, boxes, moving = [], [], []
    wanted = n_static + sc.n_moving_obstacles
    tries = 400 * max(wanted, 1)
    for attempt in range(2 * tries):
        if len(placed) == wanted:
            break
        # A crowded corridor widens to twice its width for the second half of the tries.
        half_width = sc.corridor_half_width * (1 if attempt < tries else 2)
        is_moving = len(placed) >= n_static
        anchor = route[rng.integers(len(route))]
        offset = rng.uniform(-half_width, half_width, 2)
        x, y = anchor + offset
        if is_moving:
            radius = rng.uniform(*sc.cylinder_radius)
            amplitude = rng.uniform(0.5, 1.5)
            bound = radius + amplitude
            candidate = ("moving", radius, amplitude, rng.uniform(-math.pi, math.pi))
        elif rng.uniform() < sc.box_fraction:
            w, h = rng.uniform(*sc.box_side, 2)
            bound = 0.5 * math.hypot(w, h)
            candidate = ("box", w, h, rng.uniform(-math.pi, math.pi))
        else:
            radius = rng.uniform(*sc.cylinder_radius)
            bound = radius
            candidate = ("circle", radius)
        if not _fits(sc, x, y, bound, placed, starts, agent_radius):
            continue
        if np.min(np.hypot(route[:, 0] - x, route[:, 1] - y)) < bound + sc.route_clearance:
            continue
        placed.append((x, y, bound))
        if candidate[0] == "circle":
            circles.append((x, y, candidate[1]))
        elif candidate[0] == "box":
            boxes.append((x, y, candidate[1], candidate[2], candidate[3]))
        else:
            _, radius, amplitude, direction = candidate
            omega = sc.moving_speed / amplitude
            moving.append((x, y, radius, amplitude, direction, omega))
    if len(placed) < wanted:
        raise ConfigError(
            f"could place only {len(placed)} of {wanted} obstacles with min_gap "
            f"{sc.min_gap} m in a {sc.arena_size} m arena; ask for fewer or smaller obstacles"
        )
    return (
        np.array(circles, dtype=float).reshape(-1, 3),
        np.array(boxes, dtype=float).reshape(-1, 5),
        np.array(moving, dtype=float).reshape(-1, 6),
    )


def _fits(sc, x, y, bound, placed, starts, agent_radius) -> bool:
    size = sc.arena_size
    if min(x, y, size - x, size - y) < bound + sc.min_gap:
        return False
    for start in starts:
        if math.hypot(x - start[0], y - start[1]) < bound + agent_radius + sc.start_clearance:
            return False
    return all(math.hypot(x - px, y - py) >= bound + pr + sc.min_gap for px, py, pr in placed)
