"""Top-down pygame rendering of a ``FollowAheadEnv``.

Every frame is drawn to an offscreen ``pygame.Surface``. ``"rgb_array"`` returns it as an
(H, W, 3) uint8 array and never touches ``pygame.display``, so it needs no display.
``"human"`` also shows it in a window at ``fps`` and returns None; without a usable display
(no video device) it warns once and keeps drawing offscreen instead of crashing.

The picture, in world metres scaled by ``scale`` px/m (y up, so flipped on screen): the arena
and its walls, static cylinders and boxes, moving cylinders (with their travel lines), the
person's route (the walked part darker), the front zone around the person (green while the
robot is in it), the robot's goal in goal mode, both agents' lidar rays (faint, optional),
the agents with heading lines, and a text overlay of the step's numbers.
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
from fa_marl.envs.geometry import box_corners  # noqa: E402

RENDER_MODES = ("human", "rgb_array")
DEFAULT_SCALE = 40.0  #: px per m (a 20 m arena -> 800 px)

BACKGROUND = (246, 246, 242)
GRID = (232, 232, 226)
WALL = (60, 60, 66)
OBSTACLE = (120, 124, 134)
OBSTACLE_EDGE = (70, 72, 80)
MOVING = (150, 90, 170)
MOVING_EDGE = (95, 50, 115)
ROUTE = (200, 200, 196)
ROUTE_WALKED = (225, 150, 100)
ROUTE_END = (200, 70, 40)
ROBOT_COLOR = (30, 110, 230)  #: the robot's fill; tests look for it
ROBOT_EDGE = (10, 50, 120)
PERSON_COLOR = (235, 120, 40)  #: the person's fill
PERSON_EDGE = (130, 55, 10)
GOAL = (20, 150, 200)
ZONE_IN = (40, 180, 80, 90)  #: front zone (RGBA) while the robot is inside it
ZONE_OUT = (230, 180, 40, 80)  #: ... and while it is not
ZONE_EDGE_IN = (30, 140, 60, 200)
ZONE_EDGE_OUT = (190, 140, 20, 200)
ROBOT_RAY = (30, 110, 230, 35)
PERSON_RAY = (235, 120, 40, 35)
TEXT = (25, 25, 30)
TEXT_BOX = (255, 255, 255, 200)


_SOLID = (
    BACKGROUND, GRID, WALL, OBSTACLE, OBSTACLE_EDGE, MOVING, MOVING_EDGE, ROUTE, ROUTE_WALKED,
    ROUTE_END, ROBOT_COLOR, ROBOT_EDGE, PERSON_COLOR, PERSON_EDGE, GOAL, TEXT,
)  # fmt: skip
_TRANSLUCENT = (ZONE_IN, ZONE_OUT, ZONE_EDGE_IN, ZONE_EDGE_OUT, ROBOT_RAY, PERSON_RAY, TEXT_BOX)


def palette_colours() -> np.ndarray:
    """The colours the renderer paints (K, 3) uint8: the solid ones, and the translucent ones
    blended over the background and the grid (video.py seeds GIF palettes with them)."""
    out = list(_SOLID)
    bases = [BACKGROUND, GRID]
    bases += [_blend(ray, base) for ray in (ROBOT_RAY, PERSON_RAY) for base in bases]
    for colour in _TRANSLUCENT:
        out.extend(_blend(colour, base) for base in bases)
    return np.unique(np.array(out, dtype=np.uint8), axis=0)


def _blend(rgba: tuple[int, ...], base: tuple[int, ...]) -> tuple[int, ...]:
    t = rgba[3] / 255.0
    return tuple(round(t * c + (1 - t) * k) for c, k in zip(rgba[:3], base))


class Renderer:
    """Draws a ``FollowAheadEnv``; ``FollowAheadEnv.render`` creates one lazily.

    Args:
        config: the env's config (agent radii, lidar range, best distance).
        render_mode: ``"human"`` or ``"rgb_array"``.
        fps: frames per second of the human window.
        scale: pixels per metre.
        show_lidar: draw both agents' lidar rays (attribute, may be toggled later).
        show_text: draw the text overlay (attribute).
    """

    def __init__(
        self,
        config: EnvConfig,
        render_mode: str,
        fps: float = 10,
        scale: float = DEFAULT_SCALE,
        show_lidar: bool = True,
        show_text: bool = True,
    ) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be > 0 px/m, got {scale}")
        self.config = config
        self.render_mode = render_mode
        self.fps = float(fps)
        self.scale = float(scale)
        self.show_lidar = show_lidar
        self.show_text = show_text
        self.size: tuple[int, int] | None = None  #: (width, height) px, set on the first draw
        self.surface: pygame.Surface | None = None
        self._overlay: pygame.Surface | None = None
        self._background: pygame.Surface | None = None
        self._background_key = None  # (Scenario, show_text) that the cached background shows
        self._arena = 0.0
        self._font: pygame.font.Font | None = None
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._display_failed = False

    # -- public ---------------------------------------------------------------------------
    def world_to_pixel(self, points) -> np.ndarray:
        """World points (..., 2), m, as pixel coordinates (..., 2) (column, row), float."""
        p = np.asarray(points, dtype=float)
        out = np.empty(p.shape)
        out[..., 0] = p[..., 0] * self.scale
        out[..., 1] = (self._arena - p[..., 1]) * self.scale
        return out

    def draw(self, env) -> np.ndarray | None:
        """Draw the env's current state: an (H, W, 3) uint8 array in ``"rgb_array"`` mode,
        None in ``"human"`` mode (shown in the window)."""
        if env.world is None or env.scenario is None:
            raise RuntimeError("nothing to draw before env.reset()")
        self._prepare(env.scenario)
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
        """Close the window (human mode) and drop the surfaces."""
        if self._window is not None:
            pygame.display.quit()
            self._window = None
        self._clock = None
        self.surface = self._overlay = self._background = None
        self._background_key = None
        self.size = None

    # -- setup ----------------------------------------------------------------------------
    def _prepare(self, scenario) -> None:
        """(Re)build the surfaces and the static background when the scenario changes."""
        key = self._background_key
        if key is not None and key[0] is scenario and key[1] == self.show_text:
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
        self._background_key = (scenario, self.show_text)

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
        if self.show_text:
            self._draw_legend(bg, has_moving=len(scenario.moving) > 0)
        return bg

    def _draw_legend(self, bg: pygame.Surface, has_moving: bool) -> None:
        """A key to the colours, bottom left (part of the cached background)."""
        font = self._font_obj()
        line_h = font.get_linesize()
        swatch = max(8, int(line_h * 0.7))
        entries = [
            ("robot", "disc", ROBOT_COLOR, ROBOT_EDGE),
            ("person", "disc", PERSON_COLOR, PERSON_EDGE),
            ("robot goal", "cross", GOAL, GOAL),
            ("front zone", "rect", ZONE_IN[:3], ZONE_EDGE_IN[:3]),
            ("route (walked)", "line", ROUTE, ROUTE_WALKED),
            ("obstacle", "rect", OBSTACLE, OBSTACLE_EDGE),
        ]
        if has_moving:
            entries.append(("moving obstacle", "disc", MOVING, MOVING_EDGE))
        labels = [font.render(e[0], True, TEXT) for e in entries]
        pad = 6
        width = 3 * pad + swatch + max(t.get_width() for t in labels)
        height = 2 * pad + line_h * len(entries)
        box = pygame.Surface((width, height), pygame.SRCALPHA)
        box.fill(TEXT_BOX)
        for i, ((_, kind, fill, edge), label) in enumerate(zip(entries, labels)):
            cy = pad + i * line_h + line_h // 2
            cx = pad + swatch // 2
            half = swatch // 2
            if kind == "disc":
                pygame.draw.circle(box, fill, (cx, cy), half)
                pygame.draw.circle(box, edge, (cx, cy), half, width=1)
            elif kind == "cross":
                pygame.draw.line(box, fill, (cx - half, cy - half), (cx + half, cy + half), 2)
                pygame.draw.line(box, fill, (cx - half, cy + half), (cx + half, cy - half), 2)
            elif kind == "rect":
                rect = pygame.Rect(cx - half, cy - half, swatch, swatch)
                pygame.draw.rect(box, fill, rect)
                pygame.draw.rect(box, edge, rect, 1)
            else:
                pygame.draw.line(box, fill, (cx - half, cy - 2), (cx + half, cy - 2), 3)
                pygame.draw.line(box, edge, (cx - half, cy + 2), (cx + half, cy + 2), 3)
            label_y = pad + i * line_h + (line_h - label.get_height()) // 2
            box.blit(label, (2 * pad + swatch, label_y))
        margin = self._len(0.1, 3) + 4
        bg.blit(box, (margin, bg.get_height() - margin - height))

    # -- dynamic layer --------------------------------------------------------------------
    def _draw_dynamic(self, env) -> None:
        surface, overlay = self.surface, self._overlay
        cfg = self.config
        poses = np.asarray(env.world.poses(), dtype=float)
        robot, person = poses[0], poses[1]
        info = env.last_info
        route = np.asarray(env.scenario.route)

        # The walked part of the route.
        walked = _walked_index(env, route, info)
        if walked >= 1:
            pygame.draw.lines(
                surface, ROUTE_WALKED, False, self._px(route[: walked + 1]), self._len(0.08, 2)
            )

        # Lidar rays, faint, on a translucent layer (pygame.draw does not blend, so each
        # translucent layer is drawn on its own surface and blitted).
        ranges = getattr(env, "lidar_ranges", None)
        if self.show_lidar and ranges is not None:
            angles = np.asarray(env.ray_angles, dtype=float)
            rays = []  # (origin, ends (R, 2) px, hit mask, colour) per agent
            for agent, (pose, colour) in enumerate(((robot, ROBOT_RAY), (person, PERSON_RAY))):
                r = np.asarray(ranges[agent], dtype=float)
                a = pose[2] + angles
                ends = pose[:2] + r[:, None] * np.column_stack((np.cos(a), np.sin(a)))
                hit = r < cfg.lidar_range - 1e-6
                rays.append((pose[:2], ends, hit, colour))
            # Only the rays' bounding box of the layer is cleared and blitted.
            points = np.concatenate([e for _, e, _, _ in rays] + [poses[:, :2]])
            points = np.rint(self.world_to_pixel(points))
            lo = np.maximum(points.min(0).astype(int) - 3, 0)
            hi = np.minimum(points.max(0).astype(int) + 4, self.size)
            area = pygame.Rect(int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
            overlay.fill((0, 0, 0, 0), area)
            for origin, ends, hit, colour in rays:
                start = self._px(origin[None])[0]
                hit_colour = colour[:3] + (160,)
                for end, is_hit in zip(self._px(ends), hit.tolist()):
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

    def _draw_text(self, env, info: dict[str, Any]) -> None:
        steps = int(getattr(env, "steps", info.get("step", 0)))
        lines = [f"step {steps}   t = {steps * self.config.dt:.1f} s"]
        if "distance" in info:
            bearing = info.get("bearing_deg", 0.0)
            lines.append(f"distance {info['distance']:.2f} m   bearing {bearing:+.0f} deg")
            zone = "yes" if info.get("in_front_zone", 0.0) else "no"
            reward = env.last_rewards.get("robot_0") if steps > 0 else None
            reward_text = "   reward -" if reward is None else f"   reward {reward:+.2f}"
            lines.append(f"in front zone: {zone}{reward_text}")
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
        font = self._font_obj()
        rendered = [font.render(line, True, TEXT) for line in lines]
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


def _walked_index(env, route: np.ndarray, info: dict[str, Any]) -> int:
    """Index of the last walked route point."""
    return int(min(max(env.route_index, 0), len(route) - 1))


def _front_zone_polygon(person: np.ndarray, best: float, n_arc: int = 16) -> np.ndarray:
    """The front zone (an annular sector around the person's heading) as world points (2n, 2)."""
    from fa_marl.evaluation.metrics import FRONT_ZONE_BEARING_DEG, FRONT_ZONE_DIST_TOL

    half = math.radians(FRONT_ZONE_BEARING_DEG)
    a = person[2] + np.linspace(-half, half, n_arc)
    r_in, r_out = max(best - FRONT_ZONE_DIST_TOL, 0.0), best + FRONT_ZONE_DIST_TOL
    unit = np.column_stack((np.cos(a), np.sin(a)))
    return np.concatenate((person[:2] + r_out * unit, person[:2] + r_in * unit[::-1]))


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
