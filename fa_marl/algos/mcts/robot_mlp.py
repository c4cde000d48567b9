"""A learned model of the navigation stack for MCTS: a small MLP that predicts the robot's
next command (v, w) toward a moving goal, fitted to the stack's own steps.

The unicycle ``RobotModel`` pursues an aim point with a fixed gain; the stack instead samples
velocity arcs and scores them, so its speed changes come in steps and it turns harder near
the goal. The MLP reads, in the robot's frame (x ahead, y to its left; m, m/s, rad/s):

    the goal (x, y), its distance, the cos and sin of its bearing, the goal's velocity
    (x, y) over the step, and the robot's commanded (v, w) now            -- 9 values

and predicts the change of (v, w) over the step. ``LearnedRobotModel.step`` clips that change
to the robot's acceleration limits and the result to its speed and turn-rate limits, then
integrates it along the chord of the arc as ``RobotModel`` does. Like the unicycle it does
not see obstacles (the stack steers around them; the search scores a contact on the path).

Checkpoints (``save_robot_mlp``/``load_robot_mlp``) hold the weights and the input and output
scales; the forward pass is numpy (the search's batches are 32 paths: no tensor overhead).
Trained by ``experiments/mcts/train_robot_model.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from fa_marl.algos.mcts.models import advance_unicycle
from fa_marl.common.files import atomic_torch_save
from fa_marl.common.manifest import (
    CheckpointError,
    manifest_path,
    read_manifest,
    read_torch_checkpoint,
    verify_checkpoint,
)
from fa_marl.config import EnvConfig

CHECKPOINT_FORMAT = "fa_marl.robot_mlp.v1"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "checkpoints" / "robot_mlp_v1.pt"
N_FEATURES = 9
TRAIN_SCRIPT = "experiments/mcts/train_robot_model.py"
#: the robot's mass only sets how hard it pushes in a contact, not the stack's commands
UNCHECKED = frozenset({"robot.mass"})


def stack_features(
    state: np.ndarray, goal: np.ndarray, goal_next: np.ndarray, dt: float
) -> np.ndarray:
    """(B, 9) features of robot states ``state`` (B, 5: x, y, theta, v, w; world frame)
    driving to ``goal`` (B, 2, world frame, m), which moves to ``goal_next`` in ``dt`` s."""
    x, y, theta, v, w = state.T
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = goal[:, 0] - x, goal[:, 1] - y
    gx, gy = c * dx + s * dy, -s * dx + c * dy
    moved = (goal_next - goal) / dt
    ux, uy = c * moved[:, 0] + s * moved[:, 1], -s * moved[:, 0] + c * moved[:, 1]
    distance = np.hypot(gx, gy)
    bearing = np.arctan2(gy, gx)
    return np.stack((gx, gy, distance, np.cos(bearing), np.sin(bearing), ux, uy, v, w), axis=1)


class StackMLP(nn.Module):
    """features (B, 9) -> change of (v, w) over one step (B, 2), m/s and rad/s. Inputs are
    standardised by ``mean``/``scale``, outputs scaled by ``out_scale`` (training set's)."""

    def __init__(self, mean, scale, out_scale, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        self.hidden = tuple(hidden)
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.register_buffer("out_scale", torch.as_tensor(out_scale, dtype=torch.float32))
        layers: list[nn.Module] = []
        width = N_FEATURES
        for h in self.hidden:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        layers.append(nn.Linear(width, 2))
        self.net = nn.Sequential(*layers)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net((features - self.mean) / self.scale) * self.out_scale


class LearnedRobotModel:
    """The navigation stack driving robot_0 toward a goal, as a batched MLP (the
    ``RobotModel`` interface: ``step(state, goal, goal_next)`` updates ``state`` in place).

    Args:
        net: the trained ``StackMLP`` (its weights are copied into numpy arrays).
        config: the env config (robot limits, dt).
    """

    def __init__(self, net: StackMLP, config: EnvConfig) -> None:
        self.config = config
        self.mean = net.mean.double().numpy()
        self.scale = net.scale.double().numpy()
        self.out_scale = net.out_scale.double().numpy()
        linears = [m for m in net.net if isinstance(m, nn.Linear)]
        self.weights = [m.weight.detach().double().numpy().T.copy() for m in linears]
        self.biases = [m.bias.detach().double().numpy().copy() for m in linears]

    def change(self, features: np.ndarray) -> np.ndarray:
        """The predicted change of (v, w), (B, 2), before any limit."""
        h = (features - self.mean) / self.scale
        for weight, bias in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.tanh(h @ weight + bias)
        return (h @ self.weights[-1] + self.biases[-1]) * self.out_scale

    def step(self, state: np.ndarray, goal: np.ndarray, goal_next: np.ndarray) -> None:
        """Advance ``state`` (B, 5: x, y, theta, v, w; updated in place) one control step
        toward ``goal`` (B, 2), which moves to ``goal_next`` (B, 2) during the step."""
        lim, dt = self.config.robot, self.config.dt
        change = self.change(stack_features(state, goal, goal_next, dt))
        dv, dw = lim.max_accel * dt, lim.max_turn_accel * dt
        v = np.clip(
            state[:, 3] + np.clip(change[:, 0], -dv, dv), -lim.max_reverse_speed, lim.max_speed
        )
        w = np.clip(
            state[:, 4] + np.clip(change[:, 1], -dw, dw), -lim.max_turn_rate, lim.max_turn_rate
        )
        advance_unicycle(state, v, w, dt)


def save_robot_mlp(net: StackMLP, path: str | Path) -> None:
    """The checkpoint, written atomically (its manifest is written beside it by the caller)."""
    atomic_torch_save(
        {
            "format": CHECKPOINT_FORMAT,
            "hidden": list(net.hidden),
            "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        },
        path,
    )


def check_fitted_limits(path: Path, fitted: dict, config: EnvConfig) -> None:
    """Refuse a model whose manifest's env config (``fitted``) has another control step or
    robot limit than ``config``; keys the manifest lacks are not checked."""
    now = {"dt": config.dt, **{f"robot.{k}": v for k, v in config.to_dict()["robot"].items()}}
    then = {"dt": fitted.get("dt"), **{f"robot.{k}": v for k, v in fitted.get("robot", {}).items()}}
    differ = [
        f"{key} {then[key]} (this env: {now[key]})"
        for key in sorted(now)
        if then.get(key) is not None and key not in UNCHECKED and then[key] != now[key]
    ]
    if differ:
        raise CheckpointError(
            f"robot model {path} was fitted to another robot: {', '.join(differ)}; "
            f"train one for this robot with {TRAIN_SCRIPT}, or plan with robot_model=unicycle"
        )


def load_robot_mlp(config: EnvConfig, path: str | Path | None = None) -> LearnedRobotModel:
    """Load a robot model (default: the shipped ``fa_marl/checkpoints/robot_mlp_v1.pt``);
    a missing, unreadable or foreign file raises ``CheckpointError`` naming it, one that
    does not match the manifest beside it ``ManifestError``, one whose manifest records a
    control step or robot limits other than ``config``'s ``CheckpointError`` naming them (the
    model learned the stack's steps for those limits; without a manifest nothing is checked)."""
    path = Path(path) if path is not None else DEFAULT_CHECKPOINT
    if not path.is_file():
        raise CheckpointError(f"robot model {path} not found: train one with {TRAIN_SCRIPT}")
    if manifest_path(path).is_file():
        manifest = read_manifest(manifest_path(path))
        verify_checkpoint(path, manifest)
        check_fitted_limits(path, manifest.get("env_config", {}), config)
    ckpt = read_torch_checkpoint(path, "robot model")
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"robot model {path} is not a {CHECKPOINT_FORMAT} checkpoint")
    try:
        state = ckpt["state_dict"]
        net = StackMLP(state["mean"], state["scale"], state["out_scale"], tuple(ckpt["hidden"]))
        net.load_state_dict(state, strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"robot model {path} does not load: {err}") from None
    if not all(torch.isfinite(v).all() for v in net.state_dict().values()):
        raise CheckpointError(f"robot model {path} is corrupt: non-finite weights")
    return LearnedRobotModel(net.eval(), config)
