"""Record an episode of a ``FollowAheadEnv`` to a GIF (or MP4), or save one frame as a PNG.

Command line (the goal-mode distance heuristic following a ``ScriptedHuman``)::

    python -m fa_marl.envs.video --out episode.gif --seed 0 --steps 150
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

VIDEO_SUFFIXES = (".gif", ".mp4")


def record_episode(
    env,
    act_fn: Callable[[dict[str, np.ndarray], Any], dict[str, np.ndarray]],
    path: str | os.PathLike,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    fps: float = 10,
) -> dict[str, Any]:
    """Run one episode and write its frames to ``path`` (.gif, or .mp4 with imageio-ffmpeg).

    Args:
        env: a ``FollowAheadEnv`` (PettingZoo parallel API) made with
            ``render_mode="rgb_array"``.
        act_fn: ``act_fn(observations, env) -> {agent: action}`` for every live agent.
        path: the output file; written atomically (a temporary file in the same folder,
            then ``os.replace``), so a failed run never leaves a truncated file behind.
        seed, options: passed to ``env.reset``.
        max_steps: stop after this many steps even if the episode goes on (None: until it
            ends).
        fps: frames per second of the video.

    Returns:
        ``{"frames": n_frames, "steps": n_steps, "path": str(path), "infos": [...],
        "rewards": [...]}``: one frame after the reset and one per step; ``infos`` holds
        robot_0's info dict of every step and ``rewards`` the per-step rewards by agent.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            "record_episode needs an env made with render_mode='rgb_array', got "
            f"render_mode={getattr(env, 'render_mode', None)!r}"
        )
    if not hasattr(env, "possible_agents") or not hasattr(env, "agents"):
        raise TypeError(f"record_episode needs a PettingZoo ParallelEnv, got {type(env)}")
    if max_steps is not None and max_steps < 0:
        raise ValueError(f"max_steps must be >= 0 or None, got {max_steps}")
    path = Path(path)

    with VideoWriter(path, fps) as writer:
        observations, _ = env.reset(seed=seed, options=options)
        writer.append(_frame(env))
        infos: list[dict[str, float]] = []
        rewards: list[dict[str, float]] = []
        steps = 0
        while env.agents and (max_steps is None or steps < max_steps):
            actions = act_fn(observations, env)
            observations, step_rewards, _, _, step_infos = env.step(actions)
            steps += 1
            infos.append(dict(next(iter(step_infos.values()))) if step_infos else {})
            rewards.append({agent: float(r) for agent, r in step_rewards.items()})
            writer.append(_frame(env))
    return {
        "frames": writer.frames,
        "steps": steps,
        "path": str(path),
        "infos": infos,
        "rewards": rewards,
    }


def save_frame(env, path: str | os.PathLike) -> np.ndarray:
    """Write the env's current picture to a PNG (atomically) and return it (H, W, 3).

    Works in any render mode: an env that does not render to arrays is drawn by a
    throw-away ``rgb_array`` renderer.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"save_frame writes PNG files; got {path.name!r}")
    if getattr(env, "render_mode", None) == "rgb_array":
        frame = env.render()
    else:
        from fa_marl.envs.render import Renderer

        if getattr(env, "world", None) is None:
            raise RuntimeError("save_frame() before env.reset()")
        renderer = Renderer(env.config, "rgb_array", env.metadata.get("render_fps", 10))
        frame = renderer.draw(env)
        renderer.close()
    import imageio.v3 as iio

    _atomic_write(path, lambda tmp: iio.imwrite(tmp, frame, extension=".png"))
    return frame


class VideoWriter:
    """Streams (H, W, 3) uint8 frames to a .gif or .mp4 file, written atomically on close.

    GIF frames are reduced to one shared 256-colour palette as they arrive (the renderer's
    own colours, exact, plus the first frame's most common others), so memory stays at
    one byte per pixel and the file is written in one pass. MP4 goes through imageio's
    ffmpeg plugin. Used as a context manager: on an exception nothing is written.

    Pillow merges identical consecutive GIF frames into one longer frame; the renderer's
    step counter makes every frame of an episode differ, so ``frames`` matches the file.
    """

    def __init__(self, path: str | os.PathLike, fps: float = 10) -> None:
        self.path = Path(path)
        _check_writer(self.path)
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)
        self.frames = 0
        self._gif = self.path.suffix.lower() == ".gif"
        self._images: list = []
        self._palette = None
        self._tmp: str | None = None
        self._ffmpeg = None

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {frame.dtype} {frame.shape}")
        if self._gif:
            from PIL import Image

            image = Image.fromarray(frame)
            if self._palette is None:
                self._palette = _gif_palette(image)
            self._images.append(image.quantize(palette=self._palette, dither=Image.Dither.NONE))
        else:
            if self._ffmpeg is None:
                import imageio.v2 as imageio

                self._tmp = _temp_path(self.path)
                self._ffmpeg = imageio.get_writer(
                    self._tmp, format="FFMPEG", fps=self.fps, macro_block_size=1
                )
            self._ffmpeg.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Write the file (atomically); at least one frame is needed."""
        if self.frames == 0:
            self.abort()
            raise ValueError("no frames to write")
        if self._gif:
            first, *rest = self._images
            duration = round(1000.0 / self.fps)  # ms per frame
            _atomic_write(
                self.path,
                lambda tmp: first.save(
                    tmp, format="GIF", save_all=True, append_images=rest, duration=duration, loop=0
                ),
            )
            self._images = []
        else:
            self._ffmpeg.close()
            self._ffmpeg = None
            _publish(self._tmp, self.path)
            self._tmp = None

    def abort(self) -> None:
        """Drop everything; leave no file behind."""
        self._images = []
        if self._ffmpeg is not None:
            with contextlib.suppress(Exception):
                self._ffmpeg.close()
            self._ffmpeg = None
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._tmp)
            self._tmp = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_video(frames, path: str | os.PathLike, fps: float = 10) -> None:
    """Write (H, W, 3) uint8 frames to a .gif (looping) or .mp4 file, atomically."""
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)


