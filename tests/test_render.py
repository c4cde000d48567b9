"""Tests for fa_marl.envs.render (pygame top-down renderer), fa_marl.envs.video (the GIF
writer) and the shared colour scheme (fa_marl.envs.colours, fa_marl.evaluation.plots)."""

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"  # before pygame is imported: no window, no display
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import dataclasses  # noqa: E402
import importlib.util  # noqa: E402
import math  # noqa: E402
import warnings  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pettingzoo.test import render_test  # noqa: E402

import fa_marl.envs  # noqa: E402
from fa_marl.algos.policies import heuristic_action  # noqa: E402
from fa_marl.config import EnvConfig  # noqa: E402
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman  # noqa: E402
from fa_marl.envs.colours import BACKGROUND, TEXT, palette_colours  # noqa: E402
from fa_marl.envs.render import (  # noqa: E402
    PERSON_COLOR,
    PERSON_TRAIL,
    ROBOT_COLOR,
    ROBOT_TRAIL,
    Renderer,
    scale_bar_metres,
)
from fa_marl.envs.video import VideoWriter, save_frame, write_video  # noqa: E402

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


def record(env, path, steps=None, seed=0, **writer_kwargs):
    """What ``fa-marl demo`` does, in small: a frame after the reset and after every step
    into a ``VideoWriter``; returns the (closed) writer."""
    act = heuristic_act(env.config)
    with VideoWriter(path, **writer_kwargs) as writer:
        observations, _ = env.reset(seed=seed)
        writer.append(env.render())
        n = 0
        while env.agents and (steps is None or n < steps):
            observations, *_ = env.step(act(observations, env))
            n += 1
            writer.append(env.render())
    return writer


def colour_count(frame, colour):
    return int((frame == np.array(colour, np.uint8)).all(-1).sum())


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


# -- trails, return, overlay, scale bar, legend -----------------------------------------------
def test_trails_are_drawn_along_past_positions():
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    act = heuristic_act()
    env.render()
    past = [env.world.poses()[:2, :2].copy()]
    for _ in range(40):
        obs, *_ = env.step(act(obs, env))
        env.render()
        past.append(env.world.poses()[:2, :2].copy())
    frame = env.render()  # the same step again: nothing is appended twice
    renderer = env._renderer
    past = np.array(past)  # (steps, agent, xy)
    np.testing.assert_allclose(renderer.trail, past)
    now = env.world.poses()[:2, :2]
    for agent, colour in ((0, ROBOT_TRAIL), (1, PERSON_TRAIL)):
        # Points away from both agents' bodies now and from the other agent's path.
        other = past[:, 1 - agent]
        picks = [
            p
            for p in past[5:-5, agent]
            if np.min(np.hypot(*(now - p).T)) > 0.8 and np.min(np.hypot(*(other - p).T)) > 0.3
        ]
        assert len(picks) >= 5
        hits = [colour_near(frame, renderer.world_to_pixel(p), colour, half=2) for p in picks]
        assert np.mean(hits) > 0.9, hits
    # Nowhere near the paths there is none of that colour (besides the legend's swatch).
    assert colour_count(frame, ROBOT_TRAIL) > 40 * renderer.scale * 0.05
    renderer.show_trails = False
    assert colour_count(renderer.draw(env), ROBOT_TRAIL) == 0  # path and legend entry gone
    env.reset(seed=4)
    env.render()
    assert len(env._renderer.trail) == 1  # a reset starts new paths
    env.close()


def test_running_return_is_robot_return_since_reset():
    env = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    act = heuristic_act()
    env.render()
    renderer = env._renderer
    assert renderer.episode_return == 0.0
    total = 0.0
    for _ in range(15):
        obs, rewards, *_ = env.step(act(obs, env))
        total += float(rewards[ROBOT_AGENT])
        env.render()
        env.render()  # drawing a step twice does not count it twice
    assert math.isclose(renderer.episode_return, total, abs_tol=1e-9)
    assert f"return {total:+.2f}" in " ".join(renderer._text_lines(env, env.last_info))
    obs, *_ = env.step(act(obs, env))
    obs, *_ = env.step(act(obs, env))  # a step not drawn: the return is unknown now
    env.render()
    assert renderer.episode_return is None
    assert "return -" in " ".join(renderer._text_lines(env, env.last_info))
    env.reset(seed=1)
    env.render()
    assert renderer.episode_return == 0.0  # a reset starts over
    env.close()


