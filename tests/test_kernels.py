"""The compiled loops of ``fa_marl.envs.kernels`` against the numpy formulas they replaced.

The kernels promise the numpy code's arithmetic element by element, so the shipped results
(episodes, checkpoints' v1 figures) do not move: the references below are the vectorised
numpy versions (``Lidar`` and ``ObstacleGeometry.clearance`` before the kernels), written
out here, and the comparisons are exact. Inside the planner's kernels the sines, cosines and
arctangents are the C library's; numpy's are the same functions on this kind of machine
(checked first below), so the planner's kernels are compared exactly with numpy too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fa_marl.config import EnvConfig
from fa_marl.envs.costmap import _STEP_HEADINGS, CostToGo, CostToGoBatch, sight_line
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.kernels import (
    dwa_choice,
    free_parts,
    plan_rollouts,
    point_cloud_min_square,
    rollout_clearances,
    sight_lines,
)
from fa_marl.envs.lidar import Lidar, lidar_points, ray_angles
from fa_marl.envs.planner import DWAPlanner


def numpy_scan(angles, max_range, circles, boxes, arena_size, poses, moving):
    """The lidar as closed-form numpy over (primitive, agent, ray) arrays (slab method for
    boxes and the arena, the quadratic for circles; NaN marks a miss, fmin skips it)."""
    boxes = boxes.reshape(-1, 5)
    if arena_size is not None:  # the arena as box 0, hit where a ray leaves it
        half = arena_size / 2
        boxes = np.concatenate(([[half, half, arena_size, arena_size, 0.0]], boxes))
    circles = np.concatenate((circles.reshape(-1, 3), moving))
    directions = poses[:, 2:3] + angles
    dx, dy = np.cos(directions), np.sin(directions)
    best = np.full(directions.shape, max_range)
    with np.errstate(divide="ignore", invalid="ignore"):
        fx = (poses[:, 0] - circles[:, 0, None])[:, :, None]
        fy = (poses[:, 1] - circles[:, 1, None])[:, :, None]
        outside = fx * fx + fy * fy - (circles[:, 2] ** 2)[:, None, None]
        outside[outside <= 0] = -np.inf
        b = dx * fx + dy * fy
        t = -(b + np.sqrt(b * b - outside))
        t = np.where(t >= 0, t, np.nan)
        best = np.fmin(best, np.fmin.reduce(t, axis=0))
        c, s = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
        rx = poses[:, 0] - boxes[:, 0, None]
        ry = poses[:, 1] - boxes[:, 1, None]
        ox, oy = (rx * c + ry * s)[:, :, None], (ry * c - rx * s)[:, :, None]
        c, s = c[:, :, None], s[:, :, None]
        inv_x, inv_y = 1.0 / (dx * c + dy * s), 1.0 / (dy * c - dx * s)
        hx, hy = (boxes[:, 2] / 2)[:, None, None], (boxes[:, 3] / 2)[:, None, None]
        tx1, tx2 = (-hx - ox) * inv_x, (hx - ox) * inv_x
        ty1, ty2 = (-hy - oy) * inv_y, (hy - oy) * inv_y
        near = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
        far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        hits = np.where(np.minimum(far - near, near) >= 0, near, np.nan)
        if arena_size is not None:
            hits[0] = far[0]
        return np.fmin(best, np.fmin.reduce(hits, axis=0))


@pytest.mark.parametrize("fov", [2 * np.pi, np.radians(270)])
def test_lidar_equals_the_numpy_formulas_exactly(fov):
    """Random scenes, and the awkward cases: headings 0 and pi/2 (rays along the axes, where
    a slab's inverse direction is infinite), axis-aligned boxes, an origin inside a box's
    bounding circle and one touching a cylinder."""
    rng = np.random.default_rng(11)
    angles = ray_angles(64, fov)
    for trial in range(60):
        circles = np.column_stack((rng.uniform(0, 12, (5, 2)), rng.uniform(0.1, 0.8, 5)))
        boxes = np.column_stack(
            (rng.uniform(0, 12, (4, 2)), rng.uniform(0.2, 2.0, (4, 2)), rng.uniform(-3, 3, 4))
        )
        if trial % 3 == 0:
            boxes[:, 4] = 0.0
        poses = np.column_stack((rng.uniform(0.3, 11.7, (2, 2)), rng.uniform(-7, 7, 2)))
        if trial % 4 == 0:
            poses[:, 2] = [0.0, np.pi / 2]
        if trial % 5 == 0:
            poses[0, :2] = boxes[0, :2] + 0.05
            poses[1, :2] = circles[0, :2] + [circles[0, 2], 0.0]  # on the surface
        moving = np.column_stack((poses[:, :2], [0.25, 0.2]))
        lidar = Lidar(angles, 6.0, circles, boxes, 12.0)
        expected = numpy_scan(angles, 6.0, circles, boxes, 12.0, poses, moving)
        np.testing.assert_array_equal(lidar.scan(poses, moving), expected)


def test_point_cloud_clearance_equals_the_numpy_formula_exactly():
    rng = np.random.default_rng(5)
    cloud = np.column_stack((rng.normal(0, 2, (30, 2)), np.zeros(30)))
    queries = rng.normal(0, 2, (7, 9, 2))
    queries[0, 0] = cloud[3, :2]  # on a point: distance 0
    dx = queries[..., 0, None] - cloud[:, 0]
    dy = queries[..., 1, None] - cloud[:, 1]
    expected = np.sqrt((dx * dx + dy * dy).min(-1))
    got = ObstacleGeometry(cloud, np.zeros((0, 4))).clearance(queries)
    np.testing.assert_array_equal(got, expected)
    assert got[0, 0] == 0.0


def test_point_cloud_min_square_reads_only_each_rows_counted_points():
    """Row 0 counts 2 of its 3 points (the third, nearer, is padding); row 1 counts none."""
    qx, qy = np.array([[0.0, 3.0], [0.0, 0.0]]), np.array([[0.0, 4.0], [0.0, 0.0]])
    px = np.array([[3.0, 0.0, 0.1], [9.0, 9.0, 9.0]])
    py = np.array([[4.0, 1.0, 0.1], [9.0, 9.0, 9.0]])
    got = point_cloud_min_square(qx, qy, px, py, np.array([2, 0]))
    np.testing.assert_array_equal(got, [[1.0, 0.0], [np.inf, np.inf]])


def numpy_cost_to_go(goal, cloud, inflation, half_width=3.35, resolution=0.3, max_sweeps=80):
    """``CostToGo`` as vectorised numpy Bellman-Ford sweeps: (costs (n, n), step index (n, n))."""
    n = int(round(2 * half_width / resolution))
    centres = -half_width + resolution * (np.arange(n) + 0.5)
    xx, yy = np.meshgrid(centres, centres, indexing="ij")
    dx = xx[..., None] - cloud[:, 0]
    dy = yy[..., None] - cloud[:, 1]
    free = ~(dx * dx + dy * dy < (0.0 + inflation) ** 2).any(-1)
    inside = np.clip(goal, -half_width + resolution / 2, half_width - resolution / 2)
    seed_distance = np.hypot(xx - inside[0], yy - inside[1])
    seeds = free & (seed_distance < 0.75)
    cost = np.full((n + 2, n + 2), np.inf)
    core = cost[1:-1, 1:-1]
    core[seeds] = seed_distance[seeds]
    steps = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]
    lengths = [resolution * float(np.hypot(di, dj)) for di, dj in steps]

    def through():
        return np.stack(
            [
                cost[1 + di : 1 + di + n, 1 + dj : 1 + dj + n] + ln
                for (di, dj), ln in zip(steps, lengths)
            ]
        )

    for _ in range(max_sweeps if seeds.any() else 0):
        relaxed = np.minimum(core, through().min(0))
        relaxed[~free] = np.inf
        if np.array_equal(relaxed, core):
            break
        core[...] = relaxed
    return core.copy(), through().argmin(0)


def test_cost_to_go_equals_numpy_sweeps_exactly():
    """A wall of lidar points across the way to the goal (the path goes round it), and a goal
    ringed by points (the agent's cells cannot reach it)."""
    wall = np.column_stack((np.full(15, 1.0), np.linspace(-1.4, 1.4, 15), np.zeros(15)))
    ring = 0.9 * np.column_stack(
        (np.cos(np.arange(24) / 24 * 2 * np.pi), np.sin(np.arange(24) / 24 * 2 * np.pi))
    )
    boxed = np.column_stack((ring + [2.0, 0.0], np.zeros(24)))
    for goal, cloud in ((np.array([2.5, 0.3]), wall), (np.array([2.0, 0.0]), boxed)):
        geometry = ObstacleGeometry(cloud, np.zeros((0, 4)))
        single = CostToGo(goal, geometry, 0.27, half_width=3.35)
        batch = CostToGoBatch(
            goal[None], cloud[None, :, :2], np.ones((1, len(cloud)), bool), 0.27, half_width=3.35
        )
        expected, step = numpy_cost_to_go(goal, cloud, 0.27)
        np.testing.assert_array_equal(single.grid, expected + single.offset)
        np.testing.assert_array_equal(batch.grid[0], single.grid)
        np.testing.assert_array_equal(single._descent, _STEP_HEADINGS[step])
        np.testing.assert_array_equal(batch._descent[0], single._descent)
    origin = np.zeros(2)
    assert single(origin) == np.inf  # the ring shuts the goal's cells off from the agent's
    around = CostToGo(np.array([2.5, 0.3]), ObstacleGeometry(wall, np.zeros((0, 4))), 0.27, 3.35)
    # round the wall's end (y = 1.4 m + 0.27 m): about 1.95 + 2.03 m, not the straight 2.52 m
    assert 3.0 < around(origin) < np.inf


def test_rollouts_equal_numpy_cumulative_sums_exactly():
    planner = DWAPlanner(EnvConfig().robot, 0.1)
    lim, h = planner.limits, planner.config.rollout_dt
    mid = planner._times - h / 2
    for velocity in ((0.0, 0.0), (0.37, -0.8), (-0.2, 1.7)):
        step_v, step_w = lim.max_accel * mid, lim.max_turn_accel * mid
        v = velocity[0] + np.minimum(np.maximum(planner._v[:, None] - velocity[0], -step_v), step_v)
        w = velocity[1] + np.minimum(np.maximum(planner._w[:, None] - velocity[1], -step_w), step_w)
        heading = np.cumsum(w * h, axis=1)
        heading_mid = heading - w * h / 2
        x = np.cumsum(v * np.cos(heading_mid) * h, axis=1)
        y = np.cumsum(v * np.sin(heading_mid) * h, axis=1)
        points, got_heading, length = planner.rollouts(velocity)
        np.testing.assert_array_equal(points, np.stack((x, y), -1))
        np.testing.assert_array_equal(got_heading, heading)
        np.testing.assert_array_equal(length, np.cumsum(np.abs(v) * h, axis=1))


def test_free_parts_equal_the_numpy_masks_exactly():
    """Random rollouts with clearances around the threshold: blocked at the first point, in
    the middle, never; speeds that can and cannot stop within the free part."""
    rng = np.random.default_rng(9)
    b, n, k = 3, 12, 8
    arcs = rng.normal(0, 1, (b, n, k, 2))
    heading, length = rng.normal(0, 1, (b, n, k)), np.cumsum(rng.uniform(0, 0.2, (b, n, k)), 2)
    clearance = rng.uniform(-0.1, 0.6, (b, n, k))
    clearance[0, 0] = 1.0  # never blocked
    threshold = np.array([0.08, 0.0, 0.05])
    moving_goal = rng.normal(0, 1, (b, k, 2))
    v, v0 = rng.uniform(-0.4, 0.8, n), np.array([0.0, 0.8, -0.3])
    step, dt, accel = 0.15, 0.1, 1.5
    got = free_parts(
        arcs,
        heading,
        length,
        clearance,
        threshold,
        moving_goal,
        v,
        v0,
        np.array([step, dt, 2 * accel]),
    )
    blocked = clearance < threshold[:, None, None]
    first = np.where(blocked.any(2), blocked.argmax(2), k)
    last = np.maximum(first - 1, 0)
    take = lambda a: np.take_along_axis(a, last[..., None], 2)[..., 0]  # noqa: E731
    free_length = np.where(first > 0, take(length), 0.0)
    speed_soon = np.abs(v0[:, None] + np.minimum(np.maximum(v - v0[:, None], -step), step))
    stop_length = speed_soon * dt + speed_soon**2 / (2 * accel)
    admissible = ((first > 0) & (free_length >= stop_length)) | (first == k)
    end = np.take_along_axis(arcs, last[..., None, None], 2)[:, :, 0]
    to_goal = np.take_along_axis(moving_goal, last[..., None], 1) - end
    beyond = np.arange(k) > last[..., None]
    gap = np.hypot(
        arcs[..., 0] - moving_goal[:, None, :, 0], arcs[..., 1] - moving_goal[:, None, :, 1]
    )
    gap[beyond] = np.inf
    goal_cost = np.minimum(np.hypot(to_goal[..., 0], to_goal[..., 1]), gap.min(2) + 0.05)
    masked = np.where(beyond, np.inf, clearance)
    expected = (admissible, end, take(heading), to_goal, goal_cost, masked.min(2), clearance.min(2))
    assert first[0, 0] == k and (first == 0).any() and ((first > 0) & (first < k)).any()
    assert admissible.any() and not admissible.all()
    for g, e in zip(got, expected, strict=True):
        np.testing.assert_array_equal(g, e)


def test_primitives_at_the_edge_of_range_are_seen_or_culled_as_by_the_formulas():
    """A cylinder and a box whose near surfaces sit 0.1 um inside max_range are hit there;
    the same 1 cm beyond it are not (the compiled loop skips primitives out of range)."""
    pose = np.array([[1.0, 10.0, 0.0]])
    angles = np.array([0.0, np.pi / 2])
    for beyond, expect_hit in ((-1e-7, True), (0.01, False)):
        circle = np.array([[1.0 + 6.0 + 0.5 + beyond, 10.0, 0.5]])
        box = np.array([[1.0, 10.0 + 6.0 + 0.3 + beyond, 2.0, 0.6, 0.0]])
        lidar = Lidar(angles, 6.0, circle, box, 20.0)
        got = lidar.scan(pose)
        np.testing.assert_array_equal(
            got, numpy_scan(angles, 6.0, circle, box, 20.0, pose, np.zeros((0, 3)))
        )
        if expect_hit:
            np.testing.assert_allclose(got[0], 6.0 - 1e-7, rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(got[0], [6.0, 6.0])


@pytest.mark.parametrize("max_sweeps", [1, 4, 80])
def test_cost_to_go_on_random_clouds_equals_numpy_sweeps_exactly(max_sweeps):
    """Random clouds and goals, and sweeps cut short (the maps after 1 and 4 sweeps too)."""
    rng = np.random.default_rng(max_sweeps)
    for _ in range(12):
        cloud = np.column_stack((rng.uniform(-3, 3, (40, 2)), np.zeros(40)))
        goal = rng.uniform(-4, 4, 2)
        expected, step = numpy_cost_to_go(goal, cloud, 0.27, max_sweeps=max_sweeps)
        got = CostToGo(
            goal, ObstacleGeometry(cloud, np.zeros((0, 4))), 0.27, 3.35, max_sweeps=max_sweeps
        )
        np.testing.assert_array_equal(got.grid, expected + got.offset)
        np.testing.assert_array_equal(got._descent, _STEP_HEADINGS[step])


def test_rollout_clearances_equal_the_point_cloud_clearance_exactly():
    """Row 0 has 5 real points of 7 (the last two are padding that must not count), row 1
    none (+inf - radius everywhere)."""
    rng = np.random.default_rng(2)
    arcs, sight = rng.normal(0, 1, (2, 4, 3, 2)), rng.normal(0, 1, (2, 5, 2))
    px, py = rng.normal(0, 2, (2, 7)), rng.normal(0, 2, (2, 7))
    px[0, 5:], py[0, 5:] = 0.0, 0.0  # padding at the origin: nearer than any real point
    here, sight_free, clearance = rollout_clearances(arcs, sight, px, py, np.array([5, 0]), 0.25)
    cloud = ObstacleGeometry(np.column_stack((px[0, :5], py[0, :5], np.zeros(5))), np.zeros((0, 4)))
    np.testing.assert_array_equal(here[0], cloud.clearance(np.zeros(2)) - 0.25)
    np.testing.assert_array_equal(sight_free[0], cloud.clearance(sight[0]) - 0.25)
    np.testing.assert_array_equal(clearance[0], cloud.clearance(arcs[0]) - 0.25)
    assert here[1] == np.inf and np.isinf(clearance[1]).all()


def test_point_cloud_occupancy_equals_the_numpy_formula_exactly():
    """Cells within the inflation of a point, including one at exactly that distance (not
    occupied: the test is strict)."""
    rng = np.random.default_rng(4)
    cloud = np.column_stack((rng.normal(0, 1, (25, 2)), np.zeros(25)))
    cells = rng.normal(0, 1, (6, 7, 2))
    cells[0, 0] = cloud[0, :2] + [0.27, 0.0]
    dx = cells[..., 0, None] - cloud[:, 0]
    dy = cells[..., 1, None] - cloud[:, 1]
    expected = (dx * dx + dy * dy < (cloud[:, 2] + 0.27) ** 2).any(-1)
    got = ObstacleGeometry(cloud, np.zeros((0, 4))).occupied(cells, 0.27)
    np.testing.assert_array_equal(got, expected)
    assert expected.any() and not expected.all()


def test_batched_cost_to_go_reads_only_each_rows_real_points():
    """Row 0's padding sits right on the grid (it would block cells if it were read); each
    row's map equals the single map of its real points."""
    rng = np.random.default_rng(6)
    clouds = [rng.uniform(-3, 3, (12, 2)), rng.uniform(-3, 3, (5, 2))]
    points = np.zeros((2, 12, 2))  # padding at the origin, inside the grid
    real = np.zeros((2, 12), bool)
    for row, cloud in enumerate(clouds):
        points[row, : len(cloud)], real[row, : len(cloud)] = cloud, True
    goals = np.array([[2.0, 1.0], [-2.0, 0.5]])
    batch = CostToGoBatch(goals, points, real, 0.27, half_width=3.35)
    for row, cloud in enumerate(clouds):
        geometry = ObstacleGeometry(
            np.column_stack((cloud, np.zeros(len(cloud)))), np.zeros((0, 4))
        )
        single = CostToGo(goals[row], geometry, 0.27, half_width=3.35)
        np.testing.assert_array_equal(batch.grid[row], single.grid)
        np.testing.assert_array_equal(batch._descent[row], single._descent)


def test_world_clearance_equals_the_numpy_formula_exactly():
    """Random points against random cylinders and boxes (inside, outside, near corners)."""
    from fa_marl.envs.kernels import box_rows, scene_clearance

    rng = np.random.default_rng(8)
    for _ in range(200):
        circles = np.column_stack((rng.uniform(0, 20, (4, 2)), rng.uniform(0.1, 1, 4)))
        boxes = np.column_stack(
            (rng.uniform(0, 20, (3, 2)), rng.uniform(0.2, 3, (3, 2)), rng.uniform(-3, 3, 3))
        )
        x, y = rng.uniform(0, 20, 2)
        best = min(x, y, 20.0 - x, 20.0 - y)
        best = min(
            best, float((np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2]).min())
        )
        dx, dy = x - boxes[:, 0], y - boxes[:, 1]
        c, s = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
        out_x = np.abs(dx * c + dy * s) - boxes[:, 2] / 2
        out_y = np.abs(dy * c - dx * s) - boxes[:, 3] / 2
        outside = np.hypot(np.maximum(out_x, 0.0), np.maximum(out_y, 0.0))
        best = min(best, float((outside + np.minimum(np.maximum(out_x, out_y), 0.0)).min()))
        assert scene_clearance(x, y, 20.0, circles, box_rows(boxes)) == best


def test_lidar_without_an_arena_equals_the_numpy_formulas_exactly():
    """No walls (``arena_size=None``): rays that meet nothing read max_range."""
    rng = np.random.default_rng(12)
    angles = ray_angles(32, 2 * np.pi)
    circles = np.column_stack((rng.uniform(0, 12, (4, 2)), rng.uniform(0.1, 0.8, 4)))
    boxes = np.column_stack(
        (rng.uniform(0, 12, (3, 2)), rng.uniform(0.2, 2, (3, 2)), rng.uniform(-3, 3, 3))
    )
    poses = np.column_stack((rng.uniform(2, 10, (2, 2)), rng.uniform(-3, 3, 2)))
    got = Lidar(angles, 6.0, circles, boxes).scan(poses)
    expected = numpy_scan(angles, 6.0, circles, boxes, None, poses, np.zeros((0, 3)))
    np.testing.assert_array_equal(got, expected)
    assert (got == 6.0).any() and (got < 6.0).any()


def _numpy_arctan2_is_the_c_librarys() -> bool:
    """Whether numpy's float64 arctan2 is the C library's here: true where numpy calls it,
    false on CPUs with AVX-512, where numpy uses its own SIMD version (SVML), which differs
    from the C library's in the last bit of some values."""
    x = np.random.default_rng(3).uniform(-30, 30, 2_000)
    y = 1.0 - 0.5 * x
    return bool((np.arctan2(x, y) == [math.atan2(a, b) for a, b in zip(x, y)]).all())


NUMPY_ARCTAN2_IS_LIBM = _numpy_arctan2_is_the_c_librarys()


def assert_equal_to_the_numpy_planner(got, expected):
    """Bit for bit where numpy's arctan2 is the C library's (the compiled kernels call the
    C library); on AVX-512 CPUs within 4 units in the last place of the larger value."""
    if NUMPY_ARCTAN2_IS_LIBM or np.asarray(expected).dtype == bool:
        np.testing.assert_array_equal(got, expected)
    else:
        scale = np.maximum(np.abs(got), np.abs(expected))
        np.testing.assert_array_less(np.abs(got - expected), 4 * np.spacing(scale) + 1e-300)


def test_compiled_trigonometry_is_the_c_librarys():
    """The planner's kernels take sines, cosines and arctangents inside the compiled loops:
    they must be the C library's (``math``), bit for bit, and so numpy's where numpy calls
    the C library (not on AVX-512 CPUs, see ``NUMPY_ARCTAN2_IS_LIBM``)."""
    from numba import njit

    @njit
    def trig(x):
        out = np.empty((4, x.size))
        for i in range(x.size):
            out[0, i], out[1, i] = np.cos(x[i]), np.sin(x[i])
            out[2, i] = np.arctan2(x[i], 1.0 - 0.5 * x[i])
            out[3, i] = np.arctan2(np.sin(x[i]), np.cos(x[i]))
        return out

    x = np.random.default_rng(4).uniform(-30, 30, 20_000)
    got = trig(x)
    libm = np.array(
        [
            [
                math.cos(v),
                math.sin(v),
                math.atan2(v, 1.0 - 0.5 * v),
                math.atan2(math.sin(v), math.cos(v)),
            ]
            for v in x
        ]
    ).T
    np.testing.assert_array_equal(got, libm)
    if NUMPY_ARCTAN2_IS_LIBM:
        np.testing.assert_array_equal(got[2], np.arctan2(x, 1.0 - 0.5 * x))
        np.testing.assert_array_equal(got[3], np.angle(np.exp(1j * x)))


def test_sight_lines_are_each_goals_sight_line_padded_with_the_origin():
    """Goals nearer than 0.15 m (two points), within reach, beyond it (cut at ``reach``)."""
    goal = np.array([[0.1, 0.05], [1.0, -0.6], [-4.0, 3.0]])
    distance = np.hypot(goal[:, 0], goal[:, 1])
    got = sight_lines(goal, distance, 2.0)
    lines = [sight_line(g, 2.0) for g in goal]
    assert [len(line) for line in lines] == [2, 9, 15] and got.shape == (3, 15, 2)
    for row, line in zip(got, lines, strict=True):
        np.testing.assert_array_equal(row[: len(line)], line)
        assert (row[len(line) :] == 0.0).all()
    np.testing.assert_allclose(np.hypot(*lines[2][-1]), 2.0)  # cut at the reach


def test_plan_rollouts_equal_the_numpy_planner_steps_exactly():
    """Two agents on lidar-like points: the rollouts (numpy cosines), lines of sight,
    clearances, moving goal, threshold (one agent already inside the safety margin) and
    ``free_parts``, each step as the numpy planner took it."""
    planner = DWAPlanner(EnvConfig().robot, 0.1)
    cfg, lim = planner.config, planner.limits
    rng = np.random.default_rng(5)
    velocity = np.array([[0.3, -0.4], [0.05, 0.9]])
    goal = np.array([[1.2, 0.4], [-0.5, 2.5]])
    drift = np.array([[0.3, 0.1], [0.0, 0.0]])
    px, py = rng.uniform(-2, 2, (2, 30)), rng.uniform(-2, 2, (2, 30))
    px[1, 0], py[1, 0] = 0.3, 0.0  # 0.3 m from agent 1's centre: inside its margin
    counts = np.array([30, 12])
    distance = np.hypot(goal[:, 0], goal[:, 1])
    got = plan_rollouts(
        velocity[:, 0].copy(),
        velocity[:, 1].copy(),
        planner._v,
        planner._turns,
        planner._turn_of,
        planner._v_step,
        planner._w_step,
        cfg.rollout_dt,
        planner._times,
        goal,
        distance,
        drift,
        px,
        py,
        counts,
        lim.radius,
        planner.reach,
        cfg.safety_margin,
        planner._stop,
    )
    here, blocked = got[0], got[1]
    for b in range(2):
        arcs, heading, length = planner.rollouts(tuple(velocity[b]))
        cloud = np.column_stack((px[b, : counts[b]], py[b, : counts[b]], np.zeros(counts[b])))
        obstacles = ObstacleGeometry(cloud, np.zeros((0, 4)))
        free = obstacles.clearance(np.zeros(2)) - lim.radius
        sight_free = obstacles.clearance(sight_line(goal[b], planner.reach)) - lim.radius
        clearance = obstacles.clearance(arcs) - lim.radius
        moving_goal = goal[b] + np.outer(planner._times, drift[b])
        threshold = np.array([min(cfg.safety_margin, free - 1e-3)])
        parts = free_parts(
            arcs[None],
            heading[None],
            length[None],
            clearance[None],
            threshold,
            moving_goal[None],
            planner._v,
            velocity[b : b + 1, 0],
            planner._stop,
        )
        admissible, end, heading_end, to_goal, goal_cost, tightest, widest = (p[0] for p in parts)
        goal_heading = np.arctan2(to_goal[:, 1], to_goal[:, 0])
        assert here[b] == free and blocked[b] == (sight_free <= 0.02).any()
        expected = (admissible, end, heading_end, goal_heading, goal_cost, tightest, widest)
        for g, e in zip(got[2:], expected, strict=True):
            assert_equal_to_the_numpy_planner(g[b], e)
    assert here[1] < cfg.safety_margin < here[0]


def test_dwa_choice_equals_the_numpy_scoring():
    """Random rollout scores: rows with a static and a moving goal, costs on both sides of
    0.3 m, inadmissible rollouts (the cheapest of them must not win), a boxed-in row (the
    most open rollout) and a tie (the first wins, as argmin)."""
    rng = np.random.default_rng(6)
    b, n = 4, 40
    goal_cost = rng.uniform(0.0, 1.0, (b, n))
    goal_heading, heading_end = rng.uniform(-4, 4, (2, b, n))
    drift = np.array([[0.0, 0.0], [0.4, -0.3], [0.0, 0.0], [0.01, 0.02]])
    goal_speed = np.hypot(drift[:, 0], drift[:, 1])
    tightest, widest = rng.uniform(0, 1, (2, b, n))
    admissible = rng.uniform(size=(b, n)) < 0.7
    admissible[2] = False  # boxed in
    v = rng.uniform(-0.2, 0.8, n)
    desired = np.array([0.5, 0.8, 0.3, 0.1])
    weights, comfort = np.array([1.0, 0.3, 0.6, 0.3]), 0.5
    goal_cost[0, 5], admissible[0, 5] = -1.0, False  # the cheapest, but not admissible
    best, boxed = dwa_choice(
        goal_cost,
        goal_heading,
        heading_end,
        drift,
        goal_speed,
        tightest,
        widest,
        admissible,
        v,
        desired,
        weights,
        comfort,
    )
    error = np.abs(np.angle(np.exp(1j * (goal_heading - heading_end))))
    along = np.arctan2(drift[:, 1], drift[:, 0])[:, None] - heading_end
    near = goal_cost < 0.3
    moving = (goal_speed > 0.05)[:, None]
    error = np.where(near, np.where(moving, np.abs(np.angle(np.exp(1j * along))), 0.0), error)
    cost = (
        weights[0] * goal_cost
        + weights[1] * error
        + weights[2] * np.maximum(comfort - tightest, 0.0)
        + weights[3] * np.abs(desired[:, None] - v)
    )
    cost = np.where(admissible, cost, np.inf)
    expected = np.where(~admissible.any(1), widest.argmax(1), cost.argmin(1))
    np.testing.assert_array_equal(best, expected)
    np.testing.assert_array_equal(boxed, [False, False, True, False])
    assert best[0] != 5 and near.any() and (~near).any()
    tied = np.ones((1, 3))  # every term equal: the first target
    first, _ = dwa_choice(
        tied,
        tied,
        tied,
        np.zeros((1, 2)),
        np.zeros(1),
        tied,
        tied,
        tied > 0,
        np.ones(3),
        np.ones(1),
        weights,
        comfort,
    )
    assert first[0] == 0


def test_lidar_points_equal_the_numpy_formulas_exactly():
    """Returns closer than the reach, in ray order, as radius-0 circles; misses (the full
    range, or within 1e-9 m of it) and returns at or beyond the reach give none."""
    rng = np.random.default_rng(4)
    angles = ray_angles(64, 2 * np.pi)
    for _ in range(50):
        ranges = rng.uniform(0.05, 8.0, 64)
        ranges[rng.random(64) < 0.3] = 8.0
        ranges[0], ranges[1], ranges[2] = 8.0 - 5e-10, 3.0, np.nextafter(3.0, 0.0)
        keep = (ranges < 8.0 - 1e-9) & (ranges < 3.0)
        want = np.zeros((int(keep.sum()), 3))
        want[:, 0] = ranges[keep] * np.cos(angles[keep])
        want[:, 1] = ranges[keep] * np.sin(angles[keep])
        got = lidar_points(ranges, angles, 8.0, 3.0)
        assert got.circles.tobytes() == want.tobytes()
        assert got.segments.shape == (0, 4)
    assert len(lidar_points(np.full(64, 8.0), angles, 8.0, 8.0).circles) == 0
    # a reach beyond the range: only the 1e-9 m margin tells a miss from a far return
    ranges = np.array([8.0 - 5e-10, 8.0 - 5e-7, 8.0, 7.0])
    got = lidar_points(ranges, angles[:4], 8.0, 10.0).circles
    np.testing.assert_array_equal(got[:, 0], ranges[[1, 3]] * np.cos(angles[[1, 3]]))
