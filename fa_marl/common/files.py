"""Atomic file writes, SHA-256 digests and strict-JSON conversion.

A file that takes long to produce (a dataset shard, a checkpoint, a run folder, a video) is
written to a temporary name beside its destination and renamed into place, so an interrupted
writer never leaves a truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def text_sha256(text: str, length: int | None = None) -> str:
    """SHA-256 (hex) of a UTF-8 string, optionally cut to ``length`` characters."""
    digest = hashlib.sha256(text.encode()).hexdigest()
    return digest if length is None else digest[:length]


def temp_path_beside(path: Path) -> str:
    """A fresh temporary file name in ``path``'s folder that keeps ``path``'s suffix (writers
    such as imageio pick the format from it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return tmp


def atomic_write_with(path: str | os.PathLike, write: Callable[[str], None]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    The published file gets the usual permissions (``0o666`` less the umask; ``mkstemp``
    makes private files). On any error the temporary file is removed and the error re-raised.
    """
    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` atomically (temporary file, fsync, rename)."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    atomic_write_with(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Strict JSON (NaN and infinities become null, numpy values plain numbers), indented."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` to memory, then an atomic write: never a half-written checkpoint."""
    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Build a folder under a temporary sibling name; it appears as ``path`` only when the
    ``with`` block ends without an error (otherwise it is removed).

    An existing non-empty ``path`` is refused (``FileExistsError``); an empty one is replaced.
    """
    out = Path(path)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"folder {out} already exists and is not empty")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def to_jsonable(obj: Any) -> Any:
    """A value that ``json.dumps(..., allow_nan=False)`` accepts: dict keys as strings, tuples
    as lists, numpy arrays and scalars as Python values, NaN and infinities as ``None``."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def nulls_to_nan(value: Any) -> Any:
    """The inverse of ``to_jsonable``'s NaN handling: ``None`` values become NaN."""
    if isinstance(value, dict):
        return {k: nulls_to_nan(v) for k, v in value.items()}
    return math.nan if value is None else value
