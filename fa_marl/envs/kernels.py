"""Compiled (numba) inner loops of the simulator: the lidar, the planner's clearance
queries, rollouts and scoring, the cost-to-go maps, and the world's clearance.

At these sizes (2 agents x 64 rays x a dozen primitives; a few hundred planner queries x a
few dozen lidar points) numpy spends most of a call on per-operation overhead and on
temporaries; a loop compiled by numba does the same arithmetic once per element. Each
kernel performs exactly the floating-point operations of the numpy code it replaced, in the
same order, so episodes are bit-for-bit what they were: ``tests/test_kernels.py`` checks
every kernel against those numpy formulas, written out there. Sines, cosines and
arctangents are numpy's, computed by the callers, except in the planner's two kernels
(``plan_rollouts``, ``dwa_choice``), which take the C library's inside the loop (a numpy
call per array cost the planner a third of its time): numpy calls the same functions where
it does not use AVX-512's SVML, and the tests check that they agree bit for bit there (on
AVX-512 CPUs numpy's arctan2 differs in the last bit of some values: the tests then check
the compiled functions against ``math`` bit for bit and the planner to 4 units in the last
place); hypot is the C library's in both. The single and the batched env call the same
kernels. Compiled on first use and cached beside the module (``cache=True``). Coverage and
mutmut do not see inside compiled functions; with ``NUMBA_DISABLE_JIT=1`` they run as plain
Python (slowly).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def box_rows(boxes: np.ndarray) -> np.ndarray:
    """Boxes (B, 5) centre x, y, width, height, angle as the kernels read them (B, 6):
    centre x, y, cos and sin of the angle, half width, half height."""
    boxes = np.asarray(boxes, float).reshape(-1, 5)
    return np.column_stack(
        (boxes[:, :2], np.cos(boxes[:, 4]), np.sin(boxes[:, 4]), boxes[:, 2:4] / 2)
    ).reshape(-1, 6)


_CULL_MARGIN = 1e-6  #: m: far beyond the rounding of a computed range (about 1e-15 m)


@njit(cache=True, inline="always", error_model="numpy")
def _np_min(a: float, b: float) -> float:
    """``np.minimum`` of two floats: NaN if either is NaN."""
    return a if (a < b or a != a) else b


@njit(cache=True, inline="always", error_model="numpy")
def _np_max(a: float, b: float) -> float:
    """``np.maximum`` of two floats: NaN if either is NaN."""
    return a if (a > b or a != a) else b


@njit(cache=True, error_model="numpy")
def scan_scenes(
    ox: np.ndarray,
    oy: np.ndarray,
    heading: np.ndarray,
    angles: np.ndarray,
    circles: np.ndarray,
    circle_start: np.ndarray,
    boxes: np.ndarray,
    box_start: np.ndarray,
    n_walls: int,
    max_range: float,
    out: np.ndarray,
) -> None:
    """Ranges (N, A, R) into ``out`` from the A origins (ox, oy) (N, A) of each of N scenes
    along their rays, capped at ``max_range``; world frame, m. A ray's direction is its
    origin's ``heading`` (N, A) plus its angle in ``angles`` (R,), rad; its cosine and sine
    are the C library's.

    Scene i's circles are rows ``circle_start[i]:circle_start[i + 1]`` of ``circles`` (C, 3)
    x, y, radius (a circle around an origin is invisible to it); its boxes the rows
    ``box_start[i]:box_start[i + 1]`` of ``boxes`` (B, 6) centre x, y, cos and sin of the
    angle, half width, half height, whose first ``n_walls`` (0 or 1) is the arena: its walls
    are hit where a ray leaves it. The formulas of ``Lidar``'s numpy version.
    """
    n_scenes, n_agents, n_rays = heading.shape[0], heading.shape[1], angles.shape[0]
    # Per origin, the primitives that can be hit, with what does not depend on the ray:
    # circles whose surface starts within max_range and that do not contain the origin,
    # boxes whose bounding circle starts within max_range (the arena: always). A primitive
    # left out would have given a range beyond max_range + _CULL_MARGIN: never the minimum.
    fx = np.empty(circles.shape[0])
    fy = np.empty(circles.shape[0])
    outside = np.empty(circles.shape[0])
    bx = np.empty(boxes.shape[0])
    by = np.empty(boxes.shape[0])
    seen_boxes = np.empty(boxes.shape[0], np.intp)
    ray_x, ray_y = np.empty(n_rays), np.empty(n_rays)
    for i in range(n_scenes):
        for a in range(n_agents):
            x0, y0 = ox[i, a], oy[i, a]
            n_circles = 0
            for k in range(circle_start[i], circle_start[i + 1]):
                ex = x0 - circles[k, 0]
                ey = y0 - circles[k, 1]
                gap = ex * ex + ey * ey - circles[k, 2] * circles[k, 2]
                reach = max_range + circles[k, 2] + _CULL_MARGIN
                if gap > 0.0 and ex * ex + ey * ey < reach * reach:
                    fx[n_circles], fy[n_circles], outside[n_circles] = ex, ey, gap
                    n_circles += 1
            n_boxes = 0
            for k in range(box_start[i], box_start[i + 1]):
                c, s = boxes[k, 2], boxes[k, 3]
                rx = x0 - boxes[k, 0]
                ry = y0 - boxes[k, 1]
                reach = max_range + math.hypot(boxes[k, 4], boxes[k, 5]) + _CULL_MARGIN
                if k - box_start[i] < n_walls or rx * rx + ry * ry < reach * reach:
                    seen_boxes[n_boxes] = k
                    bx[n_boxes] = rx * c + ry * s
                    by[n_boxes] = ry * c - rx * s
                    n_boxes += 1
            for r in range(n_rays):  # a loop of its own: faster than inside the next (measured)
                direction = heading[i, a] + angles[r]
                ray_x[r], ray_y[r] = math.cos(direction), math.sin(direction)
            for r in range(n_rays):
                ddx, ddy = ray_x[r], ray_y[r]
                best = max_range
                for m in range(n_circles):
                    b = ddx * fx[m] + ddy * fy[m]
                    disc = b * b - outside[m]
                    if disc >= 0.0:
                        t = -(b + math.sqrt(disc))
                        if t >= 0.0 and t < best:
                            best = t
                for m in range(n_boxes):
                    k = seen_boxes[m]
                    c, s = boxes[k, 2], boxes[k, 3]
                    inv_x = 1.0 / (ddx * c + ddy * s)
                    inv_y = 1.0 / (ddy * c - ddx * s)
                    hx, hy = boxes[k, 4], boxes[k, 5]
                    tx1, tx2 = (-hx - bx[m]) * inv_x, (hx - bx[m]) * inv_x
                    ty1, ty2 = (-hy - by[m]) * inv_y, (hy - by[m]) * inv_y
                    near = _np_max(_np_min(tx1, tx2), _np_min(ty1, ty2))
                    far = _np_min(_np_max(tx1, tx2), _np_max(ty1, ty2))
                    if k - box_start[i] < n_walls:
                        hit = far
                    elif _np_min(far - near, near) >= 0.0:
                        hit = near
                    else:
                        continue
                    if hit < best:
                        best = hit
                out[i, a, r] = best


@njit(cache=True, error_model="numpy")
def scan_poses(
    poses: np.ndarray,
    angles: np.ndarray,
    circles: np.ndarray,
    moving: np.ndarray,
    boxes: np.ndarray,
    box_start: np.ndarray,
    n_walls: int,
    max_range: float,
) -> np.ndarray:
    """``scan_scenes`` for one scene: ranges (A, R), m, from each pose (A, 3) along its rays
    at ``angles`` (R,) in its frame (rad), against ``circles`` (C, 3) and ``moving`` (M, 3)
    x, y, radius and the boxes; the ray directions' cosines and sines the C library's."""
    n_agents = poses.shape[0]
    ox, oy, heading = np.empty((1, n_agents)), np.empty((1, n_agents)), np.empty((1, n_agents))
    for a in range(n_agents):
        ox[0, a], oy[0, a], heading[0, a] = poses[a, 0], poses[a, 1], poses[a, 2]
    n_static = circles.shape[0]
    every = np.empty((n_static + moving.shape[0], 3))
    every[:n_static] = circles
    every[n_static:] = moving
    out = np.empty((1, n_agents, angles.shape[0]))
    circle_start = np.array([0, every.shape[0]])
    scan_scenes(
        ox, oy, heading, angles, every, circle_start, boxes, box_start, n_walls, max_range, out
    )
    return out[0]


@njit(cache=True, error_model="numpy")
def group_circles(
    static: np.ndarray, static_start: np.ndarray, moving: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each of N scenes' circles together, as ``scan_scenes`` reads them: scene i's rows
    ``static_start[i]:static_start[i + 1]`` of ``static`` (S, 3), then its rows of
    ``moving`` (N, K, 3) whose radius is not NaN (padding); x, y, radius. Returns the rows
    (C, 3) and where each scene's start (N + 1,)."""
    n_scenes, k = moving.shape[0], moving.shape[1]
    count = static.shape[0]
    for i in range(n_scenes):
        for j in range(k):
            count += not math.isnan(moving[i, j, 2])
    circles = np.empty((count, 3))
    start = np.empty(n_scenes + 1, np.intp)
    row = 0
    for i in range(n_scenes):
        start[i] = row
        for s in range(static_start[i], static_start[i + 1]):
            circles[row] = static[s]
            row += 1
        for j in range(k):
            if not math.isnan(moving[i, j, 2]):
                circles[row] = moving[i, j]
                row += 1
    start[n_scenes] = row
    return circles, start


