"""The HINN checkpoint's manifest: ``fa_marl.common.manifest`` plus the dataset and the
training record."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fa_marl.common.manifest import write_manifest as write_common_manifest


def write_manifest(path: Path, checkpoint: Path, summary: dict[str, Any], dataset) -> dict:
    """Write ``path`` (JSON): the common manifest fields, the dataset, the training record
    and the test-split prediction metrics (``evaluation``)."""
    import torch

    ckpt = torch.load(checkpoint, map_location="cpu", weights_only=True)
    extra = ckpt.get("extra", {})
    meta = dataset.metadata
    wall = (meta.get("collect_wall_s") or 0.0) + summary["train_wall_s"]
    return write_common_manifest(
        checkpoint,
        path=path,
        method="hinn",
        command=extra.get("command"),
        seed=extra["train_config"]["seed"],
        env_config=meta["env_config"],
        # one sample per control step, except the last 2 s of each episode (no future there):
        # a lower bound on the env steps the collection took
        env_steps=meta["counts"]["total"],
        wall_time_s=wall,
        evaluation=summary["test_metrics"],
        commands={"collect": meta.get("request", {}).get("command"), "train": extra.get("command")},
        seeds={"dataset": meta["settings"]["seed"], "train": extra["train_config"]["seed"]},
        dataset_code_version=meta["code_version"],
        torch=str(torch.__version__),
        dataset={
            "counts": meta["counts"],
            "collect_wall_s": meta.get("collect_wall_s"),
            "settings": meta["settings"],
        },
        model_config=extra.get("model_config"),
        n_parameters=summary["n_parameters"],
        train_config=extra.get("train_config"),
        training={
            "best_epoch": summary["best_epoch"],
            "epochs_run": summary["epochs_run"],
            "stop_reason": summary["stop_reason"],
            "best_val_loss_m2": summary["best_val_loss"],
            "test_loss_m2": summary["test_loss"],
            "train_wall_s": round(summary["train_wall_s"], 1),
        },
    )
