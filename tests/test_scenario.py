"""The scenario generator's documented distribution, read back from what it draws: each
route shape's parameters (recovered from the route's headings), the start offsets, the
arena's wall margin, and every obstacle's size, gap and motion against the config's ranges
over many seeds (so a range drawn narrower or wider than documented shows). Fast on
purpose: the module's mutation selection."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, ConfigError, EnvConfig, ScenarioConfig
from fa_marl.envs.scenario import ROUTE_STEP, Scenario, generate_scenario, robot_offset, route_shape

SC = ScenarioConfig()


def headings(route: np.ndarray) -> np.ndarray:
    """The heading (rad) of each route step, unwrapped."""
    steps = np.diff(route, axis=0)
    return np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))


def arc_lengths(route: np.ndarray) -> np.ndarray:
    """The arc length (m) at the start of each step."""
    return ROUTE_STEP * np.arange(len(route) - 1)


@pytest.mark.parametrize("route_type", ROUTE_TYPES)
def test_every_route_starts_at_the_origin_in_steps_of_a_tenth(route_type):
    rng = np.random.default_rng(0)
    route = route_shape(SC, route_type, rng)
    assert route.shape == (math.ceil(SC.route_length / ROUTE_STEP) + 1, 2)
    np.testing.assert_array_equal(route[0], [0.0, 0.0])
    np.testing.assert_allclose(np.hypot(*np.diff(route, axis=0).T), ROUTE_STEP, rtol=1e-12)


def test_a_straight_route_runs_along_x():
    route = route_shape(SC, "straight", np.random.default_rng(0))
    np.testing.assert_allclose(route[:, 0], ROUTE_STEP * np.arange(len(route)), rtol=1e-12)
    np.testing.assert_array_equal(route[:, 1], 0.0)


@pytest.mark.parametrize(("route_type", "sign"), [("left_curve", 1.0), ("right_curve", -1.0)])
def test_a_curve_goes_straight_then_turns_at_a_constant_radius_of_4_to_8_m(route_type, sign):
    radii, straights = [], []
    for seed in range(60):
        route = route_shape(SC, route_type, np.random.default_rng(seed))
        heading, s = headings(route), arc_lengths(route)
        turning = np.flatnonzero(np.abs(heading) > 1e-12)
        first = turning[0]
        np.testing.assert_allclose(heading[:first], 0.0, atol=1e-12)
        assert np.all(sign * heading[turning] > 0)
        slope = np.diff(heading[first:]) / ROUTE_STEP  # rad per m: 1 / radius
        np.testing.assert_allclose(slope, slope[0], rtol=1e-9)
        radii.append(sign / slope[0])
        straights.append(s[first] - sign * heading[first] * radii[-1])  # where it turns
    assert 4.0 <= min(radii) < 4.3 and 7.7 < max(radii) <= 8.0
    assert 1.0 <= min(straights) < 1.2 and 2.8 < max(straights) <= 3.0


def test_a_zigzag_alternates_legs_of_2_5_to_4_m_at_0_5_to_0_8_rad():
    legs, angles, first_signs = [], [], set()
    for seed in range(60):
        route = route_shape(SC, "zigzag", np.random.default_rng(seed))
        heading = headings(route)
        angle = abs(heading[0])
        np.testing.assert_allclose(np.abs(heading), angle, rtol=1e-9)
        switches = np.flatnonzero(np.diff(np.sign(heading)) != 0) + 1
        assert len(switches) >= 3
        leg = ROUTE_STEP * switches[0]
        np.testing.assert_allclose(np.diff(switches) * ROUTE_STEP, leg, atol=ROUTE_STEP + 1e-9)
        legs.append(leg)
        angles.append(angle)
        first_signs.add(float(np.sign(heading[0])))
    assert first_signs == {-1.0, 1.0}  # either way first
    assert 2.5 <= min(legs) < 2.7 and 3.8 < max(legs) <= 4.1
    assert 0.5 <= min(angles) < 0.53 and 0.77 < max(angles) <= 0.8


def test_a_random_route_turns_by_at_most_a_right_angle_every_leg_of_its_period():
    config = replace(SC, person_speed=0.5, random_heading_period=5.0)  # legs of 2.5 m
    turns = []
    for seed in range(40):
        route = route_shape(config, "random", np.random.default_rng(seed))
        heading = headings(route)
        legs = heading.reshape(-1, 25)  # 150 steps: 6 legs of 25 steps
        np.testing.assert_allclose(legs, legs[:, :1].repeat(25, 1), atol=1e-9)
        np.testing.assert_allclose(legs[0], 0.0, atol=1e-12)  # the first leg along +x
        turns.extend(np.diff(legs[:, 0]))
    turns = np.array(turns)
    assert np.abs(turns).max() <= math.pi / 2
    assert turns.min() < -1.3 and turns.max() > 1.3


def test_an_unknown_route_type_is_named():
    with pytest.raises(ConfigError, match="'spiral'"):
        route_shape(SC, "spiral", np.random.default_rng(0))


def test_robot_offsets_by_hand():
    config = replace(SC, start_offset=2.0, far_distance=5.0)
    rng = np.random.default_rng(0)
    expected = {"ahead": (2, 0), "behind": (-2, 0), "beside_left": (0, 2), "beside_right": (0, -2)}
    for placement, offset in expected.items():
        np.testing.assert_array_equal(robot_offset(config, placement, rng), offset)
    far = np.array([robot_offset(config, "far", rng) for _ in range(200)])
    np.testing.assert_allclose(np.hypot(*far.T), 5.0, rtol=1e-12)
    bearings = np.arctan2(far[:, 1], far[:, 0])
    assert bearings.min() < -3.0 and bearings.max() > 3.0  # the whole circle


def scenarios(n: int, **scenario) -> list[Scenario]:
    config = EnvConfig(scenario=ScenarioConfig(**scenario))
    return [generate_scenario(config, seed) for seed in range(n)]


def test_routes_and_starts_keep_a_metre_from_the_walls_and_use_the_arena():
    lows, highs = [], []
    for sc in scenarios(40, n_obstacles=(0, 0)):
        points = np.concatenate((sc.route, sc.robot_start[None, :2]))
        lows.append(points.min())
        highs.append(points.max())
    assert min(lows) >= 1.0 - 1e-9 and max(highs) <= 20.0 - 1.0 + 1e-9
    assert min(lows) < 1.3 and max(highs) > 18.7  # placed anywhere that fits


def test_a_route_that_does_not_fit_the_arena_is_named():
    config = EnvConfig(
        scenario=ScenarioConfig(arena_size=8.0, route_length=40.0, n_obstacles=(0, 0))
    )
    with pytest.raises(ConfigError, match="straight route of 40.0 m does not fit a 8.0 m"):
        generate_scenario(
            config.replace(scenario=replace(config.scenario, route_type="straight")), 0
        )


def test_route_types_and_placements_are_drawn_from_all_when_not_set():
    drawn = scenarios(80, n_obstacles=(0, 0))
    assert {sc.route_type for sc in drawn} == set(ROUTE_TYPES)
    assert {sc.start_placement for sc in drawn} == set(START_PLACEMENTS)
    fixed = scenarios(5, route_type="zigzag", start_placement="far", n_obstacles=(0, 0))
    assert {(sc.route_type, sc.start_placement) for sc in fixed} == {("zigzag", "far")}


def _bounds(sc: Scenario) -> list[tuple[float, float, float]]:
    out = [(x, y, r) for x, y, r in sc.circles]
    out += [(x, y, 0.5 * math.hypot(w, h)) for x, y, w, h, _ in sc.boxes]
    out += [(x, y, r + a) for x, y, r, a, _, _ in sc.moving]
    return out


def test_obstacles_follow_the_configs_ranges_and_gaps():
    config = ScenarioConfig(n_obstacles=(2, 6), n_moving_obstacles=2)
    drawn = scenarios(60, **{k: getattr(config, k) for k in ("n_obstacles", "n_moving_obstacles")})
    counts, radii, sides, amplitudes, fractions = [], [], [], [], []
    for sc in drawn:
        counts.append(len(sc.circles) + len(sc.boxes))
        assert len(sc.moving) == 2
        radii.extend(sc.circles[:, 2])
        radii.extend(sc.moving[:, 2])
        sides.extend(sc.boxes[:, 2:4].ravel())
        amplitudes.extend(sc.moving[:, 3])
        np.testing.assert_allclose(sc.moving[:, 5], 0.3 / sc.moving[:, 3])  # peak 0.3 m/s
        assert (
            np.abs(sc.moving[:, 4]).max() <= math.pi
            and np.abs(sc.boxes[:, 4]).max(initial=0.0) <= math.pi
        )
        fractions.append(len(sc.boxes) / max(counts[-1], 1))
        bounds = _bounds(sc)
        for i, (x, y, r) in enumerate(bounds):
            assert min(x, y, 20.0 - x, 20.0 - y) >= r + config.min_gap  # off the walls
            for start, agent in ((sc.robot_start, 0.25), (sc.person_start, 0.25)):
                gap = math.hypot(x - start[0], y - start[1])
                assert gap >= r + agent + config.start_clearance  # the larger agent's radius
            gap = math.hypot(x - sc.route[-1, 0], y - sc.route[-1, 1])
            assert gap >= r + 0.25 + config.start_clearance  # the route's end stays free
            route_gap = np.hypot(sc.route[:, 0] - x, sc.route[:, 1] - y).min()
            assert route_gap >= r + config.route_clearance
            assert route_gap <= 2 * math.sqrt(2) * config.corridor_half_width  # near the route
            for x2, y2, r2 in bounds[i + 1 :]:
                assert math.hypot(x - x2, y - y2) >= r + r2 + config.min_gap
    assert set(counts) == set(range(2, 7))  # both ends of the inclusive range
    assert 0.15 <= min(radii) < 0.18 and 0.42 < max(radii) <= 0.45
    assert 0.3 <= min(sides) < 0.35 and 1.15 < max(sides) <= 1.2
    assert 0.5 <= min(amplitudes) < 0.6 and 1.4 < max(amplitudes) <= 1.5
    assert 0.35 < np.mean(fractions) < 0.65  # half of them boxes


def test_the_box_fraction_and_obstacle_count_are_the_configs():
    only_boxes = scenarios(5, n_obstacles=(3, 3), box_fraction=1.0)
    assert all(len(sc.boxes) == 3 and not len(sc.circles) for sc in only_boxes)
    only_circles = scenarios(5, n_obstacles=(3, 3), box_fraction=0.0)
    assert all(len(sc.circles) == 3 and not len(sc.boxes) for sc in only_circles)
    empty = scenarios(3, n_obstacles=(0, 0))
    for sc in empty:
        assert sc.circles.shape == (0, 3) and sc.boxes.shape == (0, 5) and sc.moving.shape == (0, 6)
        assert sc.n_obstacles == 0 and sc.box_segments().shape == (0, 4)


def test_a_crowded_corridor_widens_rather_than_failing_and_an_impossible_one_is_named():
    # 8 obstacles 1.1 m apart, 0.6 m off the route and within 0.8 m (per axis) of a route
    # point rarely fit: the second half of the tries places them up to twice as far out
    narrow = scenarios(5, n_obstacles=(8, 8), corridor_half_width=0.8)
    assert all(sc.n_obstacles == 8 for sc in narrow)
    assert any(
        np.hypot(sc.route[:, 0] - x, sc.route[:, 1] - y).min() > 0.8 * math.sqrt(2)
        for sc in narrow
        for x, y, _ in _bounds(sc)
    )
    with pytest.raises(ConfigError, match=r"only \d+ of 12 obstacles with min_gap 1.1 m in a 20.0"):
        scenarios(1, n_obstacles=(12, 12), corridor_half_width=0.3)  # too close to the route


def test_box_segments_and_obstacle_count_by_hand():
    sc = scenarios(1, n_obstacles=(0, 0))[0]
    boxed = replace(
        sc,
        boxes=np.array([[2.0, 3.0, 2.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0, 0.0]]),
        circles=np.array([[5.0, 5.0, 0.2]]),
        moving=np.zeros((2, 6)),
    )
    assert boxed.n_obstacles == 5
    segments = boxed.box_segments()
    assert segments.shape == (8, 4)
    np.testing.assert_allclose(segments[0], [1.0, 2.5, 3.0, 2.5])  # the first box's bottom edge
    np.testing.assert_allclose(segments[7], [-0.5, 0.5, -0.5, -0.5])  # the second's left edge


def test_scenarios_record_their_seed_and_a_placed_route_is_its_shape_moved():
    for seed in (0, 7):
        sc = generate_scenario(EnvConfig(), seed)
        assert sc.seed == seed and isinstance(sc.seed, int)
        assert len(sc.route) == math.ceil(SC.route_length / ROUTE_STEP) + 1
        np.testing.assert_allclose(np.hypot(*np.diff(sc.route, axis=0).T), ROUTE_STEP)


def test_headings_and_shifts_are_drawn_independently_over_the_whole_range():
    drawn = scenarios(60, n_obstacles=(0, 0), n_moving_obstacles=0)
    theta = np.array([sc.person_start[2] for sc in drawn])
    assert theta.min() < -2.5 and theta.max() > 2.5
    # where each route's bounding box sits within the room it had, per axis: two draws
    fractions = []
    for sc in drawn:
        points = np.concatenate((sc.route, sc.robot_start[None, :2]))
        low, high = points.min(0), points.max(0)
        room = 20.0 - 2.0 - (high - low)
        fractions.append((low - 1.0) / room)
    fractions = np.array(fractions)
    assert fractions.min() >= -1e-9 and fractions.max() <= 1 + 1e-9
    assert np.abs(fractions[:, 0] - fractions[:, 1]).max() > 0.3
    for axis in (0, 1):  # each axis's whole room is used
        assert fractions[:, axis].min() < 0.15 and fractions[:, axis].max() > 0.85


def test_a_tight_arena_takes_the_orientations_that_fit_and_uses_all_its_room():
    """An 8 m arena leaves 6 m inside the wall margin; a straight 4.5 m route with the robot
    1.5 m behind its start is a 6 m line: it fits turned away from the axes, with less than a metre
    to spare when near them, and does not fit along them (then another draw is tried)."""
    tight = dict(arena_size=8.0, route_length=4.5, route_type="straight", n_obstacles=(0, 0))
    drawn = scenarios(30, start_placement="behind", **tight)
    extents = []
    for sc in drawn:
        points = np.concatenate((sc.route, sc.robot_start[None, :2]))
        assert points.min() >= 1.0 - 1e-9 and points.max() <= 7.0 + 1e-9
        extents.append(np.ptp(points, axis=0).max())
    assert max(extents) > 5.3  # near an axis: less than a metre of room left
    longer = scenarios(20, start_placement="behind", **{**tight, "route_length": 5.5})
    assert len(longer) == 20  # a 7 m line fits only turned: drawn again until it does


def test_moving_obstacles_and_boxes_point_every_way():
    directions, angles = [], []
    for sc in scenarios(40, n_obstacles=(3, 3), n_moving_obstacles=2):
        directions.extend(sc.moving[:, 4])
        angles.extend(sc.boxes[:, 4])
    for values in (directions, angles):
        assert min(values) < -2.6 and max(values) > 2.6


def test_with_few_obstacles_every_one_lies_within_the_corridor():
    """The corridor widens only after 400 tries per obstacle: two obstacles always fit
    before, so each lies within the corridor's half-width (per axis) of a route point."""
    for sc in scenarios(60, n_obstacles=(2, 2)):
        for x, y, _ in _bounds(sc):
            nearest = np.abs(sc.route - (x, y)).max(1).min()
            assert nearest <= 3.0 + 1e-9


