"""Top-down pygame rendering of a ``FollowAheadEnv``.

Every frame is drawn to an offscreen ``pygame.Surface``. ``"rgb_array"`` returns it as an
(H, W, 3) uint8 array and never touches ``pygame.display``, so it needs no display.
``"human"`` also shows it in a window at ``fps`` and returns None; without a usable display
(no video device) it warns once and keeps drawing offscreen instead of crashing.

The picture, in world metres scaled by ``scale`` px/m (y up, so flipped on screen): the arena
and its walls on a 1 m grid, static cylinders and boxes, moving cylinders (with their travel
lines), the person's route (the walked part darker) and its end, both agents' walked paths
since the reset, the front zone around the person (green while the robot is in it, yellow
while not), the robot's goal in goal mode, both agents' lidar (faint rays and hit dots, or
the dots only, or none), the agents with heading lines; and, with ``show_text``, a text
overlay (top left: the policy and seed when known, step, time, robot_0's running return and
last reward, distance, bearing, front zone, collisions), a legend of every mark (bottom
left) and a scale bar (bottom right). The colours are ``fa_marl.envs.colours``'.

``render_options`` (``FollowAheadEnv(render_options=...)``) are the ``Renderer``'s keyword
arguments: ``scale`` (px/m), ``show_lidar`` (True/"rays", "hits", False), ``show_text``,
``show_trails``, and for the overlay ``policy`` (a name) and ``seed`` (an episode driver
passes them; read again at every draw, so they may change between episodes).
"""

from __future__ import annotations

import math
import os
import warnings
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from fa_marl.config import EnvConfig  # noqa: E402
from fa_marl.envs.colours import (  # noqa: E402
    BACKGROUND,
    CANDIDATE_RAMP,
    GOAL,
    GRID,
    MOVING,
    MOVING_EDGE,
    OBSTACLE,
    OBSTACLE_EDGE,
    PERSON_COLOR,
    PERSON_EDGE,
    PERSON_HIT,
    PERSON_RAY,
    PERSON_TRAIL,
    ROBOT_COLOR,
    ROBOT_EDGE,
    ROBOT_HIT,
    ROBOT_RAY,
    ROBOT_TRAIL,
    ROUTE,
    ROUTE_END,
    ROUTE_WALKED,
    TEXT,
    TEXT_BOX,
    WALL,
    ZONE_EDGE_IN,
    ZONE_EDGE_OUT,
    ZONE_IN,
    ZONE_OUT,
    blend,
    palette_colours,
)
from fa_marl.envs.geometry import box_corners  # noqa: E402
from fa_marl.envs.reward import FRONT_ZONE_BEARING_DEG, FRONT_ZONE_DIST_TOL  # noqa: E402

RENDER_MODES = ("human", "rgb_array")
LIDAR_STYLES = (True, False, "rays", "hits")
DEFAULT_SCALE = 40.0  #: px per m (a 20 m arena -> 800 px)
SCALE_BAR_CHOICES = (0.5, 1.0, 2.0, 5.0, 10.0)  #: m; the scale bar is the shortest >= 50 px

__all__ = [
    "DEFAULT_SCALE",
    "PERSON_COLOR",
    "PERSON_TRAIL",
    "RENDER_MODES",
    "ROBOT_COLOR",
    "ROBOT_TRAIL",
    "Renderer",
    "palette_colours",
    "scale_bar_metres",
]


def scale_bar_metres(scale: float, min_px: float = 50.0) -> float:
    """The scale bar's length, m: the shortest of ``SCALE_BAR_CHOICES`` that is at least
    ``min_px`` pixels long at ``scale`` px/m (the longest choice if none is)."""
    for metres in SCALE_BAR_CHOICES:
        if metres * scale >= min_px:
            return metres
    return SCALE_BAR_CHOICES[-1]


