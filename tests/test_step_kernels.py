"""The single env's per-step kernels (``fa_marl.envs.step_kernels``) against the numpy code
they replaced, written out here, and against hand-built cases.

The observation kernel promises numpy's arithmetic bit for bit: its frame change is
checked against exact rational arithmetic (``fractions``), and against numpy's matrix
product where numpy's BLAS fuses multiply-adds (this machine's); the whole observation is
compared with the numpy formulas on states of real episodes.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from numba import njit

from fa_marl.config import EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman
from fa_marl.envs.geometry import to_frame
from fa_marl.envs.scenario import ROUTE_STEP
from fa_marl.envs.step_kernels import (
    fma,
    guidance_points,
    in_frame,
    nearest_route_index,
    observe,
    record_pose,
)
from fa_marl.envs.world import PERSON, ROBOT


def exact_fma(a: float, b: float, c: float) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def exact_in_frame(x, y, px, py, c, s):
    """OpenBLAS's 2 x 2 product with fused multiply-adds, in exact arithmetic: the entry
    ``dx m0 + dy m1`` as one rounding of ``dy m1 + round(dx m0)``."""
    dx, dy = x - px, y - py
    return exact_fma(dy, s, dx * c) + 0.0, exact_fma(dy, c, dx * -s) + 0.0


def blas_fuses() -> bool:
    """Whether numpy's matrix product rounds like a fused multiply-add here (an entry
    where the two roundings differ)."""
    a, b = 1.0 + 2.0**-30, 1.0 - 2.0**-30  # a * b = 1 - 2^-60: rounds to 1.0 unfused
    product = np.array([[1.0, a]]) @ np.array([[-1.0], [b]])
    return float(product[0, 0]) != 0.0


@njit
def compiled_fma(a, b, c):
    return fma(a, b, c)  # an intrinsic: callable from compiled code only


def test_fma_rounds_once():
    rng = np.random.default_rng(0)
    for a, b, c in rng.normal(0, 10, (500, 3)):
        assert compiled_fma(a, b, c) == exact_fma(a, b, c)
    a, b = 1.0 + 2.0**-30, 1.0 - 2.0**-30
    assert compiled_fma(a, b, -1.0) == -(2.0**-60)  # unfused: a * b rounds to 1, giving 0
    assert a * b - 1.0 == 0.0


def test_in_frame_is_to_frames_arithmetic():
    """Exactly the fused formula always; exactly numpy's ``to_frame`` where numpy's BLAS
    fuses, within a rounding otherwise. Zero entries are +0, as numpy's."""
    rng = np.random.default_rng(1)
    fused = blas_fuses()
    for _ in range(300):
        pose = rng.uniform(-10, 10, 3)
        point = rng.uniform(-20, 20, 2)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        got = in_frame(point[0], point[1], pose[0], pose[1], c, s)
        assert got == exact_in_frame(point[0], point[1], pose[0], pose[1], c, s)
        want = to_frame(point, pose)
        if fused:
            assert got == tuple(want)
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    for heading in (0.0, 1.0, 2.5, -2.0, math.pi):  # the frame's own origin
        c, s = math.cos(heading), math.sin(heading)
        for value in in_frame(3.0, 4.0, 3.0, 4.0, c, s):
            assert value == 0.0 and not math.copysign(1.0, value) < 0


def test_in_frame_by_hand():
    """The person at (1, 2) facing +y: a point 1.5 m further along +y is 1.5 m ahead; one
    at +x is to its right (negative y)."""
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    x, y = in_frame(1.0, 3.5, 1.0, 2.0, c, s)
    assert x == pytest.approx(1.5, abs=1e-12) and y == pytest.approx(0.0, abs=1e-12)
    x, y = in_frame(2.0, 2.0, 1.0, 2.0, c, s)
    assert x == pytest.approx(0.0, abs=1e-12) and y == pytest.approx(-1.0, abs=1e-12)