@njit(cache=True, error_model="numpy")
def lidar_point_rows(
    ranges: np.ndarray, angles: np.ndarray, max_range: float, reach: float
) -> np.ndarray:
    """The returns among ranges (R,) (m) at ``angles`` (R,) (rad, sensor frame) that hit
    something closer than ``reach`` m, in ray order, as circles of radius 0 (n, 3): x, y
    in the sensor's frame (cosines and sines the C library's), 0."""
    n = 0
    for r in range(ranges.shape[0]):
        n += ranges[r] < max_range - 1e-9 and ranges[r] < reach
    out = np.zeros((n, 3))
    n = 0
    for r in range(ranges.shape[0]):
        if ranges[r] < max_range - 1e-9 and ranges[r] < reach:
            out[n, 0] = ranges[r] * math.cos(angles[r])
            out[n, 1] = ranges[r] * math.sin(angles[r])
            n += 1
    return out


@njit(cache=True, error_model="numpy")
def point_cloud_min_square(
    qx: np.ndarray, qy: np.ndarray, px: np.ndarray, py: np.ndarray, counts: np.ndarray
) -> np.ndarray:
    """Smallest squared distance (B, Q) from each query (qx, qy) (B, Q) to the first
    ``counts[b]`` points (px, py) (B, P) of its row; inf where a row has none.

    ``(qx - px)^2 + (qy - py)^2`` as ``ObstacleGeometry.clearance`` forms it for a point cloud
    (take the square root of the result).
    """
    n_rows, n_queries = qx.shape
    out = np.full((n_rows, n_queries), np.inf)
    for b in range(n_rows):
        best = out[b]
        for p in range(counts[b]):  # queries innermost: independent, so the loop vectorises
            x, y = px[b, p], py[b, p]
            for q in range(n_queries):
                ex = qx[b, q] - x
                ey = qy[b, q] - y
                d = ex * ex + ey * ey
                best[q] = d if d < best[q] else best[q]
    return out


