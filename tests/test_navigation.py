"""The navigation stack drives to goals around obstacles; it is not a straight-line controller."""

import numpy as np
import pytest

from fa_marl.config import ConfigError, default_person, default_robot
from fa_marl.envs.costmap import CostToGo, line_of_sight
from fa_marl.envs.geometry import ObstacleGeometry
from fa_marl.envs.navigation_check import check_config, run_case
from fa_marl.envs.planner import DWAPlanner, PlannerConfig

NO_OBSTACLES = ObstacleGeometry(np.zeros((0, 3)), np.zeros((0, 4)))


def _drive(planner, goal_world, obstacles_world, steps=150, dt=0.1):
    """A unicycle integrating the planner's commands (accel-limited like the world)."""
    pose = np.zeros(3)
    v = w = 0.0
    path = [pose.copy()]
    lim = planner.limits
    for _ in range(steps):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        goal = (goal_world - pose[:2]) @ rot
        circles = obstacles_world.copy()
        circles[:, :2] = (circles[:, :2] - pose[:2]) @ rot
        v_cmd, w_cmd = planner.plan(goal, ObstacleGeometry(circles, np.zeros((0, 4))), (v, w))
        v += np.clip(v_cmd - v, -lim.max_accel * dt, lim.max_accel * dt)
        w += np.clip(w_cmd - w, -lim.max_turn_accel * dt, lim.max_turn_accel * dt)
        pose = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), w])
        path.append(pose.copy())
    return np.array(path)


def test_free_space_goal_is_reached():
    planner = DWAPlanner(default_robot(), 0.1)
    path = _drive(planner, np.array([4.0, 2.0]), np.zeros((0, 3)))
    assert np.linalg.norm(path[-1, :2] - [4.0, 2.0]) < 0.2


def test_goes_around_an_obstacle_on_the_straight_line():
    planner = DWAPlanner(default_robot(), 0.1)
    obstacle = np.array([[2.5, 0.0, 0.5]])
    path = _drive(planner, np.array([5.0, 0.0]), obstacle, steps=200)
    assert np.linalg.norm(path[-1, :2] - [5.0, 0.0]) < 0.2
    clearance = np.hypot(path[:, 0] - 2.5, path[:, 1]) - 0.5 - planner.limits.radius
    assert clearance.min() > 0.0  # never touched it
    assert np.abs(path[:, 1]).max() > 0.5  # a straight-line controller would have hit it


def test_person_cruises_at_its_speed():
    planner = DWAPlanner(default_person(), 0.1, cruise_speed=0.5)
    path = _drive(planner, np.array([30.0, 0.0]), np.zeros((0, 3)), steps=100)
    speed = np.linalg.norm(np.diff(path[-20:, :2], axis=0), axis=1).mean() / 0.1
    assert speed == pytest.approx(0.5, abs=0.06)


def test_cost_to_go_routes_around_a_wall():
    wall = ObstacleGeometry(np.zeros((0, 3)), np.array([[1.0, -1.5, 1.0, 1.5]]))
    goal = np.array([2.5, 0.0])
    assert not line_of_sight(goal, wall, 0.3, reach=5.0)
    assert line_of_sight(np.array([0.0, 2.0]), wall, 0.3, reach=5.0)
    cost = CostToGo(goal, wall, inflation=0.3, half_width=4.0, resolution=0.1)
    # Straight-line distance from the origin is 2.5; around the wall's end it is longer.
    assert cost(np.zeros(2)) > 3.5
    assert cost(np.array([2.0, 0.0])) == pytest.approx(0.5, abs=0.15)