def numpy_observations(env: FollowAheadEnv, poses: np.ndarray):
    """The numpy formulas of ``FollowAheadEnv._observations`` before the kernel."""
    cfg = env.config
    person = poses[PERSON]
    k4 = 4 * cfg.history_len
    rel_heading = (poses[ROBOT, 2] - person[2] + math.pi) % (2 * math.pi) - math.pi
    vel = env.world.velocity / env._velocity_scale
    lidar = env.lidar_ranges / cfg.lidar_range
    robot = np.zeros(env.robot_layout.size, np.float32)
    robot[:k4] = (to_frame(env.history[:, :, :2], person) / cfg.position_scale).ravel()
    robot[k4 : k4 + 4] = vel.ravel()
    np.clip(robot[: k4 + 4], -1.0, 1.0, out=robot[: k4 + 4])
    robot[k4 + 4] = rel_heading / math.pi
    robot[k4 + 5 : k4 + 7] = env.prev_action
    robot[k4 + 7 :] = lidar[ROBOT]
    n_rays = cfg.lidar_rays
    human = np.zeros(env.human_layout.size, np.float32)
    human[:n_rays] = lidar[PERSON]
    route = env.scenario.route
    offsets = np.round(
        cfg.guidance_spacing / ROUTE_STEP * np.arange(1, cfg.guidance_waypoints + 1)
    ).astype(int)
    guidance = route[np.minimum(env.route_index + offsets, len(route) - 1)]
    points = np.concatenate((guidance, poses[None, ROBOT, :2]))
    n2 = 2 * len(points)
    human[n_rays : n_rays + n2] = (to_frame(points, person) / cfg.position_scale).ravel()
    human[n_rays + n2] = math.sin(rel_heading)
    human[n_rays + n2 + 1] = math.cos(rel_heading)
    human[n_rays + n2 + 2 :] = vel[PERSON]
    np.clip(human[n_rays:], -1.0, 1.0, out=human[n_rays:])
    return robot, human


@pytest.mark.parametrize(
    "config",
    [EnvConfig(), EnvConfig(robot_action="goal"), EnvConfig(history_dt=0.3)],
    ids=["velocity", "goal", "history every 3 steps"],
)
def test_observations_equal_the_numpy_formulas(config):
    """Every step of a few episodes (collisions and resets included): the env's
    observations equal the numpy formulas, bit for bit where numpy's BLAS fuses
    multiply-adds."""
    env = FollowAheadEnv(config)
    person = ScriptedHuman(config)
    rng = np.random.default_rng(2)
    observations, _ = env.reset(seed=5)
    fused = blas_fuses()
    checked = 0
    for _ in range(600):
        if not env.agents:
            observations, _ = env.reset()
        robot, human = numpy_observations(env, env.world.poses())
        for got, want in ((observations[ROBOT_AGENT], robot), (observations[HUMAN_AGENT], human)):
            assert got.dtype == np.float32 and got.shape == want.shape
            if fused:
                assert got.tobytes() == want.tobytes()
            else:
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
        checked += 1
        action = rng.uniform(-1, 1, 2)
        observations = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: person(observations[HUMAN_AGENT])}
        )[0]
    assert checked == 600