@njit(cache=True, error_model="numpy")
def relax_cost_to_go(
    free: np.ndarray,
    seed_distance: np.ndarray,
    steps: np.ndarray,
    lengths: np.ndarray,
    max_sweeps: int,
):
    """Path lengths (B, n, n) to each map's seeds, and which step (B, n, n) each cell's
    cheapest way leads through (an index into ``steps``, the first on ties).

    Seeds are the ``free`` cells with ``seed_distance`` below 0.75 m, starting at that
    distance. Then ``CostToGo``'s sweeps (Bellman-Ford on the 8-connected grid, every cell
    at once from the previous sweep's costs): each free cell takes the cheapest of its own
    cost and each neighbour's (``steps`` (8, 2) di, dj) plus the step's length (``lengths``
    (8,), m), until a sweep changes nothing or ``max_sweeps`` ran; blocked cells stay +inf.
    """
    n_rows, n = free.shape[0], free.shape[1]
    n_steps = steps.shape[0]
    core = np.empty((n_rows, n, n))
    descent = np.zeros((n_rows, n, n), np.intp)
    cost = np.full((n + 2, n + 2), np.inf)  # one map, padded with a ring of +inf
    # A sweep can only change the cells next to those the last sweep changed, so each sweep
    # recomputes just those (from the last sweep's costs, then writes them all): the same
    # costs after every sweep as recomputing every cell, in far fewer operations.
    changed = np.empty((n * n, 2), np.intp)
    candidates = np.empty((n * n, 2), np.intp)
    values = np.empty(n * n)
    stamp = np.zeros((n, n), np.int64)
    mark = 0
    for b in range(n_rows):
        n_changed = 0
        for i in range(n):
            for j in range(n):
                start = seed_distance[b, i, j]
                if free[b, i, j] and start < 0.75:
                    cost[i + 1, j + 1] = start
                    changed[n_changed, 0], changed[n_changed, 1] = i, j
                    n_changed += 1
                else:
                    cost[i + 1, j + 1] = np.inf
        for _ in range(max_sweeps if n_changed else 0):
            mark += 1
            n_candidates = 0
            for m in range(n_changed):
                for k in range(n_steps):
                    i, j = changed[m, 0] + steps[k, 0], changed[m, 1] + steps[k, 1]
                    if 0 <= i < n and 0 <= j < n and free[b, i, j] and stamp[i, j] != mark:
                        stamp[i, j] = mark
                        candidates[n_candidates, 0], candidates[n_candidates, 1] = i, j
                        n_candidates += 1
            for m in range(n_candidates):
                i, j = candidates[m, 0] + 1, candidates[m, 1] + 1
                value = cost[i, j]
                for k in range(n_steps):
                    through = cost[i + steps[k, 0], j + steps[k, 1]] + lengths[k]
                    if through < value:
                        value = through
                values[m] = value
            n_changed = 0
            for m in range(n_candidates):
                i, j = candidates[m, 0], candidates[m, 1]
                if values[m] != cost[i + 1, j + 1]:
                    changed[n_changed, 0], changed[n_changed, 1] = i, j
                    values[n_changed] = values[m]
                    n_changed += 1
            if not n_changed:
                break
            for m in range(n_changed):
                cost[changed[m, 0] + 1, changed[m, 1] + 1] = values[m]
        for i in range(n):
            for j in range(n):
                core[b, i, j] = cost[i + 1, j + 1]
                best = cost[i + 1 + steps[0, 0], j + 1 + steps[0, 1]] + lengths[0]
                index = 0
                for k in range(1, n_steps):
                    through = cost[i + 1 + steps[k, 0], j + 1 + steps[k, 1]] + lengths[k]
                    if through < best:
                        index = k
                    best = _np_min(best, through)
                descent[b, i, j] = index
    return core, descent