def test_overlay_shows_policy_and_seed_when_given():
    plain = FollowAheadEnv(GOAL_CONFIG, render_mode="rgb_array")
    named = FollowAheadEnv(
        GOAL_CONFIG, render_mode="rgb_array", render_options={"policy": "heuristic", "seed": 7}
    )
    plain.reset(seed=7)
    named.reset(seed=7)
    a, b = plain.render(), named.render()
    lines = named._renderer._text_lines(named, named.last_info)
    assert lines[0] == "policy heuristic   seed 7"
    assert not any("policy" in line for line in plain._renderer._text_lines(plain, {}))
    differ = (a != b).any(-1)
    rows, cols = np.nonzero(differ)
    assert len(rows) > 50  # the overlay's extra line
    assert rows.max() < a.shape[0] // 4 and cols.max() < a.shape[1] // 2  # top left only
    named.render_options["seed"] = 8  # read at every draw
    assert named._renderer._text_lines(named, {})[0] == "policy heuristic   seed 8"
    plain.close()
    named.close()


@pytest.mark.parametrize("scale", [40.0, 25.0, 10.0])
def test_scale_bar_is_scale_times_metres_long(scale):
    env = FollowAheadEnv(render_mode="rgb_array", render_options={"scale": scale})
    env.reset(seed=0)
    frame = env.render()
    metres, x0, row, length = env._renderer.scale_bar
    assert metres == scale_bar_metres(scale)
    assert length == round(metres * scale) >= 50
    bar = (frame[row] == np.array(TEXT, np.uint8)).all(-1)
    assert bar[x0 : x0 + length].all()
    assert not bar[x0 - 1] and not bar[x0 + length]
    assert x0 + length < frame.shape[1] - 4 and row > frame.shape[0] * 0.8  # bottom right
    env.close()


def test_scale_bar_lengths():
    assert scale_bar_metres(40) == 2.0
    assert scale_bar_metres(100) == 0.5
    assert scale_bar_metres(10) == 5.0
    assert scale_bar_metres(1) == 10.0


def test_legend_names_every_mark():
    scenario = dataclasses.replace(GOAL_CONFIG.scenario, n_moving_obstacles=2)
    config = GOAL_CONFIG.replace(scenario=scenario)
    renderer = Renderer(config, "rgb_array")
    labels = [e[0] for e in renderer._legend_entries(has_moving=True)]
    expected = {
        "robot",
        "robot path",
        "person",
        "person path",
        "route ahead / walked",
        "route end",
        "robot goal",
        "front zone: robot in / out",
        "lidar rays, hits",
        "obstacle",
        "moving obstacle, track",
        "wall",
    }
    assert set(labels) == expected
    renderer.show_lidar = "hits"
    assert "lidar hits" in [e[0] for e in renderer._legend_entries(False)]
    renderer.show_lidar, renderer.show_trails = False, False
    labels = [e[0] for e in renderer._legend_entries(False)]
    assert not any("lidar" in x or "path" in x or "moving" in x for x in labels)
    velocity = Renderer(EnvConfig(robot_action="velocity"), "rgb_array")
    assert "robot goal" not in [e[0] for e in velocity._legend_entries(False)]


def test_lidar_styles():
    env = FollowAheadEnv(render_mode="rgb_array")
    env.reset(seed=1)
    frames = {}
    for style in (True, "hits", False):
        renderer = Renderer(env.config, "rgb_array", show_lidar=style)
        frames[style] = renderer.draw(env)
    changed = {k: int((v != frames[False]).any(-1).sum()) for k, v in frames.items()}
    assert changed[True] > changed["hits"] > 0  # rays cover far more than their hit dots
    with pytest.raises(ValueError, match="show_lidar"):
        Renderer(env.config, "rgb_array", show_lidar="dots")


def test_plots_use_the_renderers_colours():
    from matplotlib.colors import to_rgb

    from fa_marl.evaluation.plots import trajectory_figure
    from fa_marl.evaluation.suite import EpisodeSpec

    spec = EpisodeSpec(0, "zigzag", "behind", "sparse", 0)
    t = np.linspace(0, 1, 10)[:, None]
    poses = np.hstack((5 + 5 * t, 5 + 2 * t, np.zeros_like(t)))
    result = SimpleNamespace(
        spec=spec,
        index=0,
        person_poses=poses + [1.0, 0.0, 0.0],
        robot_poses=poses,
        end_reason="route_end",
        metrics={"return": 1.0},
    )
    fig = trajectory_figure([result], EnvConfig(robot_action="goal"))
    lines = {line.get_label(): to_rgb(line.get_color()) for line in fig.axes[0].get_lines()}
    expected = {
        k: tuple(c / 255 for c in v) for k, v in (("robot", ROBOT_COLOR), ("person", PERSON_COLOR))
    }
    for label, rgb in expected.items():
        np.testing.assert_allclose(lines[label], rgb)


