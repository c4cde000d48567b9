"""The environment's single source of truth: one frozen, serialisable config.

Units: metres, radians, seconds. Every result file records ``EnvConfig.to_dict()``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

ROUTE_TYPES = ("straight", "left_curve", "right_curve", "zigzag", "random")
START_PLACEMENTS = ("ahead", "beside_left", "beside_right", "behind", "far")
ROBOT_ACTION_MODES = ("velocity", "goal")
PLANNER_OBSTACLE_SOURCES = ("lidar", "ground_truth")
LIDAR_BACKENDS = ("analytic", "pymunk")


class ConfigError(ValueError):
    """An invalid configuration value; the message names the field."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def require_positive(owner: Any, *names: str) -> None:
    """Refuse (``ConfigError``) any of ``owner``'s fields ``names`` that is not a finite
    number > 0 (NaN and infinity included), naming the field and its value."""
    for name in names:
        value = getattr(owner, name)
        _require(math.isfinite(value) and value > 0, f"{name} must be finite and > 0, got {value}")


def require_non_negative(owner: Any, *names: str) -> None:
    """As ``require_positive``, for fields that may be 0."""
    for name in names:
        value = getattr(owner, name)
        _require(
            math.isfinite(value) and value >= 0, f"{name} must be finite and >= 0, got {value}"
        )


@dataclass(frozen=True)
class AgentLimits:
    """Body size and unicycle limits of one agent.

    Velocity actions in [-1, 1] map linearly to [-max_reverse_speed, max_speed] (a negative
    action scales ``max_reverse_speed``) and to [-max_turn_rate, max_turn_rate].
    """

    radius: float  #: body radius, m
    max_speed: float  #: forward speed limit, m/s
    max_reverse_speed: float  #: backward speed limit, m/s (0 = cannot reverse)
    max_turn_rate: float  #: |angular velocity| limit, rad/s
    max_accel: float  #: |linear acceleration| limit, m/s^2
    max_turn_accel: float  #: |angular acceleration| limit, rad/s^2
    mass: float  #: kg; sets how hard the body pushes in a robot-person contact

    def validate(self, name: str) -> None:
        for key in ("radius", "max_speed", "max_turn_rate", "max_accel", "max_turn_accel", "mass"):
            value = getattr(self, key)
            _require(math.isfinite(value) and value > 0, f"{name}.{key} must be > 0, got {value}")
        _require(
            math.isfinite(self.max_reverse_speed) and self.max_reverse_speed >= 0,
            f"{name}.max_reverse_speed must be >= 0, got {self.max_reverse_speed}",
        )


def default_robot() -> AgentLimits:
    """A Jackal-like robot: LBGP's robot limits (0.8 m/s, 1.8 rad/s).

    The robot is a third faster than the person (0.8 vs 0.6 m/s): enough to overtake a person
    it starts behind and to regain the front zone after a turn, without the seed study's 12x
    mismatch (3.5 vs 0.3 m/s) that made the task trivial.
    """
    return AgentLimits(
        radius=0.25,
        max_speed=0.8,
        max_reverse_speed=0.4,
        max_turn_rate=1.8,
        max_accel=1.5,
        max_turn_accel=4.0,
        mass=20.0,
    )


def default_person() -> AgentLimits:
    """A walking person: LBGP's person limits (0.6 m/s, 1 rad/s), no walking backwards."""
    return AgentLimits(
        radius=0.2,
        max_speed=0.6,
        max_reverse_speed=0.0,
        max_turn_rate=1.0,
        max_accel=1.0,
        max_turn_accel=3.0,
        mass=70.0,
    )