@njit(cache=True, error_model="numpy")
def rollout_profiles(v0, w0, v_target, turns, turn_of, v_step, w_step, h):
    """The DWA rollouts' commands over time, for B agents x N targets x K check points.

    Each agent's current (v0, w0) (B,) slews toward each target (v_target[n],
    turns[turn_of[n]]) (N targets; ``turns`` (T,) the distinct turn rates) by at most
    ``v_step``/``w_step`` (K,) (the acceleration limit times the time at each interval's
    middle). Returns speeds v (B, N, K), m/s; headings at the check points (running sums of
    w h) (B, N, K); headings at the intervals' middles per distinct turn rate (B, T, K), rad
    (they do not depend on the speed target); arc lengths (running sums of |v| h)
    (B, N, K), m: ``DWAPlanner.rollouts``'s operations, in its order.
    """
    n_rows, n_targets, n_points = v0.shape[0], v_target.shape[0], v_step.shape[0]
    n_turns = turns.shape[0]
    v = np.empty((n_rows, n_targets, n_points))
    heading = np.empty((n_rows, n_targets, n_points))
    turn_heading = np.empty((n_rows, n_turns, n_points))
    heading_mid = np.empty((n_rows, n_turns, n_points))
    length = np.empty((n_rows, n_targets, n_points))
    for b in range(n_rows):
        for t in range(n_turns):
            turned = 0.0
            for k in range(n_points):
                turn = w0[b] + _np_min(_np_max(turns[t] - w0[b], -w_step[k]), w_step[k])
                turn_step = turn * h
                turned = turn_step if k == 0 else turned + turn_step
                turn_heading[b, t, k] = turned
                heading_mid[b, t, k] = turned - turn_step / 2
        for n in range(n_targets):
            travelled = 0.0
            for k in range(n_points):
                speed = v0[b] + _np_min(_np_max(v_target[n] - v0[b], -v_step[k]), v_step[k])
                step_length = abs(speed) * h
                travelled = step_length if k == 0 else travelled + step_length
                v[b, n, k] = speed
                heading[b, n, k] = turn_heading[b, turn_of[n], k]
                length[b, n, k] = travelled
    return v, heading, heading_mid, length


