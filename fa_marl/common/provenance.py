"""What code produced an artefact: package version, git commit, source digests.

Two digests are recorded:

- ``source_sha256``: every ``fa_marl`` source file (``*.py``) as it is on disk, so an
  uncommitted change shows up even where git does not;
- ``sim_source_sha256``: only the sources that decide what the simulator and the HINN
  features produce (``config.py``, ``envs/``, ``hinn/features.py``); a dataset is reusable
  exactly while this one is unchanged.

``loaded_sources()`` hashes the source files of the ``fa_marl`` modules a process has loaded;
comparing these maps across worker processes tells whether they all ran the same code.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: sources whose content decides what the simulator and the HINN features produce
SIM_SOURCES = ("config.py", "envs", "hinn/features.py")


def _tree_digest(rels: tuple[str, ...] | None = None) -> str:
    """SHA-256 (16 hex chars) over the ``*.py`` files under ``rels`` (all of the package when
    None), relative path and bytes of each, in sorted order."""
    digest = hashlib.sha256()
    roots = [PACKAGE_DIR / rel for rel in rels] if rels is not None else [PACKAGE_DIR]
    for root in roots:
        files = sorted(root.rglob("*.py")) if root.is_dir() else [root]
        for f in files:
            if "__pycache__" in f.parts:
                continue
            digest.update(f.relative_to(PACKAGE_DIR).as_posix().encode())
            digest.update(f.read_bytes())
    return digest.hexdigest()[:16]


def sim_source_digest() -> str:
    return _tree_digest(SIM_SOURCES)


def git_state(root: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout that holds the package; (None, None) outside one.

    ``dirty`` ignores untracked files. Without a ``git`` executable the commit is read from
    the ``.git`` files and ``dirty`` is None.
    """
    root = root or PACKAGE_DIR.parent
    if not (root / ".git").exists():
        return None, None
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if head.returncode == 0:
            status = subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=root,
                capture_output=True,
                text=True,
                timeout=10,
            )
            dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
            return head.stdout.strip(), dirty
    except (OSError, subprocess.SubprocessError):
        pass
    return _commit_from_files(root), None


def _commit_from_files(root: Path) -> str | None:
    with contextlib.suppress(OSError, IndexError):
        ref = (root / ".git" / "HEAD").read_text().strip()
        if not ref.startswith("ref:"):
            return ref
        name = ref.split(None, 1)[1]
        ref_file = root / ".git" / name
        if ref_file.exists():
            return ref_file.read_text().strip()
        for line in (root / ".git" / "packed-refs").read_text().splitlines():
            if line.endswith(" " + name):
                return line.split()[0]
    return None


def code_version() -> dict[str, Any]:
    """The package version, git commit and dirtiness, and both source digests."""
    import fa_marl

    commit, dirty = git_state()
    return {
        "fa_marl": fa_marl.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "source_sha256": _tree_digest(),
        "sim_source_sha256": sim_source_digest(),
    }


_SOURCE_CACHE: dict[str, str] = {}


def loaded_sources() -> dict[str, str]:
    """SHA-256 of the source file of every loaded ``fa_marl`` module, by file path.

    A file is hashed when this process first sees its module loaded (close to its import
    time) and remembered, so the map describes the code that was loaded, not the disk now.
    """
    for name, module in list(sys.modules.items()):
        if not (name == "fa_marl" or name.startswith("fa_marl.")):
            continue
        path = getattr(module, "__file__", None)
        if path and path not in _SOURCE_CACHE and path.endswith(".py") and os.path.isfile(path):
            _SOURCE_CACHE[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return dict(_SOURCE_CACHE)


def disk_sources(paths) -> dict[str, str]:
    """SHA-256 of the given files as they are on disk now."""
    return {
        path: hashlib.sha256(Path(path).read_bytes()).hexdigest()
        for path in paths
        if os.path.isfile(path)
    }
