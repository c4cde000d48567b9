"""A learned model of the navigation stack for MCTS: a small MLP that predicts the robot's
next command (v, w) toward a moving goal, fitted to the stack's own steps.

The unicycle ``RobotModel`` pursues an aim point with a fixed gain; the stack instead samples
velocity arcs and scores them, so its speed changes come in steps and it turns harder near
the goal. The MLP reads, in the robot's frame (x ahead, y to its left; m, m/s, rad/s):

    the goal (x, y), its distance, the cos and sin of its bearing, the goal's velocity
    (x, y) over the step, and the robot's commanded (v, w) now            -- 9 values

and, in a model fitted with obstacle sectors (``obstacle_sectors`` K > 0), what the stack
steers around: K equal sectors of bearing around the robot's heading (sector 0 straight
ahead), each the proximity ``max(0, 1 - d / SECTOR_RANGE)`` of its nearest obstacle point
(``models.stack_points``: the robot's lidar points at the decision, off the person's body, held
fixed in the world) or of the person's disc at its pose now             -- K values

and predicts the change of (v, w) over the step. ``LearnedRobotModel.step`` clips that change
to the robot's acceleration limits and the result to its speed and turn-rate limits, then
integrates it along the chord of the arc as ``RobotModel`` does. A model without sectors
(the shipped ``robot_mlp_v1.pt``) does not see obstacles, as the unicycle does not (the
stack steers around them; the search scores a contact on the path).

Checkpoints (``save_robot_mlp``/``load_robot_mlp``) hold the weights, the input and output
scales and the sector count; the forward pass is numpy (the search's batches are 32 paths:
no tensor overhead). Trained by ``experiments/mcts/train_robot_model.py``.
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
from fa_marl.envs.geometry import wrap_angle

CHECKPOINT_FORMAT = "fa_marl.robot_mlp.v1"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "checkpoints" / "robot_mlp_v1.pt"
N_FEATURES = 9  #: the goal and command features, before any obstacle sector
SECTOR_RANGE = 2.0  #: m: an obstacle point this far or farther reads proximity 0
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


def obstacle_sectors(
    state: np.ndarray,
    points: np.ndarray,
    person: np.ndarray,
    person_radius: float,
    n_sectors: int,
) -> np.ndarray:
    """(B, K) proximities in [0, 1] of the nearest of ``points`` (P, 2, world frame) or of
    the person's disc (centre ``person``, x, y; radius ``person_radius`` m) in each of K
    equal sectors of bearing around robot states ``state`` (B, 5); sector 0 is centred on
    the heading, sector k at ``2 pi k / K`` counterclockwise. Proximity: ``max(0, 1 - d /
    SECTOR_RANGE)``, d the distance from the robot's centre (to the disc's edge), m."""
    x, y, theta = state[:, 0, None], state[:, 1, None], state[:, 2, None]
    px = np.append(points[:, 0], person[0])[None]
    py = np.append(points[:, 1], person[1])[None]
    dx, dy = px - x, py - y  # (B, P + 1)
    distance = np.hypot(dx, dy)
    distance[:, -1] -= person_radius
    width = 2 * np.pi / n_sectors
    bearing = wrap_angle(np.arctan2(dy, dx) - theta)
    sector = np.floor((bearing + width / 2) / width).astype(int) % n_sectors
    proximity = np.clip(1.0 - distance / SECTOR_RANGE, 0.0, 1.0)
    out = np.zeros((len(state), n_sectors))
    rows = np.broadcast_to(np.arange(len(state))[:, None], sector.shape)
    np.maximum.at(out, (rows, sector), proximity)
    return out


class StackMLP(nn.Module):
    """features (B, 9 + K) -> change of (v, w) over one step (B, 2), m/s and rad/s. Inputs
    are standardised by ``mean``/``scale`` (whose length sets K, the obstacle sectors),
    outputs scaled by ``out_scale`` (training set's)."""

    def __init__(self, mean, scale, out_scale, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        self.hidden = tuple(hidden)
        self.n_sectors = len(mean) - N_FEATURES
        if self.n_sectors < 0:
            raise ValueError(f"a stack model reads at least {N_FEATURES} features, got {len(mean)}")
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.register_buffer("out_scale", torch.as_tensor(out_scale, dtype=torch.float32))
        layers: list[nn.Module] = []
        width = N_FEATURES + self.n_sectors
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
        self.n_sectors = net.n_sectors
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

    def features(
        self,
        state: np.ndarray,
        goal: np.ndarray,
        goal_next: np.ndarray,
        points: np.ndarray | None = None,
        person: np.ndarray | None = None,
    ) -> np.ndarray:
        """(B, 9 + K) inputs; ``points`` and ``person`` as ``step``'s."""
        features = stack_features(state, goal, goal_next, self.config.dt)
        if not self.n_sectors:
            return features
        if points is None or person is None:
            raise ValueError(
                f"this robot model reads {self.n_sectors} obstacle sectors: step() needs the "
                "stack's obstacle points and the person's position"
            )
        sectors = obstacle_sectors(state, points, person, self.config.person.radius, self.n_sectors)
        return np.concatenate((features, sectors), axis=1)

    def step(
        self,
        state: np.ndarray,
        goal: np.ndarray,
        goal_next: np.ndarray,
        points: np.ndarray | None = None,
        person: np.ndarray | None = None,
    ) -> None:
        """Advance ``state`` (B, 5: x, y, theta, v, w; updated in place) one control step
        toward ``goal`` (B, 2), which moves to ``goal_next`` (B, 2) during the step.
        ``points`` (P, 2, world frame: ``models.stack_points``) and the person's position
        ``person`` (x, y, world frame, at the step's start) are read by a model with
        obstacle sectors and required for it; a model without them ignores both."""
        lim, dt = self.config.robot, self.config.dt
        change = self.change(self.features(state, goal, goal_next, points, person))
        dv, dw = lim.max_accel * dt, lim.max_turn_accel * dt
        v = np.clip(
            state[:, 3] + np.clip(change[:, 0], -dv, dv), -lim.max_reverse_speed, lim.max_speed
        )
        w = np.clip(
            state[:, 4] + np.clip(change[:, 1], -dw, dw), -lim.max_turn_rate, lim.max_turn_rate
        )
        advance_unicycle(state, v, w, dt)


def save_robot_mlp(net: StackMLP, path: str | Path) -> None:
    """The checkpoint, written atomically (its manifest is written beside it by the caller).
    A model without obstacle sectors is saved as before they existed (the same bytes)."""
    ckpt = {"format": CHECKPOINT_FORMAT, "hidden": list(net.hidden)}
    if net.n_sectors:
        ckpt.update(obstacle_sectors=net.n_sectors, sector_range_m=SECTOR_RANGE)
    ckpt["state_dict"] = {k: v.detach().clone() for k, v in net.state_dict().items()}
    atomic_torch_save(ckpt, path)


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
    # Files from before the sectors hold neither key: no sectors, nothing to check.
    sectors = ckpt.get("obstacle_sectors", 0)
    sector_range = ckpt.get("sector_range_m", SECTOR_RANGE)
    if sectors != net.n_sectors or (sectors and sector_range != SECTOR_RANGE):
        raise CheckpointError(
            f"robot model {path} does not load: it records {sectors} obstacle sectors of "
            f"{sector_range} m, its weights read {net.n_sectors} and this version "
            f"{SECTOR_RANGE} m"
        )
    if not all(torch.isfinite(v).all() for v in net.state_dict().values()):
        raise CheckpointError(f"robot model {path} is corrupt: non-finite weights")
    return LearnedRobotModel(net.eval(), config)