@njit(cache=True, error_model="numpy")
def rollout_positions(v, turn_of, cos_mid, sin_mid, h):
    """Positions (B, N, K, 2) of the rollouts: running sums of v cos(heading_mid) h and
    v sin(heading_mid) h over the check points (``rollout_profiles``' speeds (B, N, K);
    cos_mid and sin_mid (B, T, K) per distinct turn rate, ``turn_of`` (N,) each target's)."""
    n_rows, n_targets, n_points = v.shape
    points = np.empty((n_rows, n_targets, n_points, 2))
    for b in range(n_rows):
        for n in range(n_targets):
            t = turn_of[n]
            x, y = 0.0, 0.0
            for k in range(n_points):
                dx = v[b, n, k] * cos_mid[b, t, k] * h
                dy = v[b, n, k] * sin_mid[b, t, k] * h
                x = dx if k == 0 else x + dx
                y = dy if k == 0 else y + dy
                points[b, n, k, 0] = x
                points[b, n, k, 1] = y
    return points


@njit(cache=True, error_model="numpy")
def free_parts(arcs, heading, length, clearance, threshold, moving_goal, v, v0, stop):
    """Where each DWA rollout stops being free, whether it is admissible, and what its free
    part scores on.

    arcs (B, N, K, 2), heading and length (B, N, K) as ``rollout_profiles`` and
    ``rollout_positions`` give them; clearance (B, N, K), m, of each check point; a point is
    blocked below ``threshold`` (B,); moving_goal (B, K, 2), where each agent's goal is at
    each check point's time; v (N,) the targets' speeds, v0 (B,) the agents' current speeds
    and ``stop`` (3,) the speed change in one control step, the step (s) and twice the
    braking deceleration (m/s^2). Per rollout (B, N): admissible (free to the end, or up to
    where the agent, braking one step from now, has stopped), the last free point (x, y)
    and its heading, the goal's offset from it (x, y) at that time, the goal cost (distance
    from there, or the closest approach + 0.05 m if smaller), the smallest clearance over
    the free part and over all check points. All as ``DWAPlanner.plan`` computes them ("free
    part": check points up to the last free one, at least the first).
    """
    n_rows, n_targets, n_points = heading.shape
    step, dt, two_accel = stop[0], stop[1], stop[2]
    admissible = np.empty((n_rows, n_targets), np.bool_)
    end = np.empty((n_rows, n_targets, 2))
    heading_end = np.empty((n_rows, n_targets))
    to_goal = np.empty((n_rows, n_targets, 2))
    goal_cost = np.empty((n_rows, n_targets))
    tightest = np.empty((n_rows, n_targets))
    tightest_all = np.empty((n_rows, n_targets))
    for b in range(n_rows):
        for n in range(n_targets):
            first = n_points
            for k in range(n_points):
                if clearance[b, n, k] < threshold[b]:
                    first = k
                    break
            last = max(first - 1, 0)
            free_length = length[b, n, last] if first > 0 else 0.0
            speed_soon = abs(v0[b] + _np_min(_np_max(v[n] - v0[b], -step), step))
            stop_length = speed_soon * dt + speed_soon * speed_soon / two_accel
            admissible[b, n] = (first > 0 and free_length >= stop_length) or first == n_points
            end[b, n, 0], end[b, n, 1] = arcs[b, n, last, 0], arcs[b, n, last, 1]
            heading_end[b, n] = heading[b, n, last]
            tx = moving_goal[b, last, 0] - arcs[b, n, last, 0]
            ty = moving_goal[b, last, 1] - arcs[b, n, last, 1]
            to_goal[b, n, 0], to_goal[b, n, 1] = tx, ty
            tight, tight_all, nearest = np.inf, np.inf, np.inf
            for k in range(n_points):
                c = clearance[b, n, k]
                tight_all = _np_min(tight_all, c)
                if k <= last:
                    tight = _np_min(tight, c)
                    ex = arcs[b, n, k, 0] - moving_goal[b, k, 0]
                    ey = arcs[b, n, k, 1] - moving_goal[b, k, 1]
                    nearest = min(nearest, ex * ex + ey * ey)
            # The closest approach is the smallest hypot; only points whose squared distance
            # is within rounding (1e-12, some 2,000 times it) of the smallest can give it.
            gap = np.inf
            for k in range(last + 1):
                ex = arcs[b, n, k, 0] - moving_goal[b, k, 0]
                ey = arcs[b, n, k, 1] - moving_goal[b, k, 1]
                if ex * ex + ey * ey <= nearest * (1.0 + 1e-12):
                    gap = min(gap, math.hypot(ex, ey))
            goal_cost[b, n] = _np_min(math.hypot(tx, ty), gap + 0.05)
            tightest[b, n] = tight
            tightest_all[b, n] = tight_all
    return admissible, end, heading_end, to_goal, goal_cost, tightest, tightest_all


