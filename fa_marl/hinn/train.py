"""Training the HINN: shuffled minibatches, Adam, early stopping on the validation loss, the
best checkpoint saved atomically, a progress bar, a loss-curve plot and test metrics.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from fa_marl.common.files import atomic_torch_save, atomic_write_json
from fa_marl.common.provenance import code_version
from fa_marl.hinn.dataset import HinnDataset, load_dataset
from fa_marl.hinn.model import HinnNet, HinnPredictor, ModelConfig, checkpoint_dict, pose_loss


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 200  #: upper bound; early stopping usually ends sooner
    batch_size: int = 512
    lr: float = 1e-3
    weight_decay: float = 0.0
    patience: int = 15  #: epochs without a validation improvement before stopping
    lr_patience: int = 5  #: epochs without improvement before halving the learning rate
    min_delta: float = 1e-4  #: relative improvement that counts
    seed: int = 0
    max_minutes: float | None = 9.0  #: wall-clock cap (the issue allows 10 min on 2 cores)
    #: torch intra-op threads (None: torch's default). 1 by default: for this small net on a
    #: shared 2-core machine, 2 threads ran an epoch 20x slower than 1 (thread contention).
    threads: int | None = 1

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def tensors(td) -> tuple[torch.Tensor, torch.Tensor]:
    """(features (N, F), targets (N, H, 4)) of a split, copied into RAM as float32."""
    return td["features"].clone().float(), td["target"].clone().float()


def train(
    data: str | os.PathLike | HinnDataset,
    out: str | os.PathLike,
    model_config: ModelConfig | None = None,
    train_config: TrainConfig | None = None,
    log_dir: str | os.PathLike | None = None,
    command: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train a HINN on a dataset and write the best checkpoint (by validation loss) to ``out``.

    ``log_dir`` (default: ``<out without suffix>_train/``) receives ``history.json`` and
    ``loss_curve.png``. Returns a summary: best epoch, losses, test FDE/ADE per predictor,
    wall time.
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    tc = train_config or TrainConfig()
    dataset = data if isinstance(data, HinnDataset) else load_dataset(data)
    spec = dataset.spec
    mc = model_config or ModelConfig(features=spec)
    if mc.features != spec:
        mc = dataclasses.replace(mc, features=spec)
    out = Path(out)
    log_dir = Path(log_dir) if log_dir is not None else out.with_name(out.stem + "_train")
    if tc.threads:
        torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    gen = torch.Generator().manual_seed(tc.seed)

    x_train, y_train = tensors(dataset.train)
    x_val, y_val = tensors(dataset.val)
    if len(x_train) == 0 or len(x_val) == 0:
        raise ValueError("the dataset's train and val splits must not be empty")
    net = HinnNet(mc)
    net.fit_normalisation(x_train, y_train)
    opt = torch.optim.Adam(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
        opt, factor=0.5, patience=tc.lr_patience, threshold=tc.min_delta
    )
    history: list[dict[str, float]] = []
    best = {"val": math.inf, "epoch": -1}
    best_state = None
    stale = 0
    stop_reason = "max epochs"
    n = len(x_train)
    bar = tqdm(range(tc.epochs), desc="train-hinn", unit="epoch", disable=not progress)
    for epoch in bar:
        net.train()
        perm = torch.randperm(n, generator=gen)
        total, count = 0.0, 0
        for start in range(0, n, tc.batch_size):
            idx = perm[start : start + tc.batch_size]
            loss = pose_loss(net(x_train[idx]), y_train[idx], mc.heading_length, mc.loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
        train_loss = total / count
        val_loss = evaluate_loss(net, x_val, y_val, mc.heading_length, mc.loss)
        sched.step(val_loss)
        history.append(
            {
                "epoch": epoch,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "lr": opt.param_groups[0]["lr"],
                "wall_s": time.perf_counter() - t0,
            }
        )
        if val_loss < best["val"] * (1 - tc.min_delta):
            best = {"val": val_loss, "epoch": epoch, "train": train_loss}
            stale = 0
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            atomic_torch_save(
                checkpoint_dict(net, _extra(dataset, mc, tc, best, command, final=False)), out
            )
        else:
            stale += 1
        bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}", best=best["epoch"])
        if stale >= tc.patience:
            stop_reason = f"early stop (no val improvement for {tc.patience} epochs)"
            break
        if tc.max_minutes is not None and time.perf_counter() - t0 > 60 * tc.max_minutes:
            stop_reason = f"time cap ({tc.max_minutes} min)"
            break
    bar.close()
    train_wall = time.perf_counter() - t0

    # Reload the best weights, score the test split, and rewrite the checkpoint with them.
    net.load_state_dict(best_state)
    net.eval()
    test_loss = evaluate_loss(net, *tensors(dataset.test), mc.heading_length, mc.loss)
    from fa_marl.hinn.evaluate import prediction_report

    report = prediction_report(dataset, HinnPredictor(net), "test")
    best.update(test_loss=test_loss, stop_reason=stop_reason, epochs_run=len(history))
    extra = _extra(dataset, mc, tc, best, command, final=True)
    extra["train_wall_s"] = round(train_wall, 1)
    extra["test_metrics"] = _headline(report)
    atomic_torch_save(checkpoint_dict(net, extra), out)
    log_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(log_dir / "history.json", {"history": history, "best": best})
    unit = "m: position + heading at 1 m" if mc.loss == "euclid" else "m$^2$"
    plot_loss_curve(history, log_dir / "loss_curve.png", best["epoch"], f"loss ({unit})")
    return {
        "checkpoint": str(out),
        "log_dir": str(log_dir),
        "best_epoch": best["epoch"],
        "best_val_loss": best["val"],
        "test_loss": test_loss,
        "epochs_run": len(history),
        "stop_reason": stop_reason,
        "train_wall_s": train_wall,
        "test_metrics": extra["test_metrics"],
        "n_parameters": int(sum(p.numel() for p in net.parameters())),
    }


@torch.no_grad()
def evaluate_loss(net: HinnNet, x, y, heading_length: float, kind: str = "mse") -> float:
    net.eval()
    total = 0.0
    for start in range(0, len(x), 8192):
        pred = net(x[start : start + 8192])
        total += float(pose_loss(pred, y[start : start + 8192], heading_length, kind)) * len(pred)
    return total / max(len(x), 1)


def _headline(report: dict) -> dict[str, Any]:
    """The test split's overall ADE/FDE per predictor and horizon, and the criteria."""
    return {
        "split": report["split"],
        "n_samples": report["n_samples"],
        "overall": {p: report["predictors"][p]["overall"] for p in report["predictors"]},
        "criteria": report["criteria"],
    }


