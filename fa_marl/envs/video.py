"""Write rendered frames of a ``FollowAheadEnv`` to a GIF (or MP4), or one frame to a PNG.

Only the writers live here; the command that records an episode is ``fa-marl demo``
(``fa_marl.cli``), which runs the episode loop and appends ``env.render()`` to a
``VideoWriter`` after the reset and after every step::

    with VideoWriter("episode.gif", fps=5, frame_skip=2) as video:  # the defaults
        ...  # video.append(env.render()) after the reset and after every step

GIFs use one fixed palette (the renderer's own colours, ``fa_marl.envs.colours``), write
only what changed from the previous frame, and by default keep every second frame at half
the frame rate, so an episode still plays in real time: a 400-step episode at the default
800 x 800 px is well under 1 MB.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import math
import os
from pathlib import Path

import numpy as np

from fa_marl.common.files import atomic_write_with, temp_path_beside

VIDEO_SUFFIXES = (".gif", ".mp4")
GIF_FRAME_SKIP = 2  #: default ``frame_skip`` of GIFs (every 2nd frame; 10 Hz steps -> 5 fps)
STEP_RATE = 10.0  #: frames per second of the env (``1 / EnvConfig.dt``): the default real time


def save_frame(env, path: str | os.PathLike) -> np.ndarray:
    """Write the env's current picture to a PNG (atomically) and return it (H, W, 3).

    Works in any render mode: an env that does not render to arrays is drawn by a
    throw-away ``rgb_array`` renderer with the env's ``render_options``.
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
        options = dict(getattr(env, "render_options", None) or {})
        renderer = Renderer(env.config, "rgb_array", env.metadata.get("render_fps", 10), **options)
        frame = renderer.draw(env)
        renderer.close()
    import imageio.v3 as iio

    atomic_write_with(path, lambda tmp: iio.imwrite(tmp, frame, extension=".png"))
    return frame


class VideoWriter:
    """Streams (H, W, 3) uint8 frames to a .gif or .mp4 file, written atomically on close.

    Args:
        path: the output file, ``.gif`` or ``.mp4`` (MP4 needs imageio's ffmpeg plugin).
        fps: frames per second of the file. None: ``STEP_RATE / frame_skip`` (5 for GIFs,
            10 for MP4), real time for frames appended once per env step of 0.1 s. In
            general the file plays in real time when ``fps * frame_skip`` is the rate of
            the appended frames.
        frame_skip: keep the first appended frame, every ``frame_skip``-th after it and the
            last one (so the end of an episode is always in the file). None: 2 for GIFs
            (``GIF_FRAME_SKIP``), 1 for MP4.

    ``append`` every frame and let the writer drop the skipped ones (the renderer collects
    the walked paths and the running return from the frames it draws). GIF frames are
    mapped to one fixed palette, the renderer's colours (``palette_colours()``, nearest
    colour, no dithering), as they arrive, so memory stays at one byte per pixel of a kept
    frame; on close Pillow writes each frame's changed rectangle only, unchanged pixels in
    it transparent. MP4 goes through imageio's ffmpeg plugin. Used as a context manager:
    on an exception nothing is written.

    ``frames`` counts the frames written and ``appended`` those given. Pillow merges
    identical consecutive GIF frames into one longer frame; the renderer's step counter
    makes every frame of an episode differ, so ``frames`` matches the file.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        fps: float | None = None,
        frame_skip: int | None = None,
    ) -> None:
        self.path = Path(path)
        _check_writer(self.path)
        self._gif = self.path.suffix.lower() == ".gif"
        if frame_skip is None:
            frame_skip = GIF_FRAME_SKIP if self._gif else 1
        if isinstance(frame_skip, bool) or int(frame_skip) != frame_skip or frame_skip < 1:
            raise ValueError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        self.frame_skip = int(frame_skip)
        if fps is None:
            fps = STEP_RATE / self.frame_skip
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)  #: frames per second of the file
        self.frames = 0  #: frames written (kept)
        self.appended = 0  #: frames given to ``append``
        self._kept: list[int] = []  # the appended index of every written frame
        self._pending: np.ndarray | None = None  # the latest frame if it was skipped
        self._images: list = []
        self._tmp: str | None = None
        self._ffmpeg = None

    @property
    def source_fps(self) -> float:
        """The rate of the appended frames that the file shows in real time:
        ``fps * frame_skip``."""
        return self.fps * self.frame_skip

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {frame.dtype} {frame.shape}")
        index = self.appended
        self.appended += 1
        if index % self.frame_skip:
            self._pending = frame.copy()  # written on close if it turns out to be the last
            return
        self._pending = None
        self._write(frame, index)

    def _write(self, frame: np.ndarray, index: int) -> None:
        if self._gif:
            self._images.append(_palette_image(frame))
        else:
            if self._ffmpeg is None:
                import imageio.v2 as imageio

                self._tmp = temp_path_beside(self.path)
                self._ffmpeg = imageio.get_writer(
                    self._tmp, format="FFMPEG", fps=self.fps, macro_block_size=1
                )
            self._ffmpeg.append_data(frame)
        self._kept.append(index)
        self.frames += 1

    def durations_ms(self) -> list[int]:
        """How long each written frame is shown, ms (GIF): ``1 / fps`` s, the last kept frame
        but one less when fewer than ``frame_skip`` frames followed it."""
        ends = self._kept[1:] + [self._kept[-1] + self.frame_skip] if self._kept else []
        return [round(1000.0 * (b - a) / self.source_fps) for a, b in zip(self._kept, ends)]

    def close(self) -> None:
        """Write the file (atomically); at least one frame is needed."""
        if self.appended == 0:
            self.abort()
            raise ValueError("no frames to write")
        if self._pending is not None:  # the last frame always goes in
            self._write(self._pending, self.appended - 1)
            self._pending = None
        if self._gif:
            first, *rest = self._images
            durations = self.durations_ms()
            atomic_write_with(
                self.path,
                lambda tmp: first.save(
                    tmp,
                    format="GIF",
                    save_all=True,
                    append_images=rest,
                    duration=durations if rest else durations[0],
                    loop=0,
                    optimize=True,  # unchanged pixels become transparent (smaller files)
                ),
            )
            self._images = []
        else:
            self._ffmpeg.close()
            self._ffmpeg = None
            tmp, self._tmp = self._tmp, None
            try:
                atomic_write_with(self.path, lambda out: os.replace(tmp, out))
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)

    def abort(self) -> None:
        """Drop everything; leave no file behind."""
        self._images = []
        self._pending = None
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


def write_video(
    frames, path: str | os.PathLike, fps: float | None = None, frame_skip: int | None = None
) -> None:
    """Write (H, W, 3) uint8 frames to a .gif (looping) or .mp4 file, atomically; ``fps``
    and ``frame_skip`` as ``VideoWriter``'s (``frame_skip=1, fps=10``: every frame)."""
    with VideoWriter(path, fps, frame_skip) as writer:
        for frame in frames:
            writer.append(frame)


