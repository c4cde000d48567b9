"""Tests for fa_marl.envs.render (pygame top-down renderer) and fa_marl.envs.video."""

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"  # before pygame is imported: no window, no display
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import importlib.util  # noqa: E402
import warnings  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pettingzoo.test import render_test  # noqa: E402

import fa_marl.envs  # noqa: E402
from fa_marl.algos.policies import heuristic_action  # noqa: E402
from fa_marl.config import EnvConfig  # noqa: E402
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman  # noqa: E402
from fa_marl.envs.render import PERSON_COLOR, ROBOT_COLOR, Renderer  # noqa: E402
from fa_marl.envs.video import main, record_episode, save_frame  # noqa: E402

GOAL_CONFIG = EnvConfig(robot_action="goal")


def heuristic_act(config=GOAL_CONFIG):
    robot_action = heuristic_action(config, 1.5)
    human = ScriptedHuman(config)

    def act(observations, env):
        return {ROBOT_AGENT: robot_action, HUMAN_AGENT: human(observations[HUMAN_AGENT])}

    return act


def run_steps(env, observations, n, act=None):
    act = act or heuristic_act(env.config)
    for _ in range(n):
        observations, *_ = env.step(act(observations, env))
    return observations


def colour_near(frame, centre, colour, half=3):
    """Whether ``colour`` appears within ``half`` px of pixel (column, row) ``centre``."""
    col, row = np.rint(centre).astype(int)
    patch = frame[max(row - half, 0) : row + half + 1, max(col - half, 0) : col + half + 1]
    return bool((patch == np.array(colour, np.uint8)).all(-1).any())


# -- the renderer ---------------------------------------------------------------------------
def test_pettingzoo_render_test():
    render_test(lambda render_mode=None: fa_marl.envs.env(render_mode=render_mode))


def test_rgb_array_shape_and_frames_change():
    env = fa_marl.envs.parallel_env(render_mode="rgb_array", robot_action="goal")
    obs, _ = env.reset(seed=0)
    first = env.render()
    side = round(env.scenario.arena_size * 40)
    assert first.shape == (side, side, 3) and first.dtype == np.uint8
    run_steps(env, obs, 5)
    later = env.render()
    assert later.shape == first.shape
    assert (later != first).any(axis=-1).sum() > 50  # agents, zone, text moved
    later[0, 0] = 0  # frames are ordinary writable arrays
    env.close()


def test_robot_and_person_drawn_at_their_projected_positions():
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    run_steps(env, obs, 10)
    frame = env.render()
    renderer = env._renderer
    robot, person = env.world.poses()[:, :2]
    assert colour_near(frame, renderer.world_to_pixel(robot), ROBOT_COLOR)
    assert colour_near(frame, renderer.world_to_pixel(person), PERSON_COLOR)
    if np.hypot(*(robot - person)) > 0.7:  # discs apart: each colour only at its own agent
        assert not colour_near(frame, renderer.world_to_pixel(person), ROBOT_COLOR, half=2)
        assert not colour_near(frame, renderer.world_to_pixel(robot), PERSON_COLOR, half=2)
    env.close()


def test_world_to_pixel_flips_y():
    env = FollowAheadEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    h, w, _ = frame.shape
    size = env.scenario.arena_size
    renderer = env._renderer
    np.testing.assert_allclose(renderer.world_to_pixel([0.0, size]), [0, 0])
    np.testing.assert_allclose(renderer.world_to_pixel([size, 0.0]), [w, h])
    np.testing.assert_allclose(renderer.world_to_pixel([[1.0, 2.0]]), [[40.0, h - 80.0]])


def test_scale_and_lidar_toggle():
    env = FollowAheadEnv(render_mode="rgb_array")
    env.reset(seed=1)
    small = Renderer(env.config, "rgb_array", 10, scale=10.0)
    frame = small.draw(env)
    assert frame.shape == (200, 200, 3)
    small.show_lidar = False
    assert (small.draw(env) != frame).any()  # the rays are gone
    small.close()