@njit(cache=True, error_model="numpy")
def rollout_clearances(arcs, sight, px, py, counts, radius):
    """Free space (m) around a body of ``radius`` m at each agent's origin (B,), along its
    line of sight (B, S) (``sight`` (B, S, 2)) and at its rollouts' check points (B, N, K)
    (``arcs`` (B, N, K, 2)): the distance to the nearest of each row's first ``counts[b]``
    points (px, py) (B, P), less the radius (``ObstacleGeometry.clearance`` of the cloud,
    then ``- radius``; +inf - radius without points)."""
    n_rows, n_targets, n_points = arcs.shape[0], arcs.shape[1], arcs.shape[2]
    n_sight = sight.shape[1]
    here = np.empty(n_rows)
    sight_free = np.empty((n_rows, n_sight))
    clearance = np.empty((n_rows, n_targets, n_points))
    for b in range(n_rows):
        xs, ys = px[b, : counts[b]], py[b, : counts[b]]
        here[b] = math.sqrt(_nearest_square(0.0, 0.0, xs, ys)) - radius
        for s in range(n_sight):
            nearest = _nearest_square(sight[b, s, 0], sight[b, s, 1], xs, ys)
            sight_free[b, s] = math.sqrt(nearest) - radius
        for n in range(n_targets):
            for k in range(n_points):
                nearest = _nearest_square(arcs[b, n, k, 0], arcs[b, n, k, 1], xs, ys)
                clearance[b, n, k] = math.sqrt(nearest) - radius
    return here, sight_free, clearance


@njit(cache=True, inline="always", error_model="numpy")
def _nearest_square(x, y, xs, ys):
    """The smallest squared distance (m^2) from (x, y) to the points (xs, ys) (+inf if none;
    the minimum of exact squares, so the same in any order)."""
    nearest = np.inf
    for p in range(xs.shape[0]):
        ex, ey = x - xs[p], y - ys[p]
        d = ex * ex + ey * ey
        nearest = d if d < nearest else nearest
    return nearest


@njit(cache=True, error_model="numpy")
def scene_clearance(x, y, size, circles, boxes) -> float:
    """Distance (m) from the world point (x, y) to the nearest surface of a scene: the walls
    of the square arena [0, size]^2, circles (C, 3) x, y, radius and boxes (B, 6) as
    ``scan_scenes`` reads them; negative inside a circle or box, by the depth
    (``World.clearance``'s formulas)."""
    best = min(x, y, size - x, size - y)
    for k in range(circles.shape[0]):
        best = min(best, math.hypot(circles[k, 0] - x, circles[k, 1] - y) - circles[k, 2])
    for k in range(boxes.shape[0]):
        dx, dy = x - boxes[k, 0], y - boxes[k, 1]
        c, s = boxes[k, 2], boxes[k, 3]
        out_x = abs(dx * c + dy * s) - boxes[k, 4]  # beyond the box's faces
        out_y = abs(dy * c - dx * s) - boxes[k, 5]
        outside = math.hypot(max(out_x, 0.0), max(out_y, 0.0))
        best = min(best, outside + min(max(out_x, out_y), 0.0))
    return best


