"""The Human Intent Neural Network: a feed-forward net from the person's features to its future
poses at all horizons at once, and its checkpoint format.

Outputs per horizon: (x, y, sin dtheta, cos dtheta) in the person's current frame (see
``fa_marl.hinn.features``). The network works in normalised units inside; its inputs are
standardised with mean/std fitted on the training split, and its raw outputs are mapped back
to metres by the training split's target mean/std, so ``forward`` returns physical units and
the loss is computed in them.

``residual="ctrv"`` (an option) adds the net's output to the CTRV prediction computed from
the sample's own (v, w), so that the net learns a correction to the physics model.

Loss (``pose_loss``): mean over samples and horizons of the squared position error (m^2)
plus ``heading_length^2`` times the squared error of (sin, cos) of the heading change: a
heading error of ``e`` rad costs about as much as a position error of ``heading_length * e``
m (default 1 m), so the loss is in m^2 throughout. ``loss="euclid"`` uses the same two terms
unsquared (m), the quantity ADE/FDE average.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from fa_marl.common.manifest import CheckpointError, read_torch_checkpoint
from fa_marl.hinn.features import V_INDEX, W_INDEX, FeatureSpec, poses_from_targets

CHECKPOINT_FORMAT = "fa_marl.hinn.checkpoint/1"
RESIDUALS = ("none", "ctrv")
LOSSES = ("mse", "euclid")
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "hinn_v1.pt"


@dataclass(frozen=True)
class ModelConfig:
    hidden: tuple[int, ...] = (128, 512, 128)  #: hidden layer sizes (the study's)
    residual: str = "ctrv"  #: "none" or "ctrv": learn a correction to CTRV
    heading_length: float = 1.0  #: m per unit of (sin, cos) error in the loss
    loss: str = "euclid"  #: "mse" (m^2) or "euclid" (m: Euclidean distances, not squared)
    #: feature names the net does not see. Default: the WORLD heading (sin, cos), which the
    #: study used but which is not rotation invariant; on the validation split it let the net
    #: memorise training episodes (HINN/CTRV FDE@1s 0.73 with it, 0.67 without, MSE loss).
    exclude: tuple[str, ...] = ("sin_heading", "cos_heading")
    features: FeatureSpec = field(default_factory=FeatureSpec)

    def __post_init__(self) -> None:
        unknown = set(self.exclude) - set(self.features.names)
        if unknown:
            raise ValueError(f"exclude names unknown features {sorted(unknown)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be positive layer sizes, got {self.hidden}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.residual not in RESIDUALS:
            raise ValueError(f"residual must be one of {RESIDUALS}, got {self.residual!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["exclude"] = list(self.exclude)
        d["features"] = self.features.to_dict()
        return d

    @property
    def input_index(self) -> list[int]:
        """Positions (in the feature vector) of the features the net sees."""
        return [i for i, n in enumerate(self.features.names) if n not in self.exclude]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        return cls(
            hidden=tuple(int(h) for h in d["hidden"]),
            residual=str(d["residual"]),
            heading_length=float(d["heading_length"]),
            loss=str(d["loss"]),
            exclude=tuple(d["exclude"]),
            features=FeatureSpec.from_dict(d["features"]),
        )


def ctrv_targets_torch(v: torch.Tensor, w: torch.Tensor, horizons: torch.Tensor) -> torch.Tensor:
    """CTRV prediction (N, H, 4) as (x, y, sin, cos), the same arc as
    ``fa_marl.algos.predictors.ctrv_predict`` (sinc form, exact at w = 0)."""
    t = horizons[None, :]
    turn = w[:, None] * t
    dist = v[:, None] * t
    x = dist * torch.sinc(turn / torch.pi)
    y = dist * torch.sin(turn / 2) * torch.sinc(turn / (2 * torch.pi))
    return torch.stack((x, y, torch.sin(turn), torch.cos(turn)), dim=-1)


class HinnNet(nn.Module):
    """MLP features (N, F) -> future poses (N, H, 4) in metres / (sin, cos)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        spec = config.features
        n_in, n_h = len(config.input_index), len(spec.horizons)
        layers: list[nn.Module] = []
        width = n_in
        for h in config.hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_h * 4))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("horizons", torch.tensor(spec.horizons, dtype=torch.float32))
        self.register_buffer("input_index", torch.tensor(config.input_index, dtype=torch.long))
        self.register_buffer("in_mean", torch.zeros(n_in))
        self.register_buffer("in_std", torch.ones(n_in))
        self.register_buffer("out_mean", torch.zeros(n_h, 4))
        self.register_buffer("out_std", torch.ones(n_h, 4))

    def fit_normalisation(self, features: torch.Tensor, targets: torch.Tensor) -> None:
        """Set input and output mean/std from (training) data; constant columns get std 1."""
        base = self.base(features.float()).double()
        residual = targets.double() - base
        features = features[:, self.input_index].double()
        for mean_buf, std_buf, data in (
            (self.in_mean, self.in_std, features),
            (self.out_mean, self.out_std, residual),
        ):
            mean, std = data.mean(0), data.std(0)
            std = torch.where(std > 1e-6, std, torch.ones_like(std))
            mean_buf.copy_(mean.float())
            std_buf.copy_(std.float())

    def base(self, x: torch.Tensor) -> torch.Tensor:
        """What the net's output is added to: zeros, or the CTRV prediction."""
        n_h = self.horizons.shape[0]
        if self.config.residual == "ctrv":
            return ctrv_targets_torch(x[:, V_INDEX], x[:, W_INDEX], self.horizons)
        return torch.zeros(x.shape[0], n_h, 4, dtype=x.dtype, device=x.device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        inputs = x[:, self.input_index]
        raw = self.mlp((inputs - self.in_mean) / self.in_std).view(x.shape[0], -1, 4)
        return self.base(x) + raw * self.out_std + self.out_mean


def pose_loss(
    pred: torch.Tensor, target: torch.Tensor, heading_length: float = 1.0, kind: str = "mse"
):
    """Mean over samples and horizons of ``|dxy|^2 + L^2 |d(sin, cos)|^2`` (m^2, "mse") or
    of ``|dxy| + L |d(sin, cos)|`` (m, "euclid": what ADE/FDE measure)."""
    pos = (pred[..., :2] - target[..., :2]).pow(2).sum(-1)
    head = (pred[..., 2:] - target[..., 2:]).pow(2).sum(-1)
    if kind == "euclid":
        return ((pos + 1e-12).sqrt() + heading_length * (head + 1e-12).sqrt()).mean()
    return (pos + heading_length**2 * head).mean()


# -- checkpoints ------------------------------------------------------------------------
def checkpoint_dict(net: HinnNet, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "format": CHECKPOINT_FORMAT,
        "model_config": net.config.to_dict(),
        "feature_names": net.config.features.names,
        "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        "extra": extra or {},
    }


def load_checkpoint(path: str | os.PathLike | None = None) -> tuple[HinnNet, dict[str, Any]]:
    """Load a HINN checkpoint (default: the shipped ``fa_marl/checkpoints/hinn_v1.pt``).

    Returns ``(net in eval mode, checkpoint dict)``. A missing file, a file torch cannot
    read, or one without the right keys and shapes raises ``CheckpointError``.
    """
    path = Path(path) if path is not None else DEFAULT_CHECKPOINT
    if not path.is_file():
        raise CheckpointError(
            f"HINN checkpoint {path} not found: train one with `fa-marl train-hinn --data DIR "
            f"--out {path}` (the package ships fa_marl/checkpoints/hinn_v1.pt)"
        )
    ckpt = read_torch_checkpoint(path, "HINN checkpoint")
    problem = _checkpoint_problem(ckpt)
    if problem:
        raise CheckpointError(f"checkpoint {path} is corrupt or not a HINN checkpoint: {problem}")
    config = ModelConfig.from_dict(ckpt["model_config"])
    net = HinnNet(config)
    try:
        net.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as err:
        raise CheckpointError(
            f"checkpoint {path} is corrupt or not a HINN checkpoint: {err}"
        ) from None
    params = torch.cat([p.flatten() for p in net.state_dict().values()])
    if not torch.isfinite(params).all():
        raise CheckpointError(f"checkpoint {path} is corrupt: non-finite weights")
    net.eval()
    return net, ckpt


def _checkpoint_problem(ckpt: Any) -> str | None:
    if not isinstance(ckpt, dict):
        return f"expected a dict, got {type(ckpt).__name__}"
    if ckpt.get("format") != CHECKPOINT_FORMAT:
        return f"format is {ckpt.get('format')!r}, expected {CHECKPOINT_FORMAT!r}"
    for key in ("model_config", "state_dict", "feature_names"):
        if key not in ckpt:
            return f"key {key!r} is missing"
    try:
        config = ModelConfig.from_dict(ckpt["model_config"])
    except (KeyError, TypeError, ValueError) as err:
        return f"bad model_config: {err}"
    if list(ckpt["feature_names"]) != config.features.names:
        return "feature_names do not match the feature spec"
    want = HinnNet(config).state_dict()
    got = ckpt["state_dict"]
    if not isinstance(got, dict):
        return "state_dict is not a dict"
    missing = sorted(set(want) - set(got))
    unexpected = sorted(set(got) - set(want))
    if missing or unexpected:
        return f"state_dict keys differ: missing {missing}, unexpected {unexpected}"
    for key, tensor in want.items():
        if not isinstance(got[key], torch.Tensor) or got[key].shape != tensor.shape:
            shape = getattr(got[key], "shape", None)
            return f"state_dict[{key!r}] has shape {shape}, expected {tuple(tensor.shape)}"
    return None


class HinnPredictor:
    """Numpy inference for one net (fast for single samples; no torch threads involved).

    ``predict(features (N, F)) -> (N, H, 4)``; ``predict_poses`` -> (N, H, 3) (x, y, theta).
    """

    def __init__(self, net: HinnNet) -> None:
        self.config = net.config
        self.horizons = net.horizons.numpy().astype(float)
        sd = {k: v.detach().double().numpy() for k, v in net.state_dict().items()}
        linear = [m for m in net.mlp if isinstance(m, nn.Linear)]
        names = [n for n, m in net.mlp.named_children() if isinstance(m, nn.Linear)]
        self.weights = [(sd[f"mlp.{n}.weight"].T.copy(), sd[f"mlp.{n}.bias"]) for n in names]
        assert len(self.weights) == len(linear)
        self.in_mean, self.in_std = sd["in_mean"], sd["in_std"]
        self.input_index = net.input_index.numpy().copy()
        self.out_mean, self.out_std = sd["out_mean"], sd["out_std"]

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike | None = None) -> HinnPredictor:
        return cls(load_checkpoint(path)[0])

    def predict(self, features: np.ndarray) -> np.ndarray:
        x = np.asarray(features, dtype=float)
        if x.ndim == 1:
            x = x[None]
        h = (x[:, self.input_index] - self.in_mean) / self.in_std
        for i, (w, b) in enumerate(self.weights):
            h = h @ w + b
            if i < len(self.weights) - 1:
                np.maximum(h, 0.0, out=h)
        out = h.reshape(len(x), len(self.horizons), 4) * self.out_std + self.out_mean
        if self.config.residual == "ctrv":
            from fa_marl.algos.predictors import ctrv_predict

            poses = ctrv_predict(x[:, V_INDEX], x[:, W_INDEX], self.horizons)
            out[..., :2] += poses[..., :2]
            out[..., 2] += np.sin(poses[..., 2])
            out[..., 3] += np.cos(poses[..., 2])
        return out

    def predict_poses(self, features: np.ndarray) -> np.ndarray:
        return poses_from_targets(self.predict(features))
