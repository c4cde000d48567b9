"""The one colour scheme of the renderer, the GIF palette and the evaluation plots.

Colours are 8-bit RGB tuples (RGBA for the translucent ones). ``fa_marl.envs.render`` paints
with them, ``fa_marl.envs.video`` builds its fixed GIF palette from ``palette_colours()`` and
``fa_marl.evaluation.plots`` draws the same marks in the same colours (``mpl()`` converts to
matplotlib's 0-1 floats). No pygame here, so the plots do not import it.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = (246, 246, 242)
GRID = (232, 232, 226)
WALL = (60, 60, 66)
OBSTACLE = (120, 124, 134)
OBSTACLE_EDGE = (70, 72, 80)
MOVING = (150, 90, 170)
MOVING_EDGE = (95, 50, 115)
ROUTE = (200, 200, 196)  #: the person's route ahead
ROUTE_WALKED = (150, 150, 146)  #: ... and the part already walked
ROUTE_END = (200, 70, 40)
ROBOT_COLOR = (30, 110, 230)  #: the robot's fill; tests look for it
ROBOT_EDGE = (10, 50, 120)
ROBOT_TRAIL = (95, 150, 235)  #: the robot's walked path (a lighter tint of its fill)
PERSON_COLOR = (235, 120, 40)  #: the person's fill
PERSON_EDGE = (130, 55, 10)
PERSON_TRAIL = (240, 160, 100)  #: the person's walked path
GOAL = (20, 150, 200)
#: a planner's candidate goals, from the lowest to the highest value (``goal_candidates``)
CANDIDATE_RAMP = ((190, 190, 185), (200, 170, 90), (120, 175, 70), (20, 130, 50))
TEXT = (25, 25, 30)
WHITE = (255, 255, 255)

ZONE_IN = (40, 180, 80, 90)  #: front zone (RGBA) while the robot is inside it
ZONE_OUT = (230, 180, 40, 80)  #: ... and while it is not
ZONE_EDGE_IN = (30, 140, 60, 200)
ZONE_EDGE_OUT = (190, 140, 20, 200)
ROBOT_RAY = (30, 110, 230, 35)  #: lidar rays
PERSON_RAY = (235, 120, 40, 35)
ROBOT_HIT = (30, 110, 230, 160)  #: lidar hit points
PERSON_HIT = (235, 120, 40, 160)
TEXT_BOX = (255, 255, 255, 200)  #: the panels behind text (overlay, legend, scale bar)

SOLID = (
    BACKGROUND, GRID, WALL, OBSTACLE, OBSTACLE_EDGE, MOVING, MOVING_EDGE, ROUTE, ROUTE_WALKED,
    ROUTE_END, ROBOT_COLOR, ROBOT_EDGE, ROBOT_TRAIL, PERSON_COLOR, PERSON_EDGE, PERSON_TRAIL,
    GOAL, TEXT, WHITE, *CANDIDATE_RAMP,
)  # fmt: skip
TRANSLUCENT = (
    ZONE_IN, ZONE_OUT, ZONE_EDGE_IN, ZONE_EDGE_OUT, ROBOT_RAY, PERSON_RAY, ROBOT_HIT, PERSON_HIT,
    TEXT_BOX,
)  # fmt: skip
#: What translucent marks are commonly drawn over.
_BASES = (BACKGROUND, GRID, ROUTE, ROUTE_WALKED, ROBOT_TRAIL, PERSON_TRAIL, OBSTACLE, MOVING)


def blend(rgba: tuple[int, ...], base: tuple[int, ...]) -> tuple[int, ...]:
    """``rgba`` drawn over the opaque colour ``base`` (alpha compositing), RGB."""
    t = rgba[3] / 255.0
    return tuple(round(t * c + (1 - t) * k) for c, k in zip(rgba[:3], base[:3]))


def palette_colours() -> np.ndarray:
    """The colours the renderer paints, (K, 3) uint8 with K < 256: the solid ones, the
    translucent ones blended over what they are usually drawn on (rays over rays too), and
    a few shades of antialiased text. ``fa_marl.envs.video`` writes GIFs with this palette."""
    out = list(SOLID)
    bases = list(_BASES)
    bases += [blend(ray, base) for ray in (ROBOT_RAY, PERSON_RAY) for base in _BASES[:2]]
    for colour in TRANSLUCENT:
        out.extend(blend(colour, base) for base in bases)
    # Text is antialiased: a ramp from TEXT to its panel (over the background).
    panel = blend(TEXT_BOX, BACKGROUND)
    out.extend(blend((*TEXT, round(255 * k / 6)), panel) for k in (3,))
    colours = np.unique(np.array(out, dtype=np.uint8), axis=0)
    assert len(colours) < 256, len(colours)  # one index stays free for GIF transparency
    return colours


def mpl(colour: tuple[int, ...]) -> tuple[float, ...]:
    """An 8-bit RGB(A) colour as matplotlib's 0-1 floats."""
    return tuple(c / 255.0 for c in colour)