@njit(cache=True, error_model="numpy")
def scene_clearances(x, y, size, circles, circle_start, moving, boxes, box_start, n_walls):
    """``scene_clearance`` (N,) of one world point (x[i], y[i]) in each of N scenes: scene
    i's arena [0, size[i]]^2, its static circles and boxes as ``scan_scenes`` reads them
    (the first ``n_walls`` of its boxes, the arena, left out) and its rows of ``moving``
    (N, K, 3) before the first NaN radius (padding)."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        k = 0
        while k < moving.shape[1] and not math.isnan(moving[i, k, 2]):
            k += 1
        static = scene_clearance(
            x[i],
            y[i],
            size[i],
            circles[circle_start[i] : circle_start[i + 1]],
            boxes[box_start[i] + n_walls : box_start[i + 1]],
        )
        out[i] = min(static, scene_clearance(x[i], y[i], size[i], moving[i, :k], boxes[:0]))
    return out


@njit(cache=True, error_model="numpy")
def sight_lines(goal, distance, reach):
    """``costmap.sight_line`` for B goals (B, 2) (agent frame, m) at ``distance`` (B,) m:
    points every 0.15 m along the first ``reach`` m toward each goal, padded with the
    origin (each line's first point) to the longest, (B, S, 2)."""
    n_rows = goal.shape[0]
    lengths = np.empty(n_rows)
    counts = np.empty(n_rows, np.int64)
    width = 0
    for b in range(n_rows):
        lengths[b] = _np_min(distance[b], reach)
        counts[b] = max(2, int(math.ceil(lengths[b] / 0.15)) + 1)
        width = max(width, counts[b])
    sight = np.zeros((n_rows, width, 2))
    for b in range(n_rows):
        spacing = lengths[b] / max(distance[b], 1e-9) / (counts[b] - 1)
        for s in range(counts[b]):
            fraction = s * spacing
            sight[b, s, 0] = fraction * goal[b, 0]
            sight[b, s, 1] = fraction * goal[b, 1]
    return sight


@njit(cache=True, error_model="numpy")
def plan_rollouts(
    v0,
    w0,
    v_target,
    turns,
    turn_of,
    v_step,
    w_step,
    h,
    times,
    goal,
    distance,
    drift,
    px,
    py,
    counts,
    radius,
    reach,
    safety_margin,
    stop,
):
    """Everything ``DWAPlanner.plan`` needs from its rollouts on the agents' lidar points,
    for B agents in one call: ``rollout_profiles``, ``rollout_positions``, the lines of
    sight (``sight_lines``), ``rollout_clearances``, ``free_parts`` and the goal's bearing
    from each rollout's end, chained.

    v0, w0 (B,) the current (v, w); v_target, turns, turn_of, v_step, w_step and ``h`` as
    ``rollout_profiles`` reads them, check point times (K,) (s); goal (B, 2), its distance
    (B,) (m) and drift (B, 2) (m/s), each agent's frame; points (px, py) (B, P) and counts
    (B,) as ``rollout_clearances`` reads them; the body's ``radius``, the planner's
    ``reach`` and ``safety_margin`` (m); ``stop`` as ``free_parts`` reads it.

    Returns the free space at each agent's origin (B,) (m); whether its line of sight is
    blocked (free space 0.02 m or less at a point of it) (B,); per rollout (B, N):
    admissible, its free part's end (x, y) and heading there, the goal's bearing from that
    end (rad), the goal cost, the tightest clearance over the free part and over all check
    points (``free_parts``).
    """
    n_rows, n_points = goal.shape[0], times.shape[0]
    v, heading, heading_mid, length = rollout_profiles(
        v0, w0, v_target, turns, turn_of, v_step, w_step, h
    )
    arcs = rollout_positions(v, turn_of, np.cos(heading_mid), np.sin(heading_mid), h)
    sight = sight_lines(goal, distance, reach)
    here, sight_free, clearance = rollout_clearances(arcs, sight, px, py, counts, radius)
    blocked = np.zeros(n_rows, np.bool_)
    threshold = np.empty(n_rows)
    moving_goal = np.empty((n_rows, n_points, 2))
    for b in range(n_rows):
        for s in range(sight.shape[1]):
            blocked[b] = blocked[b] or sight_free[b, s] <= 0.02
        # Inside the margin already (pushed, or an obstacle came close), moves that do not
        # close in further stay allowed, so the agent can always turn or back out.
        threshold[b] = _np_min(safety_margin, here[b] - 1e-3)
        for k in range(n_points):  # where the goal is at each check point's time
            moving_goal[b, k, 0] = goal[b, 0] + times[k] * drift[b, 0]
            moving_goal[b, k, 1] = goal[b, 1] + times[k] * drift[b, 1]
    admissible, end, heading_end, to_goal, goal_cost, tightest, tightest_all = free_parts(
        arcs, heading, length, clearance, threshold, moving_goal, v_target, v0, stop
    )
    goal_heading = np.arctan2(to_goal[..., 1], to_goal[..., 0])
    return (
        here,
        blocked,
        admissible,
        end,
        heading_end,
        goal_heading,
        goal_cost,
        tightest,
        tightest_all,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _wrap(angle: float) -> float:
    """``np.angle(np.exp(1j * angle))``: the angle wrapped to [-pi, pi] (rad)."""
    return math.atan2(math.sin(angle), math.cos(angle))


@njit(cache=True, error_model="numpy")
def dwa_choice(
    goal_cost,
    goal_heading,
    heading_end,
    drift,
    goal_speed,
    tightest,
    tightest_all,
    admissible,
    v_target,
    desired_speed,
    weights,
    comfort_clearance,
):
    """The target each of B agents drives (B,) (an index into the N targets), and whether
    it was boxed in (B,): ``DWAPlanner.plan``'s scoring of its rollouts (B, N).

    goal_cost (m), goal_heading (the bearing, or the path's direction, to the goal from the
    rollout's end) and heading_end (rad), tightest, tightest_all (m) and admissible (B, N)
    as ``plan_rollouts`` gives them; drift (B, 2) and goal_speed (B,) the goal's velocity
    (m/s); desired_speed (B,) m/s; weights (4,) the goal, heading, clearance and speed
    weights. Cost = goal cost + heading error + clearance below ``comfort_clearance`` +
    deviation from the desired speed, each weighted, over admissible rollouts; near the
    goal (goal cost below 0.3 m) the heading error is to the goal's motion if it moves
    faster than 0.05 m/s, else free. Boxed in (none admissible): the rollout that stays
    most open (largest tightest_all). Ties go to the first, as numpy's argmin and argmax.
    """
    n_rows, n_targets = goal_cost.shape
    best = np.zeros(n_rows, np.int64)
    boxed_in = np.ones(n_rows, np.bool_)
    for b in range(n_rows):
        moving = goal_speed[b] > 0.05
        along = math.atan2(drift[b, 1], drift[b, 0])
        lowest = np.inf
        for n in range(n_targets):
            if not admissible[b, n]:
                continue
            if goal_cost[b, n] >= 0.3:
                turn = abs(_wrap(goal_heading[b, n] - heading_end[b, n]))
            elif moving:
                turn = abs(_wrap(along - heading_end[b, n]))
            else:
                turn = 0.0
            cost = (
                weights[0] * goal_cost[b, n]
                + weights[1] * turn
                + weights[2] * _np_max(comfort_clearance - tightest[b, n], 0.0)
                + weights[3] * abs(desired_speed[b] - v_target[n])
            )
            if boxed_in[b] or cost < lowest:
                best[b], lowest = n, cost
            boxed_in[b] = False
        if boxed_in[b]:
            widest = tightest_all[b, 0]
            for n in range(1, n_targets):
                if tightest_all[b, n] > widest:
                    best[b], widest = n, tightest_all[b, n]
    return best, boxed_in