class _PaletteMap:
    """Maps RGB frames to indices of the fixed palette: the renderer's colours exactly (a
    24-bit lookup table, 16 MB), any other colour (antialiased text) to its nearest palette
    colour, found once and then remembered. Pillow's own ``quantize(palette=...)`` is
    approximate: it paints the background one shade off."""

    UNKNOWN = 255

    def __init__(self) -> None:
        from fa_marl.envs.colours import palette_colours

        self.colours = palette_colours()  # (K, 3), K < 255
        self.lut = np.full(1 << 24, self.UNKNOWN, np.uint8)
        self.lut[_codes(self.colours)] = np.arange(len(self.colours), dtype=np.uint8)
        self.palette = self.colours.ravel().tolist()

    def indices(self, frame: np.ndarray) -> np.ndarray:
        codes = _codes(frame)
        out = self.lut[codes]
        unknown = out == self.UNKNOWN
        if unknown.any():
            new = np.unique(codes[unknown])
            rgb = _rgb(new)
            d = ((rgb[:, None, :].astype(np.int64) - self.colours[None]) ** 2).sum(-1)
            self.lut[new] = d.argmin(1).astype(np.uint8)
            out = self.lut[codes]
        return out


def _codes(rgb: np.ndarray) -> np.ndarray:
    """RGB (..., 3) uint8 as 24-bit integers (...,) (the bytes r, g, b, 0 read as uint32)."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    buf = np.zeros((*rgb.shape[:-1], 4), np.uint8)
    buf[..., :3] = rgb
    return buf.view("<u4")[..., 0]


def _rgb(codes: np.ndarray) -> np.ndarray:
    """The inverse of ``_codes``: (N,) -> (N, 3) uint8."""
    return np.ascontiguousarray(codes, dtype="<u4").view(np.uint8).reshape(-1, 4)[:, :3]


@functools.cache
def _palette_map() -> _PaletteMap:
    return _PaletteMap()


def _palette_image(frame: np.ndarray):
    """A frame as a Pillow "P" image in the fixed palette."""
    from PIL import Image

    mapping = _palette_map()
    image = Image.fromarray(mapping.indices(frame))  # mode "L"; the palette makes it "P"
    image.putpalette(mapping.palette)
    return image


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