def _gif_palette(image):
    """A 256-colour palette image: the renderer's colours, then ``image``'s commonest."""
    from PIL import Image

    from fa_marl.envs.render import palette_colours

    named = palette_colours()
    n_free = 256 - len(named)
    adaptive = image.quantize(colors=n_free, method=Image.Quantize.MEDIANCUT)
    rest = np.array(adaptive.getpalette()[: 3 * n_free], dtype=np.uint8).reshape(-1, 3)
    colours = np.concatenate((named, rest))
    colours = np.concatenate((colours, np.zeros((256 - len(colours), 3), np.uint8)))
    palette = Image.new("P", (1, 1))
    palette.putpalette(colours.ravel().tolist())
    return palette


def _frame(env) -> np.ndarray:
    frame = env.render()
    if not (isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3):
        raise RuntimeError(f"env.render() did not return an (H, W, 3) array: {type(frame)}")
    return frame


def _check_writer(path: Path) -> None:
    """Fail early (before running an episode) on a format that cannot be written."""
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end with .gif or .mp4, got {path.name!r}")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RuntimeError(
            "writing .mp4 needs imageio's ffmpeg plugin (pip install imageio[ffmpeg]), "
            f"which is not installed; write a .gif instead (e.g. {path.with_suffix('.gif')})"
        )


def _temp_path(path: Path) -> str:
    """A new empty file next to ``path`` (same folder, so ``os.replace`` is atomic)."""
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    return tmp


def _publish(tmp: str, path: Path) -> None:
    """Give ``tmp`` ordinary permissions (mkstemp makes it 0600) and move it to ``path``."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def _atomic_write(path: Path, write: Callable[[str], None]) -> None:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then move it into place."""
    tmp = _temp_path(path)
    try:
        write(tmp)
        _publish(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def heuristic_act_fn(config):
    """``act_fn`` for ``record_episode``: the goal-mode distance heuristic (``best_distance`` ahead)
    for robot_0 and ``ScriptedHuman`` for human_0."""
    from fa_marl.algos.policies import heuristic_action
    from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, ScriptedHuman

    if config.robot_action != "goal":
        raise ValueError("the heuristic speaks robot_action='goal'")
    robot_action = heuristic_action(config, config.best_distance)
    human = ScriptedHuman(config)

    def act(observations, env):
        actions = {}
        if ROBOT_AGENT in observations:
            actions[ROBOT_AGENT] = robot_action.copy()
        if HUMAN_AGENT in observations:
            actions[HUMAN_AGENT] = human(observations[HUMAN_AGENT])
        return actions

    return act


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Record the goal-mode heuristic robot with a scripted person on one scenario."""
    from tqdm import tqdm

    from fa_marl.config import EnvConfig
    from fa_marl.envs import FollowAheadEnv
    from fa_marl.envs.render import DEFAULT_SCALE

    parser = argparse.ArgumentParser(
        prog="python -m fa_marl.envs.video",
        description="Write a GIF (or MP4) of one follow-ahead episode: the goal-mode "
        "distance heuristic robot and a scripted person, on a scenario with obstacles.",
    )
    parser.add_argument("--out", default="episode.gif", help="output .gif or .mp4 file")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed")
    parser.add_argument("--steps", type=int, default=150, help="at most this many steps")
    parser.add_argument("--fps", type=float, default=10.0, help="frames per second")
    parser.add_argument(
        "--scale", type=float, default=DEFAULT_SCALE, help="pixels per metre (default 40)"
    )
    parser.add_argument("--moving", type=int, default=0, help="number of moving obstacles")
    parser.add_argument("--no-lidar", action="store_true", help="do not draw lidar rays")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be >= 1")

    config = EnvConfig(robot_action="goal")
    config = config.replace(
        scenario=dataclasses.replace(config.scenario, n_moving_obstacles=args.moving)
    )
    env = FollowAheadEnv(
        config,
        render_mode="rgb_array",
        render_options={"scale": args.scale, "show_lidar": not args.no_lidar},
    )
    act = heuristic_act_fn(config)
    with tqdm(total=args.steps, desc="recording", unit="step") as bar:

        def act_with_progress(observations, env_):
            bar.update(1)
            return act(observations, env_)

        result = record_episode(
            env, act_with_progress, args.out, seed=args.seed, max_steps=args.steps, fps=args.fps
        )
    env.close()
    last = result["infos"][-1] if result["infos"] else {}
    print(
        f"wrote {result['path']}: {result['frames']} frames, {result['steps']} steps"
        + (f", final distance {last['distance']:.2f} m" if last else "")
    )
    return result


if __name__ == "__main__":
    main()