# -- videos and frames ----------------------------------------------------------------------
def synthetic_frames(n, size=64):
    """Distinct frames in palette colours: a robot-coloured square moving right."""
    frames = []
    for i in range(n):
        frame = np.empty((size, size, 3), np.uint8)
        frame[:] = BACKGROUND
        frame[10:20, 2 * i : 2 * i + 6] = ROBOT_COLOR
        frames.append(frame)
    return frames


@pytest.mark.parametrize("n", [9, 10])
def test_gif_frame_skip_keeps_every_kth_and_the_last_frame(tmp_path, n):
    frames = synthetic_frames(n)
    path = tmp_path / "skip.gif"
    with VideoWriter(path, fps=5, frame_skip=2) as writer:
        for frame in frames:
            writer.append(frame)
    kept = list(range(0, n, 2)) + ([n - 1] if (n - 1) % 2 else [])
    assert writer.appended == n and writer.frames == len(kept)
    assert len(kept) == math.ceil(n / 2) + (n % 2 == 0)
    assert writer.source_fps == 10.0
    back = iio.imread(path, index=None)
    assert back.shape[0] == len(kept)
    for got, index in zip(back, kept):
        np.testing.assert_array_equal(got, frames[index])  # exact: palette colours, deltas
    durations = [iio.immeta(path, index=i)["duration"] for i in range(len(kept))]
    assert durations[:-2] == [200] * (len(kept) - 2)  # real time: 2 steps of 0.1 s each
    assert sum(durations) == 100 * (kept[-1] + 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["skip.gif"]  # no temp files


def test_gif_default_frame_skip_and_mp4_default():
    gif = VideoWriter("x.gif")
    assert gif.frame_skip == 2 and gif.fps == 5.0  # real time for 0.1 s steps
    assert VideoWriter("x.gif", frame_skip=4).fps == 2.5
    with pytest.raises(ValueError, match="frame_skip"):
        VideoWriter("x.gif", frame_skip=0)
    with pytest.raises(ValueError, match="frame_skip"):
        VideoWriter("x.gif", frame_skip=1.5)
    with pytest.raises(ValueError, match="fps"):
        VideoWriter("x.gif", fps=0)
    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        mp4 = VideoWriter("x.mp4")
        assert mp4.frame_skip == 1 and mp4.fps == 10.0


def test_episode_gif_is_small_and_in_the_renderer_palette(tmp_path):
    env = FollowAheadEnv(
        GOAL_CONFIG,
        render_mode="rgb_array",
        render_options={"policy": "heuristic", "seed": 0, "show_lidar": False},
    )
    path = tmp_path / "episode.gif"
    writer = record(env, path, steps=60)
    assert writer.appended == 61 and writer.frames == 31
    frames = iio.imread(path, index=None)
    assert frames.shape == (31, 800, 800, 3)
    # The old writer (every frame, adaptive palette, full frames) wrote ~26 kB a step here;
    # the demo's GIF of a 400-step episode must stay under 0.8 MB.
    size = path.stat().st_size
    assert size < 0.8e6 * 61 / 401 + 60e3, size

    def codes(rgb):
        rgb = rgb.astype(np.int64)
        return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]

    assert np.isin(np.unique(codes(frames[::3])), codes(palette_colours())).all()
    env.close()


def test_gif_writer_failure_leaves_no_file(tmp_path):
    frames = synthetic_frames(4)
    with pytest.raises(KeyboardInterrupt), VideoWriter(tmp_path / "x.gif") as writer:
        for frame in frames:
            writer.append(frame)
        raise KeyboardInterrupt
    with pytest.raises(ValueError, match="no frames"), VideoWriter(tmp_path / "y.gif"):
        pass
    with pytest.raises(ValueError, match="uint8"):
        VideoWriter(tmp_path / "z.gif").append(frames[0].astype(float))
    assert not list(tmp_path.iterdir())


def test_bad_video_paths_fail_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match=".gif"):
        VideoWriter(tmp_path / "x.avi")
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(RuntimeError, match=r"\.gif"):
            VideoWriter(tmp_path / "x.mp4")
    assert not list(tmp_path.iterdir())


def test_write_video_writes_all_frames_without_skip(tmp_path):
    frames = synthetic_frames(5)
    write_video(frames, tmp_path / "all.gif", fps=10, frame_skip=1)
    back = iio.imread(tmp_path / "all.gif", index=None)
    np.testing.assert_array_equal(back, np.array(frames))
    assert iio.immeta(tmp_path / "all.gif", index=0)["duration"] == 100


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