def test_observe_by_hand():
    """Person at (1, 2) facing +y, robot 1.5 m ahead of it facing -x; histories all at the
    current poses; velocities at their limits (clipped to 1) and reversed beyond them."""
    poses = np.array([[1.0, 3.5, math.pi], [1.0, 2.0, math.pi / 2]])
    k, n_rays = 3, 4
    history = np.repeat(poses[:, None, :], k, axis=1)
    velocity = np.array([[0.8, -2.0], [0.3, 0.5]])
    scale = np.array([[0.8, 1.0], [0.6, 1.0]])
    lidar = np.array([[1.0, 2.0, 4.0, 8.0], [8.0, 8.0, 2.0, 0.5]])
    guidance = np.array([[1.0, 8.0], [4.0, 2.0]])  # 6 m ahead; 3 m to the person's right
    rel = math.pi / 2  # the robot's heading (pi) minus the person's (pi / 2)
    robot, human = observe(
        poses, history, velocity, scale, lidar, 8.0, np.float32([0.25, -0.5]), guidance, 6.0, rel
    )
    assert robot.dtype == human.dtype == np.float32
    assert robot.shape == (4 * k + 7 + n_rays,) and human.shape == (n_rays + 2 * 2 + 6,)
    ahead = [0.25, 0.0] * k  # the robot 1.5 m ahead, over 6 m
    np.testing.assert_allclose(robot[: 2 * k], ahead, atol=1e-7)
    np.testing.assert_allclose(robot[2 * k : 4 * k], 0.0, atol=1e-7)  # the person itself
    np.testing.assert_allclose(robot[4 * k : 4 * k + 4], [1.0, -1.0, 0.5, 0.5])
    assert robot[4 * k + 4] == pytest.approx(0.5)
    np.testing.assert_array_equal(robot[4 * k + 5 : 4 * k + 7], [0.25, -0.5])
    np.testing.assert_allclose(robot[4 * k + 7 :], [0.125, 0.25, 0.5, 1.0])
    np.testing.assert_allclose(human[:n_rays], [1.0, 1.0, 0.25, 0.0625])
    np.testing.assert_allclose(
        human[n_rays : n_rays + 6], [1.0, 0.0, 0.0, -0.5, 0.25, 0.0], atol=1e-7
    )
    np.testing.assert_allclose(human[n_rays + 6 : n_rays + 8], [1.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(human[n_rays + 8 :], [0.5, 0.5])


def test_observe_clips_guidance_beyond_the_scale():
    """A route point 12 m ahead is clipped to 1 (over 6 m); NaN in a velocity stays NaN."""
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    history = np.repeat(poses[:, None, :], 2, axis=1)
    velocity = np.array([[np.nan, 0.0], [0.0, 0.0]])
    robot, human = observe(
        poses,
        history,
        velocity,
        np.ones((2, 2)),
        np.ones((2, 1)),
        1.0,
        np.float32([0.0, 0.0]),
        np.array([[12.0, -12.0]]),
        6.0,
        0.0,
    )
    assert np.isnan(robot[8])
    np.testing.assert_array_equal(human[1:3], [1.0, -1.0])


def test_nearest_route_index():
    route = np.column_stack((np.arange(30) * 0.1, np.zeros(30)))
    assert nearest_route_index(route, 0, 15, 0.52, 0.3) == 5
    assert nearest_route_index(route, 0, 15, 2.5, 0.0) == 14  # the window ends at 14
    assert nearest_route_index(route, 10, 15, 0.0, 0.0) == 10  # never back
    assert nearest_route_index(route, 25, 15, 9.0, 0.0) == 29  # the route's end
    tie = nearest_route_index(route, 0, 15, 0.05, 0.0)  # 0.05 from points 0 and 1
    d = np.hypot(route[:15, 0] - 0.05, route[:15, 1])
    assert tie == int(np.argmin(d**2))


def test_guidance_points_stop_at_the_route_end():
    route = np.column_stack((np.arange(10.0), np.arange(10.0) * 2))
    offsets = np.array([3, 6, 9])
    np.testing.assert_array_equal(guidance_points(route, 0, offsets), route[[3, 6, 9]])
    np.testing.assert_array_equal(guidance_points(route, 5, offsets), route[[8, 9, 9]])


def test_record_pose_shifts_toward_the_oldest():
    history = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)
    times = np.array([-0.2, -0.1, 0.0])
    before = history.copy()
    poses = np.array([[100.0, 101.0, 102.0], [200.0, 201.0, 202.0]])
    record_pose(history, times, poses, 0.1)
    np.testing.assert_array_equal(history[:, :2], before[:, 1:])
    np.testing.assert_array_equal(history[:, 2], poses)
    np.testing.assert_array_equal(times, [-0.1, 0.0, 0.1])