def test_cost_to_go_equals_dijkstra_on_the_free_cells():
    """The relaxation sweeps converge to the shortest 8-connected path lengths over the
    free cells, from seeds within 0.75 m of the goal at their straight distance: Dijkstra
    with a heap, written here from the definition; the descent heading of every reachable
    cell points at a neighbour through which that length is reached."""
    import heapq

    circles = np.array([[1.2, 0.3, 0.4], [-0.5, 1.5, 0.5], [0.4, -1.4, 0.3]])
    obstacles = ObstacleGeometry(circles, np.array([[1.5, -1.0, 0.6, 1.2]]))
    goal, half, res, inflation = np.array([2.4, 0.2]), 3.0, 0.3, 0.27
    cost = CostToGo(goal, obstacles, inflation, half_width=half, resolution=res)
    n = int(round(2 * half / res))
    centres = -half + res * (np.arange(n) + 0.5)
    xx, yy = np.meshgrid(centres, centres, indexing="ij")
    free = ~obstacles.occupied(np.stack((xx, yy), -1), inflation)
    distance = np.full((n, n), np.inf)
    heap = []
    for i, j in zip(*np.nonzero(free)):
        d = float(np.hypot(xx[i, j] - goal[0], yy[i, j] - goal[1]))  # the goal is inside
        if d < 0.75:
            distance[i, j] = d
            heap.append((d, int(i), int(j)))
    heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > distance[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if (di or dj) and 0 <= a < n and 0 <= b < n and free[a, b]:
                    step = d + res * float(np.hypot(di, dj))
                    if step < distance[a, b]:
                        distance[a, b] = step
                        heapq.heappush(heap, (step, a, b))
    reachable = np.isfinite(distance)
    assert reachable.sum() > 0.5 * free.sum()  # a real test: most free cells are reached
    np.testing.assert_array_equal(np.isfinite(cost.grid), reachable)
    np.testing.assert_allclose(cost.grid[reachable], distance[reachable], atol=1e-9)
    for i, j in zip(*np.nonzero(reachable & (distance > 0.75))):
        heading = cost._descent[i, j]
        a, b = i + int(round(np.cos(heading))), j + int(round(np.sin(heading)))
        through = distance[a, b] + res * float(np.hypot(a - i, b - j))
        assert through == pytest.approx(distance[i, j], abs=1e-9)


def test_moving_goal_is_kept_up_with():
    planner = DWAPlanner(default_robot(), 0.1)
    at_goal = np.array([0.05, 0.0])
    assert planner.plan(at_goal, NO_OBSTACLES, (0.5, 0.0)) == (0.0, 0.0)  # static: stop
    v_cmd, _ = planner.plan(at_goal, NO_OBSTACLES, (0.5, 0.0), np.array([0.5, 0.0]))
    assert v_cmd >= 0.4  # the goal walks on at 0.5 m/s: keep going


def test_the_planner_stops_only_strictly_within_the_tolerance_of_a_slow_goal():
    """Closer than ``goal_tolerance`` (0.1 m) to a goal slower than 0.05 m/s: stop. At
    exactly 0.1 m, or with the goal at exactly 0.05 m/s, the planner still drives."""
    planner = DWAPlanner(default_robot(), 0.1)
    assert planner.plan(np.array([0.0999, 0.0]), NO_OBSTACLES, (0.3, 0.0)) == (0.0, 0.0)
    v_cmd, _ = planner.plan(np.array([0.1, 0.0]), NO_OBSTACLES, (0.3, 0.0))
    assert v_cmd > 0.0
    slow = np.array([0.05, 0.0])
    v_cmd, _ = planner.plan(np.array([0.05, 0.0]), NO_OBSTACLES, (0.3, 0.0), slow)
    assert v_cmd > 0.0


@pytest.mark.parametrize("source", ["lidar", "ground_truth"])
def test_arrival_rate_in_cluttered_scenes(source):
    """A small sample of the 200-case check (python -m fa_marl.envs.navigation_check)."""
    results = [run_case(seed, check_config(source)) for seed in range(24)]
    assert not any(r.collided for r in results)
    assert sum(r.arrived for r in results) >= 22


def _points(xy) -> ObstacleGeometry:
    """Lidar-like obstacles: circles of radius 0 at the points (P, 2), agent frame."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    return ObstacleGeometry(np.column_stack((xy, np.zeros(len(xy)))), np.zeros((0, 4)))


def test_turn_out_turns_toward_the_open_direction_nearest_the_goal():
    """One point 0.4 m away at -75 deg: a 0.1 m step closes in on it unless it leaves at
    more than about 83 deg from it (the law of cosines), so of the recovery's 24 directions
    (15 deg apart) 15 deg is the open one nearest a goal straight ahead, and a goal at 30
    deg is open itself; the turn rate is 3 per rad of it, under the robot's 1.8 rad/s
    limit."""
    planner = DWAPlanner(default_robot(), 0.1)
    bearing = np.radians(-75.0)
    obstacles = _points([0.4 * np.cos(bearing), 0.4 * np.sin(bearing)])
    here = 0.4 - planner.limits.radius
    v, w = planner._turn_out(np.array([3.0, 0.0]), obstacles, here, 0.0)
    assert v == 0.0 and w == pytest.approx(3.0 * np.radians(15.0))
    at_30 = 2.0 * np.array([np.cos(np.radians(30.0)), np.sin(np.radians(30.0))])
    v, w = planner._turn_out(at_30, obstacles, here, 0.0)  # its own direction is open
    assert v == 0.0 and w == pytest.approx(3.0 * np.radians(30.0))


def test_turn_out_keeps_turning_the_way_it_turns_and_creeps_when_facing_open_space():
    """A point 0.4 m dead ahead opens only directions 90 deg or more from it: +-90 deg tie
    for a goal ahead, and the current turn picks the side (at the turn-rate limit). With the
    point behind, the goal's own direction is open: creep forward at 0.1 m/s, unless already
    turning (the 0.5 bonus for the turning side outweighs 15 deg of alignment); ringed in by
    points, nothing opens: stand still."""
    planner = DWAPlanner(default_robot(), 0.1)
    limit, here, goal = (
        planner.limits.max_turn_rate,
        0.4 - planner.limits.radius,
        np.array([3.0, 0.0]),
    )
    ahead = _points([0.4, 0.0])
    assert planner._turn_out(goal, ahead, here, 1.0) == (0.0, limit)
    assert planner._turn_out(goal, ahead, here, -1.0) == (0.0, -limit)
    behind = _points([-0.4, 0.0])
    assert planner._turn_out(goal, behind, here, 0.0) == (0.1, 0.0)
    assert planner._turn_out(goal, behind, here, 1.0) == (0.0, pytest.approx(np.pi / 4))
    angles = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    ring = _points(np.column_stack((0.4 * np.cos(angles), 0.4 * np.sin(angles))))
    assert planner._turn_out(goal, ring, here, 1.0) == (0.0, 0.0)


def test_planning_on_points_and_on_primitives_agree():
    """The same lidar points given as primitives (radius-0 circles beside a far-away segment,
    so the planner takes its ``ObstacleGeometry.clearance`` path, not the compiled one): the
    same commands in random scenes with static and moving goals, blocked and open lines of
    sight, agents inside the safety margin (the two paths differ only in how they round a
    distance: hypot against the root of a sum of squares, so a near tie may break the other
    way)."""
    planner = DWAPlanner(default_robot(), 0.1)
    far = np.array([[50.0, 50.0, 51.0, 50.0]])
    rng = np.random.default_rng(3)
    same, blocked = 0, 0
    for case in range(60):
        points = rng.uniform(-3, 3, (rng.integers(5, 40), 2))
        points = points[np.hypot(points[:, 0], points[:, 1]) > 0.45]
        if case % 3 == 0:  # one point 6 or 1 cm from the body: inside the safety margin
            angle, near = rng.uniform(-np.pi, np.pi), 0.31 if case % 2 else 0.26
            points = np.vstack((points, [near * np.cos(angle), near * np.sin(angle)]))
        goal = rng.uniform(-4, 4, 2)
        goal_velocity = rng.uniform(-0.5, 0.5, 2) if case % 2 else None
        velocity = (float(rng.uniform(-0.2, 0.8)), float(rng.uniform(-1.5, 1.5)))
        on_points = planner.plan(goal, _points(points), velocity, goal_velocity)
        circles = np.column_stack((points, np.zeros(len(points))))
        primitives = ObstacleGeometry(circles, far)
        assert not primitives.is_point_cloud()
        same += on_points == planner.plan(goal, primitives, velocity, goal_velocity)
        blocked += not line_of_sight(goal, _points(points), planner.limits.radius + 0.02, 2.35)
    assert same >= 58 and blocked >= 10


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"horizon": 0.0, "rollout_dt": 0.0}, "horizon > 0"),
        ({"rollout_dt": 0.0}, "0 < rollout_dt <= horizon"),
        ({"rollout_dt": 2.01}, "0 < rollout_dt <= horizon"),
        ({"n_speeds": 1}, "n_speeds >= 2"),
        ({"n_turns": 1}, "n_turns >= 2"),
        ({"safety_margin": -0.01}, "safety_margin >= 0"),
        ({"goal_tolerance": 0.0}, "goal_tolerance > 0"),
    ],
)
def test_planner_config_refuses_what_cannot_plan(changes, message):
    with pytest.raises(ConfigError, match=rf"^planner needs .*{message}"):
        DWAPlanner(default_robot(), 0.1, PlannerConfig(**changes))


def test_planner_config_accepts_its_limits():
    """One rollout point over the whole horizon, two samples per axis, no margin; a
    horizon under a second."""
    limits = {"rollout_dt": 2.0, "n_speeds": 2, "n_turns": 2, "safety_margin": 0.0}
    planner = DWAPlanner(default_robot(), 0.1, PlannerConfig(**limits))
    assert len(planner._v) == 4 and len(planner._times) == 1
    short = DWAPlanner(default_robot(), 0.1, PlannerConfig(horizon=0.5, rollout_dt=0.25))
    np.testing.assert_allclose(short._times, [0.25, 0.5])


def test_standing_still_short_of_the_goal_calls_the_turn_out(monkeypatch):
    """When DWA's best is to stand still (forced here), the agent below 0.05 m/s and the
    goal farther than 3 goal tolerances (0.3 m), the recovery runs instead: in free space,
    facing the goal, it creeps forward. At 0.3 m, or already at 0.05 m/s, DWA's choice
    stands."""
    planner = DWAPlanner(default_robot(), 0.1)
    still = int(np.argmin(np.abs(planner._v) + np.abs(planner._w)))  # v within 1e-16 of 0
    monkeypatch.setattr(planner, "choose", lambda *_: (np.array([still]), np.array([False])))
    ahead = np.array([1.0, 0.0])
    assert planner.plan(0.35 * ahead, NO_OBSTACLES, (0.0, 0.0)) == (0.1, 0.0)
    assert planner.plan(0.35 * ahead, NO_OBSTACLES, (0.049, 0.0)) == (0.1, 0.0)
    three_tolerances = 3 * planner.config.goal_tolerance
    dwa = (pytest.approx(0.0, abs=1e-12), 0.0)
    assert planner.plan(three_tolerances * ahead, NO_OBSTACLES, (0.0, 0.0)) == dwa
    assert planner.plan(0.35 * ahead, NO_OBSTACLES, (0.05, 0.0)) == dwa


@pytest.mark.parametrize(
    "distance, goal_speed, speed",
    [(0.05, 0.0, 0.2), (0.1, 0.0, 0.4), (1.0, 0.0, 0.8), (0.05, 0.3, 0.6)],
)
def test_the_desired_speed_stops_at_the_goal_braking_at_half_the_limit(distance, goal_speed, speed):
    """Rollouts equal in everything but their speed: the choice is the target speed nearest
    the desired one, the speed from which braking at half the acceleration limit stops at
    the goal, v^2 = 2 (a / 2) d, plus the goal's own speed, at most the cruise speed (1.5
    m/s^2 here: 0.27, 0.39, 1.22 -> 0.8 and 0.57 m/s)."""
    planner = DWAPlanner(default_robot(), 0.1)
    a = planner.limits.max_accel
    desired = min(planner.cruise_speed, goal_speed + np.sqrt(2 * (a / 2) * distance))
    assert abs(desired - speed) < 0.1 - 0.02  # the nearest target speed, clearly
    n = len(planner._v)
    same = np.ones((1, n))
    best, boxed = planner.choose(
        same,
        np.zeros((1, n)),
        np.zeros((1, n)),
        np.zeros((1, 2)),
        np.array([goal_speed]),
        same,
        same,
        same > 0,
        np.array([distance]),
    )
    assert not boxed[0] and planner._v[best[0]] == pytest.approx(speed)


def test_turn_out_aligns_with_a_goal_off_the_axis_and_weighs_its_turn_by_half():
    """The point 0.4 m behind leaves every direction within about 97 deg of the heading
    open. A goal at -60 deg while turning left: the goal's own direction (alignment 1)
    beats the left side's best, 15 deg (cos 75 deg + the 0.5 bonus = 0.76), so the
    recovery turns right at the limit."""
    planner = DWAPlanner(default_robot(), 0.1)
    goal = 2.0 * np.array([np.cos(np.radians(-60.0)), np.sin(np.radians(-60.0))])
    here = 0.4 - planner.limits.radius
    v, w = planner._turn_out(goal, _points([-0.4, 0.0]), here, 1.0)
    assert v == 0.0 and w == -planner.limits.max_turn_rate


def test_turn_out_counts_a_step_along_a_wall_as_open():
    """A dense wall of points 0.4 m to the right, parallel to the heading: a step straight
    on keeps the clearance (the 1 mm tolerance), so a goal ahead means creeping forward."""
    planner = DWAPlanner(default_robot(), 0.1)
    wall = _points(np.column_stack((np.arange(-150, 151) * 0.01, np.full(301, -0.4))))
    here = float(wall.clearance(np.zeros(2))) - planner.limits.radius
    assert planner._turn_out(np.array([3.0, 0.0]), wall, here, 0.0) == (0.1, 0.0)


def test_the_planner_samples_the_documented_targets():
    """The robot's DWA targets written out from the defaults: 7 speeds evenly from the
    reverse limit (-0.4 m/s) to the top speed (0.8), 11 turn rates at 1.8 rad/s times
    sign(u) u^2 for u evenly in [-1, 1], every speed with every turn rate (speed-major);
    check points every 0.25 s to the 2 s horizon; the reach, 0.8 m/s x 2 s + the 0.25 m
    body + the 0.5 m comfort clearance; braking from one control step's speed change at
    1.5 m/s^2; slew limits reached by each check interval's middle."""
    planner = DWAPlanner(default_robot(), 0.1)
    speeds = [-0.4, -0.2, 0.0, 0.2, 0.4, 0.6, 0.8]
    turns = 1.8 * np.array([-1, -0.64, -0.36, -0.16, -0.04, 0, 0.04, 0.16, 0.36, 0.64, 1])
    np.testing.assert_allclose(planner._v, np.repeat(speeds, 11), atol=1e-12)
    np.testing.assert_allclose(planner._w, np.tile(turns, 7), atol=1e-12)
    times = [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    np.testing.assert_allclose(planner._times, times)
    assert planner.reach == pytest.approx(2.35)
    np.testing.assert_allclose(planner._stop, [0.15, 0.1, 3.0])
    np.testing.assert_allclose(planner._v_step, 1.5 * (np.array(times) - 0.125))
    np.testing.assert_allclose(planner._w_step, 4.0 * (np.array(times) - 0.125))
    person = DWAPlanner(default_person(), 0.1, cruise_speed=0.5)  # no reverse, cruising
    np.testing.assert_allclose(np.unique(person._v), np.arange(7) / 12)  # 0 to 0.5 m/s
    assert person.reach == pytest.approx(0.6 * 2 + 0.2 + 0.5)  # its limit, not its cruise


def test_the_primitives_path_computes_the_compiled_paths_rollout_parts():
    """What ``plan`` scores, from lidar points through the compiled kernels and from the
    same points as primitives through ``ObstacleGeometry.clearance``: free space here, the
    blocked line of sight, and per rollout admissibility, end, heading, the goal's bearing,
    goal cost and clearances, to rounding; in random scenes with agents up to 1 cm from a
    point and moving goals."""
    planner = DWAPlanner(default_robot(), 0.1)
    far = np.array([[50.0, 50.0, 51.0, 50.0]])
    rng = np.random.default_rng(8)
    seen = {"blocked": 0, "open": 0, "inadmissible": 0, "near": 0}
    for case in range(60):
        points = rng.uniform(-2.5, 2.5, (rng.integers(3, 20), 2))
        points = points[np.hypot(points[:, 0], points[:, 1]) > 0.45]
        if case % 3:  # one point 1-10 cm from the body
            near, angle = rng.uniform(0.26, 0.35), rng.uniform(-np.pi, np.pi)
            points = np.vstack((points, [near * np.cos(angle), near * np.sin(angle)]))
        goal = rng.uniform(-4, 4, 2)
        drift = rng.uniform(-0.5, 0.5, 2) if case % 2 else np.zeros(2)
        velocity = (float(rng.uniform(-0.2, 0.8)), float(rng.uniform(-1.5, 1.5)))
        distance = float(np.hypot(goal[0], goal[1]))
        compiled = planner._parts_on_points(
            goal, distance, drift, _points(points).circles, velocity
        )
        circles = np.column_stack((points, np.zeros(len(points))))
        primitives = planner._parts_on_geometry(
            goal, drift, ObstacleGeometry(circles, far), velocity
        )
        assert compiled[1] == primitives[1]  # blocked
        np.testing.assert_array_equal(compiled[2], primitives[2])  # admissible
        for got, expected in zip(compiled[3:], primitives[3:], strict=True):
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        assert compiled[0] == pytest.approx(primitives[0], abs=1e-12)
        seen["blocked" if compiled[1] else "open"] += 1
        seen["inadmissible"] += not compiled[2].all()
        seen["near"] += compiled[0] < planner.config.safety_margin
    assert min(seen.values()) >= 5, seen