@dataclass(frozen=True)
class ScenarioConfig:
    """The distribution that ``fa_marl.envs.scenario.generate_scenario`` samples from.

    A ``None`` route type or start placement means "drawn uniformly per episode".
    """

    arena_size: float = 20.0  #: side of the square arena, m (walls on its border)
    route_type: str | None = None  #: one of ROUTE_TYPES, or None for a random one
    route_length: float = 15.0  #: length of the person's route, m
    start_placement: str | None = None  #: one of START_PLACEMENTS, or None for random
    start_offset: float = 1.5  #: robot-person distance for ahead/beside/behind, m
    far_distance: float = 4.0  #: robot-person distance for the "far" placement, m
    n_obstacles: tuple[int, int] = (4, 10)  #: inclusive range of the static obstacle count
    n_moving_obstacles: int = 0  #: cylinders that oscillate along a line
    cylinder_radius: tuple[float, float] = (0.15, 0.45)  #: m
    box_side: tuple[float, float] = (0.3, 1.2)  #: m
    box_fraction: float = 0.5  #: probability that a static obstacle is a box
    min_gap: float = 1.1  #: free space between any two obstacles or an obstacle and a wall, m
    start_clearance: float = 1.0  #: free space around both start poses, m
    corridor_half_width: float = 3.0  #: obstacles are placed within this distance of the route, m
    route_clearance: float = 0.6  #: free space between the route and any obstacle, m
    moving_speed: float = 0.3  #: peak speed of moving obstacles, m/s
    person_speed: float = 0.5  #: the scripted person's cruising speed, m/s
    random_heading_period: float = 5.0  #: the "random" route turns every this many s

    def validate(self) -> None:
        _require(
            math.isfinite(self.arena_size) and self.arena_size >= 8.0,
            f"scenario.arena_size must be >= 8 m, got {self.arena_size}",
        )
        _require(
            self.route_type is None or self.route_type in ROUTE_TYPES,
            f"scenario.route_type must be one of {ROUTE_TYPES} or None, got {self.route_type!r}",
        )
        _require(
            self.start_placement is None or self.start_placement in START_PLACEMENTS,
            f"scenario.start_placement must be one of {START_PLACEMENTS} or None, "
            f"got {self.start_placement!r}",
        )
        lo, hi = self.n_obstacles
        _require(
            0 <= lo <= hi, f"scenario.n_obstacles must be 0 <= low <= high, got {self.n_obstacles}"
        )
        _require(
            self.n_moving_obstacles >= 0,
            f"scenario.n_moving_obstacles must be >= 0, got {self.n_moving_obstacles}",
        )
        for key in ("cylinder_radius", "box_side"):
            lo_s, hi_s = getattr(self, key)
            _require(
                0 < lo_s <= hi_s < math.inf,
                f"scenario.{key} must be 0 < low <= high, got {(lo_s, hi_s)}",
            )
        for key in (
            "route_length",
            "start_offset",
            "far_distance",
            "min_gap",
            "corridor_half_width",
            "person_speed",
            "random_heading_period",
        ):
            value = getattr(self, key)
            _require(math.isfinite(value) and value > 0, f"scenario.{key} must be > 0, got {value}")
        _require(
            0 <= self.box_fraction <= 1,
            f"scenario.box_fraction must lie in [0, 1], got {self.box_fraction}",
        )
        for key in ("start_clearance", "route_clearance", "moving_speed"):
            value = getattr(self, key)
            _require(
                math.isfinite(value) and value >= 0, f"scenario.{key} must be >= 0, got {value}"
            )
        # A rough capacity bound: obstacles plus their gaps must fit the corridor's area.
        largest = max(2 * self.cylinder_radius[1], math.sqrt(2) * self.box_side[1])
        cell = (largest + self.min_gap) ** 2
        capacity = int((self.arena_size - 2 * self.min_gap) ** 2 / cell)
        total = hi + self.n_moving_obstacles
        _require(
            total <= capacity,
            f"scenario asks for up to {total} obstacles but at most about {capacity} of that size "
            f"and gap fit a {self.arena_size} m arena",
        )


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a follow-ahead environment.

    The observation layouts (``fa_marl.envs.observation``) are derived from this config.
    """

    dt: float = 0.1  #: control step, s (LBGP)
    substeps: int = 5  #: physics substeps per control step
    max_steps: int = 400  #: time limit in control steps (truncation)
    robot: AgentLimits = field(default_factory=default_robot)
    person: AgentLimits = field(default_factory=default_person)
    lidar_rays: int = 64  #: rays per agent, evenly spaced over lidar_fov
    lidar_range: float = 6.0  #: m
    lidar_fov: float = 2 * math.pi  #: rad, centred on the agent's heading
    lidar_backend: str = "analytic"  #: "analytic" (vectorised numpy) or "pymunk" (reference)
    history_len: int = 10  #: pose samples in each history (LBGP: 10)
    history_dt: float = 0.1  #: spacing of history samples, s (a multiple of dt)
    position_scale: float = 6.0  #: history positions are divided by this (LBGP: 6 m)
    robot_action: str = "velocity"  #: "velocity" or "goal"
    goal_range: float = 5.0  #: goal actions reach +-goal_range m in the person's frame
    planner_obstacles: str = "lidar"  #: what the navigation stack avoids: lidar or ground_truth
    guidance_waypoints: int = 5  #: route points in the person's observation
    guidance_spacing: float = 1.0  #: their spacing along the route, m
    best_distance: float = 1.5  #: the reward's optimum robot-person distance, m
    person_collision_distance: float = 0.3  #: LBGP's collision distance, m (contact also counts)
    lost_distance: float = 5.0  #: m
    obstacle_collision_reward: float = -1.0  #: robot reward on a step with robot-obstacle contact
    terminate_on_person_collision: bool = True
    terminate_on_obstacle_collision: bool = True
    terminate_on_lost: bool = True
    truncate_on_route_end: bool = True
    route_end_tolerance: float = 0.5  #: the route ends when the person is this close to its end, m
    max_obstacles_in_state: int = 16  #: obstacle slots in the global state vector
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _require(math.isfinite(self.dt) and self.dt > 0, f"dt must be > 0, got {self.dt}")
        _require(self.substeps >= 1, f"substeps must be >= 1, got {self.substeps}")
        _require(self.max_steps >= 1, f"max_steps must be >= 1, got {self.max_steps}")
        self.robot.validate("robot")
        self.person.validate("person")
        _require(self.lidar_rays >= 1, f"lidar_rays must be >= 1, got {self.lidar_rays}")
        _require(
            math.isfinite(self.lidar_range) and self.lidar_range > 0,
            f"lidar_range must be > 0, got {self.lidar_range}",
        )
        _require(
            0 < self.lidar_fov <= 2 * math.pi + 1e-9,
            f"lidar_fov must lie in (0, 2 pi], got {self.lidar_fov}",
        )
        _require(
            self.lidar_backend in LIDAR_BACKENDS,
            f"lidar_backend must be one of {LIDAR_BACKENDS}, got {self.lidar_backend!r}",
        )
        _require(self.history_len >= 2, f"history_len must be >= 2, got {self.history_len}")
        ratio = self.history_dt / self.dt
        _require(
            math.isfinite(ratio) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6,
            f"history_dt must be a positive multiple of dt, got {self.history_dt}",
        )
        for key in ("position_scale", "goal_range", "guidance_spacing", "best_distance"):
            value = getattr(self, key)
            _require(math.isfinite(value) and value > 0, f"{key} must be > 0, got {value}")
        _require(
            self.robot_action in ROBOT_ACTION_MODES,
            f"robot_action must be one of {ROBOT_ACTION_MODES}, got {self.robot_action!r}",
        )
        _require(
            self.planner_obstacles in PLANNER_OBSTACLE_SOURCES,
            f"planner_obstacles must be one of {PLANNER_OBSTACLE_SOURCES}, "
            f"got {self.planner_obstacles!r}",
        )
        _require(
            self.guidance_waypoints >= 1,
            f"guidance_waypoints must be >= 1, got {self.guidance_waypoints}",
        )
        _require(
            math.isfinite(self.person_collision_distance) and self.person_collision_distance >= 0,
            f"person_collision_distance must be >= 0, got {self.person_collision_distance}",
        )
        _require(
            math.isfinite(self.lost_distance) and self.lost_distance > self.best_distance,
            f"lost_distance ({self.lost_distance} m) must exceed best_distance "
            f"({self.best_distance} m)",
        )
        _require(
            -1.0 <= self.obstacle_collision_reward <= 1.0,
            "obstacle_collision_reward must lie in [-1, 1] (rewards are clipped there), got "
            f"{self.obstacle_collision_reward}",
        )
        _require(
            self.max_obstacles_in_state >= 0,
            f"max_obstacles_in_state must be >= 0, got {self.max_obstacles_in_state}",
        )
        _require(
            math.isfinite(self.route_end_tolerance) and self.route_end_tolerance >= 0,
            f"route_end_tolerance must be >= 0 m, got {self.route_end_tolerance}",
        )
        self.scenario.validate()
        _require(
            self.scenario.person_speed <= self.person.max_speed,
            f"scenario.person_speed ({self.scenario.person_speed} m/s) exceeds "
            f"person.max_speed ({self.person.max_speed} m/s); raise person.max_speed too "
            "(e.g. --env person.max_speed=0.8)",
        )

    @property
    def history_stride(self) -> int:
        """Control steps between two history samples."""
        return round(self.history_dt / self.dt)

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def with_overrides(self, overrides: dict[str, Any]) -> EnvConfig:
        """A copy with fields changed by dotted name, e.g. ``{"lidar_rays": 128,
        "scenario.person_speed": 0.6, "robot.max_speed": 1.0}`` (validated).

        Values must have the field's type (an int is accepted for a float field; a list for a
        range; a single integer ``k`` for ``scenario.n_obstacles`` means exactly ``k``). An
        unknown name or a value of the wrong type raises ``ConfigError`` naming the field.
        """
        data = self.to_dict()
        for key, value in overrides.items():
            _set_dotted(data, key.split("."), value, key)
        return EnvConfig.from_dict(data)  # validates once, after every change

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvConfig:
        """Rebuild a config from ``to_dict()`` output; unknown keys raise ConfigError."""
        data = dict(data)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        _require(not unknown, f"unknown EnvConfig fields: {sorted(unknown)}")
        for key, sub in (("robot", AgentLimits), ("person", AgentLimits)):
            if isinstance(data.get(key), dict):
                data[key] = sub(**data[key])
        if isinstance(data.get("scenario"), dict):
            scen = dict(data["scenario"])
            for key in ("n_obstacles", "cylinder_radius", "box_side"):
                if key in scen:
                    scen[key] = tuple(scen[key])
            data["scenario"] = ScenarioConfig(**scen)
        return cls(**data)


def goal_box_bounds(
    goal_box: tuple[float, float, float, float] | None, mode: str, goal_range: float
) -> tuple[list[float], list[float]] | None:
    """A learner's goal box ``(ahead_min, ahead_max, left_min, left_max)`` (m, person's
    frame) as action bounds ``(low, high)``: ``[ahead, left] / goal_range``, the part of the
    goal action's [-1, 1] box those goals fill; None for None. A box outside
    +-``goal_range``, unordered, not 4 values, or in another mode than ``goal`` is refused
    (``ConfigError``)."""
    if goal_box is None:
        return None
    if mode != "goal" or len(goal_box) != 4:
        raise ConfigError("goal_box is 4 distances (m) for mode 'goal'")
    ahead_min, ahead_max, left_min, left_max = goal_box
    if not (
        -goal_range <= ahead_min < ahead_max <= goal_range
        and -goal_range <= left_min < left_max <= goal_range
    ):
        raise ConfigError(
            f"goal_box {tuple(goal_box)} must be two ordered ranges within "
            f"+-goal_range ({goal_range} m)"
        )
    return (
        [ahead_min / goal_range, left_min / goal_range],
        [ahead_max / goal_range, left_max / goal_range],
    )


def parse_override(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> ``(KEY, value)``: VALUE is parsed as JSON when it can be (numbers,
    ``true``, ``null``, ``[4, 10]``), else kept as a string (``route_type=zigzag``)."""
    import json

    key, sep, raw = text.partition("=")
    _require(bool(sep) and bool(key.strip()), f"an override must read KEY=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key.strip(), value


def _set_dotted(data: dict[str, Any], path: list[str], value: Any, full: str) -> None:
    """Set ``data[path[0]][path[1]]...`` (a ``to_dict()`` tree) to ``value``, type-checked."""
    head = path[0]
    if head not in data:
        raise ConfigError(f"unknown config field {full!r} (known here: {', '.join(sorted(data))})")
    current = data[head]
    if len(path) > 1:
        if not isinstance(current, dict):
            raise ConfigError(f"config field {full.rsplit('.', 1)[0]!r} has no sub-fields")
        _set_dotted(current, path[1:], value, full)
    elif isinstance(current, dict):
        raise ConfigError(f"config field {full!r} is a group; set one of its fields ({full}.NAME)")
    else:
        data[head] = _coerce(current, value, full)


def _coerce(current: Any, value: Any, full: str) -> Any:
    """``value`` converted to the type of the field's current value, or ConfigError."""
    kind = type(current).__name__

    def bad(expected: str) -> ConfigError:
        return ConfigError(f"config field {full!r} expects {expected}, got {value!r}")

    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            raise bad("an integer")
        return int(value)
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        if not math.isfinite(value):
            raise bad("a finite number")
        return float(value)
    if isinstance(current, tuple):
        if full.endswith("n_obstacles") and isinstance(value, int) and not isinstance(value, bool):
            value = [value, value]
        if not isinstance(value, list | tuple) or len(value) != len(current):
            raise bad(f"a list of {len(current)} numbers")
        return tuple(_coerce(c, v, full) for c, v in zip(current, value))
    if current is None or isinstance(current, str):
        if value is not None and not isinstance(value, str):
            raise bad("a string or null")
        return value
    raise ConfigError(f"config field {full!r} ({kind}) cannot be set from the command line")