class Renderer:
    """Draws a ``FollowAheadEnv``; ``FollowAheadEnv.render`` creates one lazily, passing the
    env's ``render_options`` as keyword arguments.

    Args:
        config: the env's config (agent radii, lidar range, best distance, action mode).
        render_mode: ``"human"`` or ``"rgb_array"``.
        fps: frames per second of the human window.
        scale: pixels per metre.
        show_lidar: the lidar of both agents: ``True`` or ``"rays"`` (faint rays, dots where
            they hit), ``"hits"`` (the dots only: much smaller GIFs), ``False`` (none).
            An attribute, may be changed later.
        show_text: draw the text overlay, the legend and the scale bar (attribute).
        show_trails: draw both agents' walked paths since the reset (attribute).
        policy: a policy name for the overlay (e.g. ``"heuristic"``); shown when given.
        seed: the episode's seed for the overlay; shown when given.

    ``policy`` and ``seed`` are read from ``env.render_options`` at every draw too (falling
    back to the values given here), so an episode driver can change them between episodes:
    ``FollowAheadEnv(config, "rgb_array", render_options={"policy": "heuristic", "seed": 3})``.

    The walked paths and the running return (robot_0's rewards summed since the reset, from
    ``env.last_rewards``) are collected by the draws themselves: both restart when the env's
    step counter is 0, and the return is shown only while every step has been drawn (a
    driver that wants fewer frames should still render each step and drop frames later,
    as ``VideoWriter(frame_skip=...)`` does).
    """

    def __init__(
        self,
        config: EnvConfig,
        render_mode: str,
        fps: float = 10,
        scale: float = DEFAULT_SCALE,
        show_lidar: bool | str = True,
        show_text: bool = True,
        show_trails: bool = True,
        policy: str | None = None,
        seed: int | None = None,
    ) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be > 0 px/m, got {scale}")
        _check_lidar_style(show_lidar)
        self.config = config
        self.render_mode = render_mode
        self.fps = float(fps)
        self.scale = float(scale)
        self.show_lidar = show_lidar
        self.show_text = show_text
        self.show_trails = show_trails
        self.policy = policy
        self.seed = seed
        self.size: tuple[int, int] | None = None  #: (width, height) px, set on the first draw
        #: The scale bar drawn: (metres, left column, row, length px); set with the background.
        self.scale_bar: tuple[float, int, int, int] | None = None
        #: robot_0's return since the reset, None when a step was not drawn.
        self.episode_return: float | None = None
        self.surface: pygame.Surface | None = None
        self._overlay: pygame.Surface | None = None
        self._background: pygame.Surface | None = None
        self._background_key = None  # what the cached background shows
        self._arena = 0.0
        self._font: pygame.font.Font | None = None
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._display_failed = False
        self._trail: list[np.ndarray] = []  # (4,) robot x, y, person x, y per drawn step
        self._trail_scenario = None
        self._last_step: int | None = None

    # -- public ---------------------------------------------------------------------------
    def world_to_pixel(self, points) -> np.ndarray:
        """World points (..., 2), m, as pixel coordinates (..., 2) (column, row), float."""
        p = np.asarray(points, dtype=float)
        out = np.empty(p.shape)
        out[..., 0] = p[..., 0] * self.scale
        out[..., 1] = (self._arena - p[..., 1]) * self.scale
        return out

    @property
    def trail(self) -> np.ndarray:
        """The walked paths collected so far, (N, 2, 2): step, agent (robot, person), x/y."""
        return np.array(self._trail, dtype=float).reshape(-1, 2, 2)

    def draw(self, env) -> np.ndarray | None:
        """Draw the env's current state: an (H, W, 3) uint8 array in ``"rgb_array"`` mode,
        None in ``"human"`` mode (shown in the window)."""
        if env.world is None or env.scenario is None:
            raise RuntimeError("nothing to draw before env.reset()")
        _check_lidar_style(self.show_lidar)
        self._prepare(env.scenario)
        self._track(env)
        surface = self.surface
        surface.blit(self._background, (0, 0))
        self._draw_dynamic(env)
        if self.render_mode == "rgb_array":
            # Row-major RGB bytes: the same as np.transpose(surfarray.array3d(s), (1, 0, 2)),
            # without the slow strided copy.
            data = bytearray(pygame.image.tobytes(surface, "RGB"))
            return np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], 3)
        self._show()
        return None

    def close(self) -> None:
        """Close the window (human mode) and drop the surfaces and the collected paths."""
        if self._window is not None:
            pygame.display.quit()
            self._window = None
        self._clock = None
        self.surface = self._overlay = self._background = None
        self._background_key = None
        self.size = None
        self.scale_bar = None
        self._trail = []
        self._trail_scenario = self._last_step = None
        self.episode_return = None

    # -- setup ----------------------------------------------------------------------------
    def _prepare(self, scenario) -> None:
        """(Re)build the surfaces and the static background when what it shows changes."""
        lidar = "hits" if self.show_lidar == "hits" else bool(self.show_lidar)
        key = (scenario, self.show_text, lidar, bool(self.show_trails))
        old = self._background_key
        if old is not None and old[0] is scenario and old[1:] == key[1:]:
            return
        self._arena = float(scenario.arena_size)
        side = max(1, int(round(self._arena * self.scale)))
        if self.size != (side, side):
            self.size = (side, side)
            self.surface = pygame.Surface(self.size)
            self._overlay = pygame.Surface(self.size, pygame.SRCALPHA)
            if self._window is not None:
                self._window = pygame.display.set_mode(self.size)
        self._background = self._draw_background(scenario)
        self._background_key = key

    def _track(self, env) -> None:
        """Extend the walked paths and the running return by the env's new step, if any."""
        steps = int(env.steps)
        restart = (
            steps == 0
            or self._trail_scenario is not env.scenario
            or self._last_step is None
            or steps < self._last_step
        )
        if restart:
            self._trail = []
            self._trail_scenario = env.scenario
            self.episode_return = 0.0 if steps == 0 else None
        elif steps == self._last_step:
            return  # the same step drawn again
        elif steps == self._last_step + 1 and self.episode_return is not None:
            self.episode_return += float(env.last_rewards.get("robot_0", 0.0))
        else:
            self.episode_return = None  # a step was not drawn: its reward is unknown
        self._last_step = steps
        poses = np.asarray(env.world.poses(), dtype=float)
        self._trail.append(poses[:2, :2].ravel())

    def _font_obj(self) -> pygame.font.Font:
        if self._font is None:
            if not pygame.font.get_init():
                pygame.font.init()
            self._font = pygame.font.Font(None, max(12, int(round(0.5 * self.scale))))
        return self._font

    def _px(self, points) -> list[tuple[int, int]]:
        """World points (N, 2) as a list of integer pixel tuples."""
        return [tuple(p) for p in np.rint(self.world_to_pixel(points)).astype(int).tolist()]

    def _len(self, metres: float, minimum: int = 1) -> int:
        return max(minimum, int(round(metres * self.scale)))

    # -- static layer ---------------------------------------------------------------------
    def _draw_background(self, scenario) -> pygame.Surface:
        bg = pygame.Surface(self.size)
        bg.fill(BACKGROUND)
        w, h = self.size
        for i in range(1, int(math.ceil(self._arena))):  # 1 m grid
            x = int(round(i * self.scale))
            pygame.draw.line(bg, GRID, (x, 0), (x, h))
            pygame.draw.line(bg, GRID, (0, h - x), (w, h - x))
        # Static obstacles.
        for x, y, r in np.asarray(scenario.circles).reshape(-1, 3):
            centre = self._px([[x, y]])[0]
            pygame.draw.circle(bg, OBSTACLE, centre, self._len(r))
            pygame.draw.circle(bg, OBSTACLE_EDGE, centre, self._len(r), width=2)
        for box in np.asarray(scenario.boxes).reshape(-1, 5):
            corners = self._px(box_corners(*box))
            pygame.draw.polygon(bg, OBSTACLE, corners)
            pygame.draw.polygon(bg, OBSTACLE_EDGE, corners, width=2)
        # Moving obstacles' travel lines (their bodies are drawn per frame).
        for cx, cy, _r, amp, direction, _omega in np.asarray(scenario.moving).reshape(-1, 6):
            d = amp * np.array([math.cos(direction), math.sin(direction)])
            ends = self._px([[cx - d[0], cy - d[1]], [cx + d[0], cy + d[1]]])
            pygame.draw.line(bg, MOVING, ends[0], ends[1], 1)
        # The route, its end marked.
        route = np.asarray(scenario.route)
        if len(route) >= 2:
            pygame.draw.lines(bg, ROUTE, False, self._px(route), self._len(0.08, 2))
        if len(route):
            end = self._px(route[-1:])[0]
            pygame.draw.circle(bg, ROUTE_END, end, self._len(0.18, 3), width=2)
            pygame.draw.circle(bg, ROUTE_END, end, self._len(0.05, 1))
        # Walls: the arena's border.
        pygame.draw.rect(bg, WALL, bg.get_rect(), self._len(0.1, 3))
        self.scale_bar = None
        if self.show_text:
            self._draw_legend(bg, has_moving=len(scenario.moving) > 0)
            self._draw_scale_bar(bg)
        return bg

    def _legend_entries(self, has_moving: bool) -> list[tuple[str, str, tuple, tuple]]:
        """(label, swatch kind, colour, second colour) of every mark the frames show."""
        on_panel = blend(TEXT_BOX, BACKGROUND)
        entries = [("robot", "disc", ROBOT_COLOR, ROBOT_EDGE)]
        if self.show_trails:
            entries.append(("robot path", "line", ROBOT_TRAIL, ROBOT_TRAIL))
        entries.append(("person", "disc", PERSON_COLOR, PERSON_EDGE))
        if self.show_trails:
            entries.append(("person path", "line", PERSON_TRAIL, PERSON_TRAIL))
        entries += [
            ("route ahead / walked", "lines", ROUTE, ROUTE_WALKED),
            ("route end", "ring", ROUTE_END, ROUTE_END),
        ]
        if self.config.robot_action == "goal":
            entries.append(("robot goal", "cross", GOAL, GOAL))
        entries.append(("front zone: robot in / out", "zone", ZONE_IN, ZONE_OUT))
        if self.show_lidar == "hits":
            hit = blend(ROBOT_HIT, on_panel)
            entries.append(("lidar hits", "dots", hit, hit))
        elif self.show_lidar:
            entries.append(
                ("lidar rays, hits", "rays", blend(ROBOT_RAY, on_panel), blend(ROBOT_HIT, on_panel))
            )
        entries.append(("obstacle", "rect", OBSTACLE, OBSTACLE_EDGE))
        if has_moving:
            entries.append(("moving obstacle, track", "disc", MOVING, MOVING_EDGE))
        entries.append(("wall", "wall", WALL, WALL))
        return entries

    def _draw_legend(self, bg: pygame.Surface, has_moving: bool) -> None:
        """A key to every mark, bottom left (part of the cached background)."""
        font = self._font_obj()
        line_h = font.get_linesize()
        swatch = max(8, int(line_h * 0.7))
        entries = self._legend_entries(has_moving)
        labels = [font.render(e[0], True, TEXT) for e in entries]
        pad = 6
        width = 3 * pad + swatch + max(t.get_width() for t in labels)
        height = 2 * pad + line_h * len(entries)
        box = pygame.Surface((width, height), pygame.SRCALPHA)
        box.fill(TEXT_BOX)
        for i, ((_, kind, fill, edge), label) in enumerate(zip(entries, labels)):
            cy = pad + i * line_h + line_h // 2
            cx = pad + swatch // 2
            _draw_swatch(box, kind, fill, edge, cx, cy, swatch // 2)
            label_y = pad + i * line_h + (line_h - label.get_height()) // 2
            box.blit(label, (2 * pad + swatch, label_y))
        margin = self._len(0.1, 3) + 4
        bg.blit(box, (margin, bg.get_height() - margin - height))

    def _draw_scale_bar(self, bg: pygame.Surface) -> None:
        """A bar of ``scale_bar_metres(scale)`` metres, bottom right (cached background)."""
        metres = scale_bar_metres(self.scale)
        length = int(round(metres * self.scale))
        font = self._font_obj()
        label = font.render(f"{metres:g} m   (grid 1 m)", True, TEXT)
        pad = 6
        tick = max(4, font.get_linesize() // 3)
        width = 2 * pad + max(length, label.get_width())
        height = 2 * pad + label.get_height() + 2 + 2 * tick + 1
        box = pygame.Surface((width, height), pygame.SRCALPHA)
        box.fill(TEXT_BOX)
        box.blit(label, (width - pad - label.get_width(), pad))
        x0 = width - pad - length
        row = pad + label.get_height() + 2 + tick
        pygame.draw.rect(box, TEXT, pygame.Rect(x0, row - 1, length, 3))
        for x in (x0, x0 + length - 2):  # end ticks, inside the bar's span
            pygame.draw.rect(box, TEXT, pygame.Rect(x, row - tick, 2, 2 * tick + 1))
        margin = self._len(0.1, 3) + 4
        left, top = bg.get_width() - margin - width, bg.get_height() - margin - height
        bg.blit(box, (left, top))
        self.scale_bar = (metres, left + x0, top + row, length)

    # -- dynamic layer --------------------------------------------------------------------
    def _draw_dynamic(self, env) -> None:
        surface, overlay = self.surface, self._overlay
        cfg = self.config
        poses = np.asarray(env.world.poses(), dtype=float)
        robot, person = poses[0], poses[1]
        info = env.last_info
        route = np.asarray(env.scenario.route)

        # The walked part of the route.
        walked = _walked_index(env, route)
        if walked >= 1:
            pygame.draw.lines(
                surface, ROUTE_WALKED, False, self._px(route[: walked + 1]), self._len(0.08, 2)
            )

        # The agents' walked paths since the reset.
        if self.show_trails and len(self._trail) >= 2:
            trail = self.trail
            width = self._len(0.05, 2)
            pygame.draw.lines(surface, PERSON_TRAIL, False, self._px(trail[:, 1]), width)
            pygame.draw.lines(surface, ROBOT_TRAIL, False, self._px(trail[:, 0]), width)

        # Lidar rays, faint, on a translucent layer (pygame.draw does not blend, so each
        # translucent layer is drawn on its own surface and blitted).
        ranges = getattr(env, "lidar_ranges", None)
        if self.show_lidar and ranges is not None:
            rays_too = self.show_lidar != "hits"
            angles = np.asarray(env.ray_angles, dtype=float)
            rays = []  # (origin, ends (R, 2) px, hit mask, ray colour, hit colour) per agent
            for agent, (pose, colour, hit_colour) in enumerate(
                ((robot, ROBOT_RAY, ROBOT_HIT), (person, PERSON_RAY, PERSON_HIT))
            ):
                r = np.asarray(ranges[agent], dtype=float)
                a = pose[2] + angles
                ends = pose[:2] + r[:, None] * np.column_stack((np.cos(a), np.sin(a)))
                hit = r < cfg.lidar_range - 1e-6
                if not rays_too:
                    ends = ends[hit]
                    hit = hit[hit]
                rays.append((pose[:2], ends, hit, colour, hit_colour))
            # Only the rays' bounding box of the layer is cleared and blitted.
            points = np.concatenate([e for _, e, *_ in rays] + [poses[:, :2]])
            points = np.rint(self.world_to_pixel(points))
            lo = np.maximum(points.min(0).astype(int) - 3, 0)
            hi = np.minimum(points.max(0).astype(int) + 4, self.size)
            area = pygame.Rect(int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
            overlay.fill((0, 0, 0, 0), area)
            for origin, ends, hit, colour, hit_colour in rays:
                start = self._px(origin[None])[0]
                for end, is_hit in zip(self._px(ends), hit.tolist()):
                    if rays_too:
                        pygame.draw.line(overlay, colour, start, end, 1)
                    if is_hit:
                        pygame.draw.circle(overlay, hit_colour, end, 2)
            surface.blit(overlay, area.topleft, area)

        # The front zone, translucent, on a small layer of its own.
        in_zone = bool(info.get("in_front_zone", 0.0))
        zone = np.rint(self.world_to_pixel(_front_zone_polygon(person, cfg.best_distance)))
        lo = zone.min(0).astype(int) - 1
        extent = zone.max(0).astype(int) - lo + 2
        layer = pygame.Surface((int(extent[0]), int(extent[1])), pygame.SRCALPHA)
        local = [tuple(p) for p in (zone - lo).astype(int).tolist()]
        pygame.draw.polygon(layer, ZONE_IN if in_zone else ZONE_OUT, local)
        pygame.draw.polygon(layer, ZONE_EDGE_IN if in_zone else ZONE_EDGE_OUT, local, width=1)
        surface.blit(layer, (int(lo[0]), int(lo[1])))

        # Moving obstacles.
        moving = np.asarray(env.world.moving_circles(), dtype=float).reshape(-1, 3)
        for x, y, r in moving:
            centre = self._px([[x, y]])[0]
            pygame.draw.circle(surface, MOVING, centre, self._len(r))
            pygame.draw.circle(surface, MOVING_EDGE, centre, self._len(r), width=2)

        # A planner's candidate goals, shaded by value (``env.annotations``).
        candidates = getattr(env, "annotations", {}).get("goal_candidates")
        if candidates is not None:
            candidates = np.asarray(candidates, dtype=float).reshape(-1, 3)
            ramp = len(CANDIDATE_RAMP) - 1
            radius = self._len(0.06, 2)
            for (x, y), value in zip(self._px(candidates[:, :2]), candidates[:, 2]):
                shade = CANDIDATE_RAMP[int(round(min(max(value, 0.0), 1.0) * ramp))]
                pygame.draw.circle(surface, shade, (x, y), radius)

        # The robot's goal (goal mode).
        goal = getattr(env, "robot_goal_world", None)
        if goal is not None:
            gx, gy = self._px(np.asarray(goal, dtype=float)[None, :2])[0]
            k = self._len(0.15, 3)
            pygame.draw.line(surface, GOAL, (gx - k, gy - k), (gx + k, gy + k), 2)
            pygame.draw.line(surface, GOAL, (gx - k, gy + k), (gx + k, gy - k), 2)
            rx, ry = self._px(robot[None, :2])[0]
            _dashed_line(surface, GOAL, (rx, ry), (gx, gy), self._len(0.12, 3))

        # The agents.
        for pose, radius, fill, edge in (
            (person, cfg.person.radius, PERSON_COLOR, PERSON_EDGE),
            (robot, cfg.robot.radius, ROBOT_COLOR, ROBOT_EDGE),
        ):
            centre = self._px(pose[None, :2])[0]
            rad = self._len(radius, 3)
            pygame.draw.circle(surface, fill, centre, rad)
            pygame.draw.circle(surface, edge, centre, rad, width=2)
            reach = radius + 0.3  # the heading line sticks out 0.3 m
            tip = pose[:2] + reach * np.array([math.cos(pose[2]), math.sin(pose[2])])
            pygame.draw.line(surface, edge, centre, self._px(tip[None])[0], 3)

        if self.show_text:
            self._draw_text(env, info)

    def _text_lines(self, env, info: dict[str, Any]) -> list[str]:
        options = getattr(env, "render_options", None) or {}
        policy = options.get("policy", self.policy)
        seed = options.get("seed", self.seed)
        lines = []
        head = [f"policy {policy}"] if policy is not None else []
        head += [f"seed {seed}"] if seed is not None else []
        if head:
            lines.append("   ".join(head))
        steps = int(getattr(env, "steps", info.get("step", 0)))
        lines.append(f"step {steps}   t = {steps * self.config.dt:.1f} s")
        ret = "-" if self.episode_return is None else f"{self.episode_return:+.2f}"
        reward = env.last_rewards.get("robot_0") if steps > 0 else None
        lines.append(f"return {ret}   reward " + ("-" if reward is None else f"{reward:+.2f}"))
        if "distance" in info:
            bearing = info.get("bearing_deg", 0.0)
            lines.append(f"distance {info['distance']:.2f} m   bearing {bearing:+.0f} deg")
            zone = "yes" if info.get("in_front_zone", 0.0) else "no"
            lines.append(f"in front zone: {zone}")
            flags = [
                name
                for key, name in (
                    ("person_collision", "PERSON COLLISION"),
                    ("robot_obstacle_collision", "OBSTACLE COLLISION"),
                    ("lost", "LOST"),
                )
                if info.get(key, 0.0)
            ]
            if flags:
                lines.append(", ".join(flags))
        return lines

    def _draw_text(self, env, info: dict[str, Any]) -> None:
        font = self._font_obj()
        rendered = [font.render(line, True, TEXT) for line in self._text_lines(env, info)]
        pad = 6
        width = max(t.get_width() for t in rendered) + 2 * pad
        line_h = font.get_linesize()
        height = line_h * len(rendered) + 2 * pad
        box = pygame.Surface((width, height), pygame.SRCALPHA)
        box.fill(TEXT_BOX)
        for i, text in enumerate(rendered):
            box.blit(text, (pad, pad + i * line_h))
        margin = self._len(0.1, 3) + 4
        self.surface.blit(box, (margin, margin))

    # -- human window ---------------------------------------------------------------------
    def _show(self) -> None:
        if self._display_failed:
            return
        if self._window is None:
            try:
                pygame.display.init()
                self._window = pygame.display.set_mode(self.size)
                pygame.display.set_caption("fa-marl follow-ahead")
                self._clock = pygame.time.Clock()
            except pygame.error as err:
                self._display_failed = True
                warnings.warn(
                    f"render_mode='human' but no display is available ({err}); "
                    "drawing offscreen only. Use render_mode='rgb_array' to get frames.",
                    RuntimeWarning,
                    stacklevel=3,
                )
                return
        pygame.event.pump()  # keep the window responsive
        self._window.blit(self.surface, (0, 0))
        pygame.display.flip()
        if self.fps > 0:
            self._clock.tick(self.fps)


def _walked_index(env, route: np.ndarray) -> int:
    """Index of the last walked route point."""
    return int(min(max(env.route_index, 0), len(route) - 1))


def _front_zone_polygon(person: np.ndarray, best: float, n_arc: int = 16) -> np.ndarray:
    """The front zone (an annular sector around the person's heading) as world points (2n, 2)."""
    half = math.radians(FRONT_ZONE_BEARING_DEG)
    a = person[2] + np.linspace(-half, half, n_arc)
    r_in, r_out = max(best - FRONT_ZONE_DIST_TOL, 0.0), best + FRONT_ZONE_DIST_TOL
    unit = np.column_stack((np.cos(a), np.sin(a)))
    return np.concatenate((person[:2] + r_out * unit, person[:2] + r_in * unit[::-1]))


def _check_lidar_style(style) -> None:
    if not any(style is s or (isinstance(style, str) and style == s) for s in LIDAR_STYLES):
        raise ValueError(f"show_lidar must be one of {LIDAR_STYLES}, got {style!r}")


def _draw_swatch(box, kind: str, fill, edge, cx: int, cy: int, half: int) -> None:
    """One legend swatch centred on (cx, cy), ``half`` px from centre to side."""
    if kind == "disc":
        pygame.draw.circle(box, fill, (cx, cy), half)
        pygame.draw.circle(box, edge, (cx, cy), half, width=1)
    elif kind == "ring":
        pygame.draw.circle(box, fill, (cx, cy), half, width=2)
        pygame.draw.circle(box, fill, (cx, cy), max(1, half // 4))
    elif kind == "cross":
        pygame.draw.line(box, fill, (cx - half, cy - half), (cx + half, cy + half), 2)
        pygame.draw.line(box, fill, (cx - half, cy + half), (cx + half, cy - half), 2)
    elif kind == "rect":
        rect = pygame.Rect(cx - half, cy - half, 2 * half, 2 * half)
        pygame.draw.rect(box, fill, rect)
        pygame.draw.rect(box, edge, rect, 1)
    elif kind == "zone":  # the front zone's two looks side by side, fill and edge
        panel = blend(TEXT_BOX, BACKGROUND)
        for x, zone_fill, zone_edge in (
            (cx - half, ZONE_IN, ZONE_EDGE_IN),
            (cx, ZONE_OUT, ZONE_EDGE_OUT),
        ):
            rect = pygame.Rect(x, cy - half, half, 2 * half)
            pygame.draw.rect(box, blend(zone_fill, panel), rect)
            pygame.draw.rect(box, blend(zone_edge, panel), rect, 1)
    elif kind == "lines":  # two colours one above the other
        pygame.draw.line(box, fill, (cx - half, cy - 2), (cx + half, cy - 2), 3)
        pygame.draw.line(box, edge, (cx - half, cy + 2), (cx + half, cy + 2), 3)
    elif kind == "rays":  # a small fan ending in hit dots
        for dy in (-half, 0, half):
            pygame.draw.line(box, fill, (cx - half, cy), (cx + half, cy + dy), 1)
            pygame.draw.circle(box, edge, (cx + half, cy + dy), 2)
    elif kind == "dots":
        for dy in (-half, 0, half):
            pygame.draw.circle(box, edge, (cx + half // 2, cy + dy), 2)
    elif kind == "wall":
        pygame.draw.line(box, fill, (cx - half, cy), (cx + half, cy), 4)
    else:  # "line"
        pygame.draw.line(box, fill, (cx - half, cy), (cx + half, cy), 3)


def _dashed_line(surface, colour, start, end, dash: int) -> None:
    x0, y0 = start
    x1, y1 = end
    length = math.hypot(x1 - x0, y1 - y0)
    if length < 1:
        return
    n = max(1, int(length // dash))
    for i in range(0, n, 2):
        t0, t1 = i / n, min((i + 1) / n, 1.0)
        pygame.draw.line(
            surface,
            colour,
            (x0 + (x1 - x0) * t0, y0 + (y1 - y0) * t0),
            (x0 + (x1 - x0) * t1, y0 + (y1 - y0) * t1),
            1,
        )