def test_human_mode_without_display_returns_none():
    env = FollowAheadEnv(render_mode="human")
    obs, _ = env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the dummy video driver counts as a display
        assert env.render() is None
    env.step({ROBOT_AGENT: np.zeros(2), HUMAN_AGENT: np.zeros(2)})  # renders itself
    env.close()
    env.close()  # idempotent


def test_bad_render_modes_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        Renderer(EnvConfig(), "ansi", 10)
    with pytest.raises(ValueError, match="render_mode"):
        FollowAheadEnv(render_mode="ansi")
    with pytest.raises(ValueError, match="scale"):
        Renderer(EnvConfig(), "rgb_array", 10, scale=0.0)


def test_draw_before_reset_raises():
    env = FollowAheadEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError):
        env.render()


# -- videos and frames ----------------------------------------------------------------------
def test_record_episode_writes_readable_gif(tmp_path):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    path = tmp_path / "episode.gif"
    result = record_episode(env, heuristic_act(), path, seed=0, max_steps=8, fps=10)
    assert result["steps"] == 8 and result["frames"] == 9
    assert result["path"] == str(path) and len(result["infos"]) == 8
    assert set(result["infos"][0]) >= {"distance", "bearing_deg", "in_front_zone"}
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == result["frames"]
    assert frames.shape[1:3] == (800, 800)
    assert iio.immeta(path)["duration"] == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.gif"]  # no temp files


def test_record_episode_stops_when_the_episode_ends(tmp_path):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array", max_cycles=4)
    result = record_episode(env, heuristic_act(), tmp_path / "short.gif", seed=2)
    assert result["steps"] == 4 and result["frames"] == 5 and not env.agents


@pytest.mark.parametrize("mode", [None, "human"])
def test_record_episode_needs_rgb_array(tmp_path, mode):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode=mode)
    with pytest.raises(ValueError, match="rgb_array"):
        record_episode(env, heuristic_act(), tmp_path / "x.gif", seed=0, max_steps=2)
    assert not list(tmp_path.iterdir())


def test_record_episode_bad_path_fails_before_running(tmp_path):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    with pytest.raises(ValueError, match=".gif"):
        record_episode(env, heuristic_act(), tmp_path / "x.avi", seed=0)
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(RuntimeError, match=r"\.gif"):
            record_episode(env, heuristic_act(), tmp_path / "x.mp4", seed=0)
    assert env.world is None  # never reset
    assert not list(tmp_path.iterdir())


def test_record_episode_failure_leaves_no_file(tmp_path):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    act = heuristic_act()
    calls = []

    def failing(observations, env_):
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return act(observations, env_)

    with pytest.raises(KeyboardInterrupt):
        record_episode(env, failing, tmp_path / "x.gif", seed=0)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("mode", ["rgb_array", None])
def test_save_frame_writes_png(tmp_path, mode):
    env = FollowAheadEnv(GOAL_CONFIG, render_mode=mode)
    env.reset(seed=0)
    path = tmp_path / "sub" / "frame.png"
    frame = save_frame(env, path)
    back = iio.imread(path)
    assert back.shape == frame.shape == (800, 800, 3)
    np.testing.assert_array_equal(back, frame)
    with pytest.raises(ValueError, match="PNG"):
        save_frame(env, tmp_path / "frame.jpg")


def test_cli_writes_gif(tmp_path, capsys):
    path = tmp_path / "cli.gif"
    result = main(["--out", str(path), "--seed", "0", "--steps", "5", "--scale", "10"])
    assert path.exists() and result["steps"] == 5
    assert iio.imread(path, index=None).shape == (6, 200, 200, 3)
    assert "wrote" in capsys.readouterr().out


def test_renderer_redraws_after_close_and_on_new_scenarios():
    env = FollowAheadEnv(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.close()  # drops the renderer; render() makes a new one
    np.testing.assert_array_equal(env.render(), first)
    renderer = Renderer(env.config, "rgb_array", 10)
    a = renderer.draw(env)
    renderer.close()
    np.testing.assert_array_equal(renderer.draw(env), a)  # usable after close
    renderer.show_text = False
    assert (renderer.draw(env) != a).any()  # text and legend gone
    env.reset(seed=1)
    assert (renderer.draw(env) != a).any()  # the new scenario's background
