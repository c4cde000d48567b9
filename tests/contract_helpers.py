"""Independent derivations for the contract tests: hand-built scenarios, the LBGP formula
written out again from the paper (docs: prior-work section 2), frames and obstacle geometry
recomputed from raw poses, and pymunk's own queries. Nothing here calls the code under test
for a value it then checks."""

from __future__ import annotations

import math

import numpy as np

from fa_marl.envs.scenario import Scenario

ROUTE_STEP = 0.1  # the documented spacing of route samples, m


def straight_route(x0: float, y0: float, heading: float, length: float) -> np.ndarray:
    n = int(round(length / ROUTE_STEP)) + 1
    s = np.arange(n) * ROUTE_STEP
    return np.stack((x0 + s * math.cos(heading), y0 + s * math.sin(heading)), axis=1)


def make_scenario(
    person_start,
    robot_start,
    route=None,
    circles=(),
    boxes=(),
    moving=(),
    arena: float = 20.0,
    seed: int = 0,
) -> Scenario:
    """A hand-built scenario (world frame). Default route: 12 m straight along the
    person's heading."""
    person_start = np.asarray(person_start, float)
    if route is None:
        route = straight_route(person_start[0], person_start[1], person_start[2], 12.0)
    return Scenario(
        seed=seed,
        arena_size=arena,
        route_type="straight",
        start_placement="ahead",
        route=np.asarray(route, float),
        person_start=person_start,
        robot_start=np.asarray(robot_start, float),
        circles=np.asarray(circles, float).reshape(-1, 3),
        boxes=np.asarray(boxes, float).reshape(-1, 5),
        moving=np.asarray(moving, float).reshape(-1, 6),
    )


def ref_lbgp(d: float, a: float, hit: bool, best: float = 1.5) -> float:
    """LBGP's per-step reward, written out again from prior-work.md section 2."""
    r = 0.0
    if hit:
        r -= 1.0
    if d < 0.5:
        r = -1.3
    elif abs(d - best) < 0.5:
        r += 0.5 * (0.5 - abs(d - best))
    elif d >= best + 0.5:
        r -= 0.25 * (d - (best + 0.5))
    elif d < best - 0.5:
        r -= (best - 0.5 - d) / (best - 0.5)
    if abs(a) < 25:
        r += 0.5 * (25 - abs(a)) / 25
    else:
        r -= 0.25 * abs(a) / 180
    if abs(d - best) < 0.5 and abs(a) < 25:
        r += 0.25
    return float(np.clip(r, -1.0, 1.0))


def in_person_frame(point, person) -> tuple[float, float]:
    """A world point in the frame of the person pose (x, y, theta): x ahead, y to its left."""
    dx, dy = point[0] - person[0], point[1] - person[1]
    c, s = math.cos(person[2]), math.sin(person[2])
    return c * dx + s * dy, -s * dx + c * dy


def relative(poses) -> tuple[float, float]:
    """(distance m, bearing deg) of the robot (row 0) seen from the person (row 1)."""
    x, y = in_person_frame(poses[0], poses[1])
    return math.hypot(x, y), math.degrees(math.atan2(y, x))


def circle_distance(p, circle) -> float:
    return math.hypot(p[0] - circle[0], p[1] - circle[1]) - circle[2]


def box_distance(p, box) -> float:
    """Signed distance from p to a rotated rectangle (cx, cy, w, h, angle): negative inside."""
    cx, cy, w, h, angle = box
    x, y = in_person_frame(p, (cx, cy, angle))  # p in the box's own frame
    qx, qy = abs(x) - w / 2, abs(y) - h / 2
    if qx <= 0 and qy <= 0:
        return max(qx, qy)
    return math.hypot(max(qx, 0.0), max(qy, 0.0))


def wall_distance(p, arena: float) -> float:
    return min(p[0], p[1], arena - p[0], arena - p[1])


def moving_centre(m, t: float) -> tuple[float, float]:
    """A moving cylinder's centre at time t (the Scenario docstring's law)."""
    x, y, _, amplitude, direction, omega = m
    k = amplitude * math.sin(omega * t)
    return x + k * math.cos(direction), y + k * math.sin(direction)


def analytic_clearance(p, scenario: Scenario, t: float = 0.0) -> float:
    best = wall_distance(p, scenario.arena_size)
    for c in scenario.circles:
        best = min(best, circle_distance(p, c))
    for b in scenario.boxes:
        best = min(best, box_distance(p, b))
    for m in scenario.moving:
        best = min(best, circle_distance(p, (*moving_centre(m, t), m[2])))
    return best


def pymunk_clearance(world, p) -> float:
    """Nearest obstacle or wall surface by pymunk's own point queries (agents skipped)."""
    agents = {id(b) for b in world.bodies}
    best = math.inf
    for shape in world.space.shapes:
        if id(shape.body) in agents:
            continue
        best = min(best, shape.point_query((float(p[0]), float(p[1]))).distance)
    return best


def rotate(points, theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.asarray(points, float) @ np.array([[c, s], [-s, c]])