def _extra(dataset, mc, tc, best, command, final) -> dict[str, Any]:
    meta = dataset.metadata
    return {
        "command": command,
        "train_config": tc.to_dict(),
        "model_config": mc.to_dict(),
        "best": dict(best),
        "final": final,
        "dataset": {
            "path": str(dataset.path),
            "seed": meta["settings"]["seed"],
            "counts": meta["counts"],
            "code_version": meta["code_version"],
            "env_config": meta["env_config"],
        },
        "code_version": code_version(),
        "torch": str(torch.__version__),
    }


def plot_loss_curve(
    history: list[dict], path: str | os.PathLike, best_epoch: int, ylabel: str = "loss"
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(epochs, [h["train_loss"] for h in history], label="train")
    ax.plot(epochs, [h["val_loss"] for h in history], label="validation")
    if best_epoch >= 0:
        ax.axvline(best_epoch, color="gray", ls="--", lw=1, label=f"best (epoch {best_epoch})")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.set_title("HINN training")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def read_history(log_dir: str | os.PathLike) -> dict:
    return json.loads((Path(log_dir) / "history.json").read_text())


def overfit_tiny_batch(
    features: torch.Tensor, targets: torch.Tensor, steps: int = 300, seed: int = 0
) -> tuple[float, float]:
    """Train a fresh net on one small batch; (initial loss, final loss). A sanity check."""
    torch.manual_seed(seed)
    spec_h = targets.shape[1]
    from fa_marl.hinn.features import FeatureSpec

    spec = FeatureSpec()
    if spec_h != len(spec.horizons):
        raise ValueError("targets' horizons do not match the default feature spec")
    net = HinnNet(ModelConfig(features=spec))
    net.fit_normalisation(features, targets)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    with torch.no_grad():
        first = float(pose_loss(net(features), targets))
    for _ in range(steps):
        loss = pose_loss(net(features), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return first, float(pose_loss(net(features), targets))