class _Pinned:
    """A seeded generator whose draws of the named shapes return given values."""

    def __init__(self, seed: int, **pinned):
        self._rng = np.random.default_rng(seed)
        self._pinned = pinned

    def uniform(self, low=0.0, high=1.0, size=None):
        if (low, high, size) == (0, 1, 2) and "shift" in self._pinned:
            return np.asarray(self._pinned["shift"], float)
        return self._rng.uniform(low, high, size)

    def choice(self, options):
        return self._pinned.get("choice", self._rng.choice(options))

    def integers(self, *args, **kwargs):
        return self._rng.integers(*args, **kwargs)


@pytest.mark.parametrize("shift", [(0.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.25, 0.75)])
def test_the_shift_places_the_bounding_box_anywhere_in_its_room_by_hand(shift):
    """``_place_route`` puts the route's bounding box (the robot's start included) at the
    low wall margin for a draw of 0, the high one for 1, per axis."""
    from fa_marl.envs.scenario import _place_route

    for seed in range(5):
        route, person, robot = _place_route(SC, "left_curve", "far", _Pinned(seed, shift=shift))
        points = np.concatenate((route, robot[None, :2]))
        low, high = points.min(0), points.max(0)
        room = 20.0 - 2.0 - (high - low)
        np.testing.assert_allclose(low, 1.0 + np.asarray(shift) * room, atol=1e-9)
        np.testing.assert_array_equal(person[:2], route[0])
        assert person[2] == robot[2]


