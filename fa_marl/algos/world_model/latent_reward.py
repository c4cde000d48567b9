"""The env's own reward and episode ends, read off a latent z instead of learned by M.

z = [V's latent of the scan, robot_0's relative state] (``vae.latent``). The relative state
holds the robot's newest (x, y) in the person's current frame (``robot_history``'s last
sample, / ``position_scale``), which is all LBGP's reward needs: the robot-person distance
and the robot's bearing from the person's heading. On real observations the reward this
gives equals the env's on every step without an obstacle contact (tested).

The obstacle term is left out: V's reconstruction cannot say when the robot touches an
obstacle. On round 0's scans of a World Model run (16,267 steps, 0.3% of them with a true
range within 0.3 m), the decoded scan's nearest range is within 0.3 m on 25% of the steps
and within 0.1 m on 7%, where it finds only 57% of the true contacts: the decoder blurs the
nearest range, which its squared error over 64 rays barely weighs. In goal mode the
navigation stack keeps the robot off obstacles (the shipped controllers touched none on v1).

``LatentReward(z)`` gives, per latent, LBGP's reward for that state
(``fa_marl.envs.reward.robot_reward_array``) and whether the real env would end the episode
there (the person lost, a robot-person collision); the route's end is M's episode-end head,
which the relative state cannot show. The dream uses it with ``dream_reward="state"``: M then
predicts where the robot and the person go, and the reward is the env's function of that,
not M's regression of it.
"""

from __future__ import annotations

import numpy as np
import torch

from fa_marl.config import EnvConfig
from fa_marl.envs.observation import robot_layout
from fa_marl.envs.reward import robot_reward_array


class LatentReward:
    """The env's per-step reward and episode end as functions of latents z [..., D].

    Args:
        config: the env whose reward and ends are mirrored.
        scan_dims: the size of V's scan latent, z's first values.
    """

    def __init__(self, config: EnvConfig, scan_dims: int) -> None:
        layout = robot_layout(config)
        history = layout.slices["robot_history"]
        self.config = config
        self.newest = scan_dims + history.stop - 2  # the robot's newest x; y follows
        self.latent_size = scan_dims + layout.slices["lidar"].start

    def robot_position(self, z: torch.Tensor) -> torch.Tensor:
        """[..., 2] the robot's (x, y), m, in the person's frame (x along its heading)."""
        return self.config.position_scale * z[..., self.newest : self.newest + 2]

    @torch.no_grad()
    def __call__(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(reward [..., 1] float32, episode ended [..., 1] bool) for latents z [..., D]."""
        if z.shape[-1] != self.latent_size:
            raise ValueError(f"latents must have {self.latent_size} values, got {z.shape[-1]}")
        cfg = self.config
        xy = self.robot_position(z).double().numpy()
        distance = np.hypot(xy[..., 0], xy[..., 1])
        bearing = np.degrees(np.arctan2(xy[..., 1], xy[..., 0]))
        person_hit = distance < cfg.person_collision_distance
        reward = robot_reward_array(distance, bearing, person_hit, False, cfg.best_distance)
        ended = np.zeros_like(person_hit)
        if cfg.terminate_on_lost:
            ended |= distance > cfg.lost_distance
        if cfg.terminate_on_person_collision:
            ended |= person_hit
        reward = torch.as_tensor(reward, dtype=torch.float32).unsqueeze(-1)
        return reward, torch.as_tensor(ended).unsqueeze(-1)
