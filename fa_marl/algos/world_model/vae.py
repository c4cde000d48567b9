"""V: a variational auto-encoder of robot_0's lidar scan, and the latent the rest reads.

robot_0's observation (``fa_marl.envs.observation.robot_layout``) is the relative state
(robot and person histories in the person's frame, velocities, relative heading, previous
action; 47 values at the defaults) followed by the lidar scan (64 ranges in [0, 1]). V
compresses the scan to ``latent_size`` values; the relative state passes through. The
latent M models and C reads is ``z = [mu(scan), relative state]``: V's mean, as Ha and
Schmidhuber's controller reads it (M is trained on sampled z, see ``vae_latents``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from fa_marl.config import EnvConfig
from fa_marl.envs.observation import robot_layout


def lidar_slice(config: EnvConfig) -> slice:
    """Where the scan sits in robot_0's observation (the last field)."""
    layout = robot_layout(config)
    s = layout.slices["lidar"]
    if s.stop != layout.size:
        raise ValueError("the World Model expects the lidar to be robot_0's last field")
    return s


class VAE(nn.Module):
    """An MLP VAE over a scan of ``rays`` ranges in [0, 1].

    Encoder: rays -> hidden -> hidden -> (mu, log variance) of ``latent`` values. Decoder:
    latent -> hidden -> hidden -> rays, a sigmoid (ranges are in [0, 1]). Loss: the summed
    squared reconstruction error plus ``kl_weight`` times the KL divergence to N(0, I), per
    scan (Ha's loss, with an MLP in place of their convolutions: the scan is 1-D and small).
    """

    def __init__(self, rays: int, latent: int, hidden: int = 128) -> None:
        super().__init__()
        self.rays, self.latent, self.hidden = int(rays), int(latent), int(hidden)
        self.encoder = nn.Sequential(
            nn.Linear(rays, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.mu = nn.Linear(hidden, latent)
        self.log_var = nn.Linear(hidden, latent)
        self.decoder = nn.Sequential(
            nn.Linear(latent, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, rays),
            nn.Sigmoid(),
        )

    def encode(self, scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, log variance) of q(z | scan); ``scan`` is [..., rays]."""
        h = self.encoder(scan)
        return self.mu(h), self.log_var(h).clamp(-10.0, 5.0)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def forward(self, scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(reconstruction, mu, log variance) with a reparameterised sample of z."""
        mu, log_var = self.encode(scan)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * log_var)
        return self.decode(z), mu, log_var

    def loss(self, scan: torch.Tensor, kl_weight: float = 1.0) -> tuple[torch.Tensor, dict]:
        """Mean over the batch of (squared error summed over rays + kl_weight * KL)."""
        recon, mu, log_var = self(scan)
        rec = ((recon - scan) ** 2).sum(-1).mean()
        kl = (-0.5 * (1 + log_var - mu**2 - log_var.exp()).sum(-1)).mean()
        return rec + kl_weight * kl, {"reconstruction": rec.detach(), "kl": kl.detach()}


def latent(vae: VAE, observation: torch.Tensor, lidar: slice) -> torch.Tensor:
    """z = [V's mean of the scan, the relative state] for observations [..., O]."""
    mu, _ = vae.encode(observation[..., lidar])
    return torch.cat([mu, observation[..., : lidar.start]], dim=-1)


def vae_latents(vae: VAE, observation: torch.Tensor, lidar: slice, generator=None) -> torch.Tensor:
    """z with the scan part SAMPLED from q(z | scan) (M's training data, as Ha's: the
    sampling makes M robust to V's uncertainty)."""
    mu, log_var = vae.encode(observation[..., lidar])
    noise = torch.randn(mu.shape, generator=generator)
    return torch.cat([mu + noise * torch.exp(0.5 * log_var), observation[..., : lidar.start]], -1)


def train_vae(
    vae: VAE,
    train_scans: np.ndarray,
    val_scans: np.ndarray,
    *,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    kl_weight: float,
    seed: int,
    progress=None,
) -> list[dict[str, float]]:
    """Adam on the VAE loss; after every epoch the held-out loss; the best epoch's weights
    are kept (early stopping without patience: V is cheap). Returns one row per epoch:
    ``epoch, train_loss, val_loss, val_reconstruction`` (the squared error summed over rays,
    of V's mean: no sampling noise in the figure)."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(train_scans, dtype=torch.float32)
    xv = torch.as_tensor(val_scans, dtype=torch.float32)
    opt = torch.optim.Adam(vae.parameters(), lr=learning_rate)
    rows, best, best_state = [], float("inf"), None
    for epoch in range(epochs):
        vae.train()
        order = torch.randperm(len(x), generator=gen)
        losses = []
        for i in range(0, len(x), batch_size):
            loss, _ = vae.loss(x[order[i : i + batch_size]], kl_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        vae.eval()
        with torch.no_grad():
            val_loss = vae.loss(xv, kl_weight)[0].item()
            val_rec = reconstruction_error(vae, val_scans)
        rows.append(
            {
                "epoch": epoch,
                "train_loss": float(np.mean(losses)),
                "val_loss": val_loss,
                "val_reconstruction": val_rec,
            }
        )
        if val_loss < best:
            best = val_loss
            best_state = {k: v.clone() for k, v in vae.state_dict().items()}
        if progress is not None:
            progress(rows[-1])
    vae.load_state_dict(best_state)
    vae.eval()
    return rows


def reconstruction_error(vae: VAE, scans: np.ndarray) -> float:
    """Mean over scans of the squared error summed over rays, decoding V's mean."""
    with torch.no_grad():
        x = torch.as_tensor(scans, dtype=torch.float32)
        mu, _ = vae.encode(x)
        return float(((vae.decode(mu) - x) ** 2).sum(-1).mean())


def pca_reconstruction_error(train_scans: np.ndarray, val_scans: np.ndarray, k: int) -> float:
    """The same error for a k-component PCA fitted on the training scans: the linear
    baseline V must beat to be worth its cost."""
    mean = train_scans.mean(0)
    _, _, vt = np.linalg.svd(train_scans - mean, full_matrices=False)
    basis = vt[:k]
    centred = val_scans - mean
    recon = centred @ basis.T @ basis
    return float(((recon - centred) ** 2).sum(-1).mean())