@pytest.mark.parametrize("first", [-1.0, 1.0])
def test_a_zigzags_first_leg_turns_the_way_drawn(first):
    route = route_shape(SC, "zigzag", _Pinned(0, choice=first))
    heading = headings(route)
    assert np.sign(heading[0]) == first
    switch = np.flatnonzero(np.diff(np.sign(heading)) != 0)[0] + 1
    assert np.sign(heading[switch]) == -first


def test_an_obstacle_fits_on_each_bound_by_hand():
    """``_fits``: the wall gap, each start's clearance (a full distance, not one axis) and
    the gap to placed obstacles, each exactly on its bound (allowed) and a hair inside."""
    from fa_marl.envs.scenario import _fits

    sc = replace(SC, min_gap=1.0, start_clearance=1.0)
    agent, bound = 0.25, 0.5
    starts = [(10.0, 10.0)]
    assert _fits(sc, 1.5, 5.0, bound, [], starts, agent)  # 1.5 m off the wall: exactly
    assert not _fits(sc, np.nextafter(1.5, 0.0), 5.0, bound, [], starts, agent)
    assert not _fits(sc, 5.0, 18.6, bound, [], starts, agent)  # the far wall
    assert _fits(sc, 11.75, 10.0, bound, [], starts, agent)  # 1.75 m from the start
    assert not _fits(sc, 11.7, 10.0, bound, [], starts, agent)
    assert not _fits(sc, 11.2, 11.2, bound, [], starts, agent)  # 1.70 m away, diagonally
    assert _fits(sc, 13.0, 10.0, bound, [], starts, agent)  # same y, 3 m along x
    placed = [(5.0, 5.0, 0.5)]
    assert _fits(sc, 7.0, 5.0, bound, placed, starts, agent)  # 2 m = 0.5 + 0.5 + 1
    assert not _fits(sc, np.nextafter(7.0, 0.0), 5.0, bound, placed, starts, agent)
    assert not _fits(sc, 6.2, 6.2, bound, placed, starts, agent)  # 1.70 m, diagonally


def test_the_routes_end_is_kept_clear_with_the_starts(monkeypatch):
    import fa_marl.envs.scenario as scenario

    seen = {}
    original = scenario._place_obstacles

    def capture(config, route, starts, n_static, rng):
        seen["route"], seen["starts"] = route, starts
        return original(config, route, starts, n_static, rng)

    monkeypatch.setattr(scenario, "_place_obstacles", capture)
    sc = generate_scenario(EnvConfig(), 3)
    person, robot, end = seen["starts"]
    np.testing.assert_array_equal(end, sc.route[-1])
    np.testing.assert_array_equal(person, sc.person_start)
    np.testing.assert_array_equal(robot, sc.robot_start)
