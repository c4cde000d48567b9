"""Observation layouts: which slice of each agent's flat float32 vector holds what.

All entries are normalised to [-1, 1] (lidar to [0, 1]); ``ObservationLayout.describe()``
prints the table that the README shows.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

from fa_marl.config import EnvConfig


def ray_order(config: EnvConfig) -> str:
    """How the lidar's rays are ordered, in words."""
    first = -config.lidar_fov / 2
    return f"rays counter-clockwise from {first:+.3g} rad (0 = the agent's heading)"


@dataclass(frozen=True)
class Field:
    name: str
    size: int
    meaning: str


@dataclass(frozen=True)
class ObservationLayout:
    """An ordered list of named fields; ``slices[name]`` indexes the flat vector."""

    fields: tuple[Field, ...]

    @cached_property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    @cached_property
    def slices(self) -> Mapping[str, slice]:
        """Read-only, computed once (policies look fields up every step)."""
        out, start = {}, 0
        for f in self.fields:
            out[f.name] = slice(start, start + f.size)
            start += f.size
        return MappingProxyType(out)

    def __getstate__(self) -> dict:
        """Only the fields: the cached ``size`` and ``slices`` (a read-only proxy, which
        neither pickle nor deepcopy can copy) are derived again on first use."""
        return {"fields": self.fields}

    def describe(self) -> str:
        """A markdown table: field, slice, meaning."""
        rows = ["| field | slice | meaning |", "|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            rows.append(f"| `{f.name}` | {s.start}:{s.stop} | {f.meaning} |")
        return "\n".join(rows)


def robot_layout(config: EnvConfig) -> ObservationLayout:
    """robot_0: LBGP's relative state (47 values at the defaults) plus the robot's lidar."""
    k, scale = config.history_len, config.position_scale
    span = f"{k} samples x {config.history_dt:g} s, oldest first"
    return ObservationLayout(
        (
            Field(
                "robot_history",
                2 * k,
                f"robot (x, y) in the person's current frame / {scale:g} m, {span}",
            ),
            Field(
                "person_history",
                2 * k,
                f"person (x, y) in the person's current frame / {scale:g} m, {span}",
            ),
            Field("robot_velocity", 2, "robot (v / max_speed, w / max_turn_rate), measured"),
            Field("person_velocity", 2, "person (v / max_speed, w / max_turn_rate), measured"),
            Field("relative_heading", 1, "robot heading - person heading, / pi"),
            Field("previous_action", 2, "robot_0's previous action (clipped), in [-1, 1]"),
            Field(
                "lidar",
                config.lidar_rays,
                f"robot lidar ranges / {config.lidar_range:g} m, {ray_order(config)}",
            ),
        )
    )


def human_layout(config: EnvConfig) -> ObservationLayout:
    """human_0: its lidar, its route guidance, the robot's relative pose, its velocity."""
    n, scale = config.guidance_waypoints, config.position_scale
    return ObservationLayout(
        (
            Field(
                "lidar",
                config.lidar_rays,
                f"person lidar ranges / {config.lidar_range:g} m, {ray_order(config)}",
            ),
            Field(
                "route_guidance",
                2 * n,
                f"next {n} route points every {config.guidance_spacing:g} m: (x, y) in the "
                f"person's frame / {scale:g} m",
            ),
            Field(
                "robot_pose",
                4,
                f"robot (x / {scale:g} m, y / {scale:g} m) in the person's frame, then sin and "
                "cos of the relative heading",
            ),
            Field("velocity", 2, "person (v / max_speed, w / max_turn_rate), measured"),
        )
    )
