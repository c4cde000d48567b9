"""How well models of the navigation stack predict where the robot goes under a goal: MCTS's
unicycle (``RobotModel``, through ``kinematics.UnicycleRobot``) against a small MLP fitted to
a World Model run's round-0 data, both with the person's real velocities.

    python experiments/world_model/robot_models.py RUN_DIR [--epochs 10] [--out OUT.json]

The MLP reads the goal in the robot's frame (x, y, distance, cos and sin of the bearing),
the robot's and the person's velocities, the robot's position and heading in the person's
frame (13 values, no scan: the stack's obstacle avoidance is left out, as the unicycle
leaves it out), and predicts the one-step change of the robot's (v, w); it trains on the
first 80% of the run's episodes. On the other 20%: the one-step R^2 of each model's change
of v and w, and the open-loop error of the robot's position after 5, 10 and 20 steps (0.5,
1, 2 s) from every 10th step, each model stepping its own robot (``LatentKinematics``
integrates the velocities) beside the real person's velocities; with the real robot
velocities the same integration shows the kinematics' own error.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from fa_marl.algos.world_model.kinematics import LatentKinematics, UnicycleRobot
from fa_marl.algos.world_model.train import load_rounds, load_run_models
from fa_marl.common.files import atomic_write_json
from fa_marl.envs.observation import robot_layout

HORIZONS = (5, 10, 20)  #: open-loop steps at which the position error is read


def robot_features(state: torch.Tensor, action: torch.Tensor, config) -> torch.Tensor:
    """[N, 13] features of relative states ``state`` [N, 47] under goal actions [N, 2]:
    the goal in the robot's frame (x, y m, distance m, cos and sin of the bearing), the
    robot's and the person's (v, w) fields, the robot's position in the person's frame
    (latent units) and the cos and sin of its heading there."""
    layout = robot_layout(config)
    newest = layout.slices["robot_history"].stop - 2
    x = state[:, newest] * config.position_scale
    y = state[:, newest + 1] * config.position_scale
    heading = state[:, layout.slices["relative_heading"].start] * math.pi
    goal = action.clamp(-1, 1) * config.goal_range
    dx, dy = goal[:, 0] - x, goal[:, 1] - y
    c, s = torch.cos(heading), torch.sin(heading)
    fx, fy = c * dx + s * dy, -s * dx + c * dy
    bearing = torch.atan2(fy, fx)
    velocities = state[
        :, layout.slices["robot_velocity"].start : layout.slices["person_velocity"].stop
    ]
    return torch.cat(
        [
            torch.stack([fx, fy, torch.hypot(fx, fy), torch.cos(bearing), torch.sin(bearing)], 1),
            velocities,
            torch.stack([x / config.position_scale, y / config.position_scale, c, s], 1),
        ],
        1,
    )


class VelocityMLP(nn.Module):
    """(features) -> the change of the robot's (v, w) fields, inputs and outputs
    standardised by the training set's statistics."""

    def __init__(self, features: torch.Tensor, targets: torch.Tensor, width: int = 256):
        super().__init__()
        self.register_buffer("mu", features.mean(0))
        self.register_buffer("sd", features.std(0) + 1e-6)
        self.register_buffer("out_sd", targets.std(0))
        self.net = nn.Sequential(
            nn.Linear(features.shape[1], width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(),
            nn.Linear(width, targets.shape[1]),
        )  # fmt: skip

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net((features - self.mu) / self.sd) * self.out_sd


def fit(features, targets, epochs: int, seed: int = 0) -> VelocityMLP:
    """The MLP after ``epochs`` of Adam (1e-3, batches of 256) on the squared error."""
    torch.manual_seed(seed)
    model = VelocityMLP(features, targets)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    g = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(features), generator=g)
        for start in range(0, len(features), 256):
            i = order[start : start + 256]
            loss = ((model(features[i]) - targets[i]) / model.out_sd).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return model.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg, _, _, _ = load_run_models(args.run_dir)
    config = cfg.env_config()
    layout = robot_layout(config)
    relative = layout.slices["lidar"].start
    velocity = layout.slices["robot_velocity"]
    episodes = load_rounds(args.run_dir, 1, layout.size)[0]
    states = [torch.as_tensor(o[:, :relative]) for o in episodes.observations]
    actions = [torch.as_tensor(a) for a in episodes.actions]
    split = int(0.8 * len(states))

    def pairs(idx):
        z = torch.cat([states[i][:-1] for i in idx])
        return z, torch.cat([states[i][1:] for i in idx]), torch.cat([actions[i] for i in idx])

    z, nxt, a = pairs(range(split))
    mlp = fit(robot_features(z, a, config), nxt[:, velocity] - z[:, velocity], args.epochs)
    kinematics = LatentKinematics(config, 0)
    unicycle = UnicycleRobot(config, 0)

    def mlp_step(cur, real_next, action):
        drawn = real_next.clone()
        with torch.no_grad():
            drawn[:, velocity] = cur[:, velocity] + mlp(robot_features(cur, action, config))
        return kinematics(cur, drawn, action)

    models = {"unicycle": unicycle, "mlp": mlp_step, "true velocities": kinematics}
    z, nxt, a = pairs(range(split, len(states)))
    change = nxt[:, velocity] - z[:, velocity]
    record = {"run": str(args.run_dir), "train_episodes": split, "epochs": args.epochs}
    record["held_out_steps"] = len(z)
    print(f"{len(states) - split} held-out episodes, {len(z)} steps")
    for name in ("unicycle", "mlp"):
        predicted = models[name](z, nxt, a)[:, velocity] - z[:, velocity]
        r2 = 1 - (predicted - change).pow(2).mean(0) / change.var(0)
        record[f"{name}_one_step_r2"] = r2.tolist()
        print(f"{name}: one-step R^2 of the change of v {r2[0]:+.2f}, of w {r2[1]:+.2f}")
    newest = layout.slices["robot_history"].stop - 2
    errors = {name: {h: [] for h in HORIZONS} for name in models}
    for i in range(split, len(states)):
        s, act = states[i], actions[i]
        starts = torch.arange(0, len(act) - max(HORIZONS), 10)
        for name, step in models.items():
            cur = s[starts]
            for h in range(1, max(HORIZONS) + 1):
                cur = step(cur, s[starts + h], act[starts + h - 1])
                if h in HORIZONS:
                    gap = cur[:, newest : newest + 2] - s[starts + h, newest : newest + 2]
                    errors[name][h] += (gap.norm(dim=-1) * config.position_scale).tolist()
    for name, by_h in errors.items():
        record[f"{name}_position_error_m"] = {str(h): float(np.mean(e)) for h, e in by_h.items()}
        cells = ", ".join(f"{h * config.dt:g} s {np.mean(e):.3f} m" for h, e in by_h.items())
        print(f"{name}: open-loop robot position error {cells} ({len(by_h[20])} starts)")
    if args.out is not None:
        atomic_write_json(args.out, record)


if __name__ == "__main__":
    main()
