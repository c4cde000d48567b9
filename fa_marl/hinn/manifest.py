"""The manifest written beside every trained checkpoint: how it was made and how good it is."""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

from fa_marl.hinn.util import atomic_write_json, code_version, jsonable


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_manifest(path: Path, checkpoint: Path, summary: dict[str, Any], dataset) -> dict:
    """Write ``path`` (JSON): commands, seeds, code versions, sizes and test metrics."""
    import torch

    ckpt = torch.load(checkpoint, map_location="cpu", weights_only=True)
    extra = ckpt.get("extra", {})
    meta = dataset.metadata
    manifest = {
        "checkpoint": checkpoint.name,
        "sha256": file_sha256(checkpoint),
        "size_bytes": checkpoint.stat().st_size,
        "commands": {
            "collect": meta.get("request", {}).get("command"),
            "train": extra.get("command"),
        },
        "seeds": {"dataset": meta["settings"]["seed"], "train": extra["train_config"]["seed"]},
        "code_version": {"train": code_version(), "dataset": meta["code_version"]},
        "torch": str(torch.__version__),
        "dataset": {
            "counts": meta["counts"],
            "collect_wall_s": meta.get("collect_wall_s"),
            "settings": meta["settings"],
        },
        "model_config": extra.get("model_config"),
        "n_parameters": summary["n_parameters"],
        "train_config": extra.get("train_config"),
        "training": {
            "best_epoch": summary["best_epoch"],
            "epochs_run": summary["epochs_run"],
            "stop_reason": summary["stop_reason"],
            "best_val_loss_m2": summary["best_val_loss"],
            "test_loss_m2": summary["test_loss"],
            "train_wall_s": round(summary["train_wall_s"], 1),
        },
        "test_metrics": summary["test_metrics"],
        "created_unix": time.time(),
    }
    atomic_write_json(path, jsonable(manifest))
    return manifest


def read_manifest(path: str | os.PathLike) -> dict:
    return json.loads(Path(path).read_text())
