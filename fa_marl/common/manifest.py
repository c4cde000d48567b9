"""The manifest beside every trained checkpoint: how it was made and how good it is.

``CHECKPOINT.json`` sits next to ``CHECKPOINT.pt`` (same stem). Every manifest holds:

==================  ===================================================================
``checkpoint``      the checkpoint's file name
``sha256``          its SHA-256; a checkpoint that does not match is refused
``size_bytes``      its size
``method``          the method that trained it (``hinn``, ``td3``, ...)
``command``         the command line that produced it
``seed``            the training seed
``code_version``    ``fa_marl.common.provenance.code_version()`` at training time
``env_config``      ``EnvConfig.to_dict()`` of the env it was trained on (observation and
                    action layouts derive from it)
``env_steps``       real environment steps used (collection included): the budget by which
                    model-based and model-free methods are compared
``wall_time_s``     training wall time, s (collection included)
``evaluation``      figures measured on the result (e.g. a suite's summary), or ``{}``
``created``         ISO time stamp
==================  ===================================================================

Methods add their own keys beside these (e.g. the HINN's dataset counts).
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path
from typing import Any

from fa_marl.common.files import atomic_write_json, file_sha256
from fa_marl.common.provenance import code_version

REQUIRED_KEYS = (
    "checkpoint",
    "sha256",
    "size_bytes",
    "method",
    "command",
    "seed",
    "code_version",
    "env_config",
    "env_steps",
    "wall_time_s",
    "evaluation",
)


class CheckpointError(RuntimeError):
    """A missing, unreadable, corrupt or foreign checkpoint; the message names the file and
    the problem. Every checkpoint loader in fa_marl raises this type (or a subclass)."""


class ManifestError(RuntimeError):
    """A missing, unreadable or incomplete manifest, or one that does not match its
    checkpoint; the message names the file and the problem."""


def read_torch_checkpoint(path: str | os.PathLike, what: str = "checkpoint") -> Any:
    """``torch.load(path, weights_only=True)`` on the CPU; a file torch cannot read raises
    ``CheckpointError`` naming it (``what``: how the message calls it, e.g. ``track model``)."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many types for a bad file
        raise CheckpointError(
            f"{what} {path} is corrupt: it cannot be read ({type(err).__name__}: {err})"
        ) from None


def manifest_path(checkpoint: str | os.PathLike) -> Path:
    """Where the manifest of ``checkpoint`` lives: same folder and stem, suffix ``.json``."""
    return Path(checkpoint).with_suffix(".json")


def write_manifest(
    checkpoint: str | os.PathLike,
    *,
    method: str,
    command: str,
    seed: int,
    env_config: dict[str, Any],
    env_steps: int,
    wall_time_s: float,
    evaluation: dict[str, Any] | None = None,
    path: str | os.PathLike | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Write the manifest of an existing checkpoint (atomically) and return it."""
    checkpoint = Path(checkpoint)
    manifest = {
        "checkpoint": checkpoint.name,
        "sha256": file_sha256(checkpoint),
        "size_bytes": checkpoint.stat().st_size,
        "method": method,
        "command": command,
        "seed": int(seed),
        "code_version": code_version(),
        "env_config": env_config,
        "env_steps": int(env_steps),
        "wall_time_s": round(float(wall_time_s), 1),
        "evaluation": evaluation or {},
        "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        **extra,
    }
    atomic_write_json(path or manifest_path(checkpoint), manifest)
    return manifest


def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """Read a manifest and check that it has every ``REQUIRED_KEYS`` entry."""
    path = Path(path)
    if not path.is_file():
        raise ManifestError(f"manifest {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ManifestError(f"manifest {path} is not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ManifestError(f"manifest {path} must hold a JSON object")
    missing = [key for key in REQUIRED_KEYS if key not in data]
    if missing:
        raise ManifestError(f"manifest {path} lacks {', '.join(missing)}")
    return data


def verify_checkpoint(checkpoint: str | os.PathLike, manifest: dict[str, Any]) -> str:
    """The checkpoint's SHA-256, after checking it against ``manifest["sha256"]``."""
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise ManifestError(f"checkpoint {checkpoint} does not exist")
    digest = file_sha256(checkpoint)
    if digest != manifest["sha256"]:
        raise ManifestError(
            f"checkpoint {checkpoint} does not match its manifest (sha256 {digest[:12]}..., "
            f"manifest says {str(manifest['sha256'])[:12]}...): a corrupt or replaced file"
        )
    return digest
