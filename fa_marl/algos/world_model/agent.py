"""V, M and C together: the agent that acts in the real env, and the file that holds it.

``WorldModelAgent.act(observation)`` is Ha and Schmidhuber's loop: z_t = V(o_t);
a_t = C(z_t, h_t); h_{t+1} = M(z_t, a_t, h_t). ``reset()`` zeroes h at an episode's start.

The payload (``to_payload`` / ``from_payload``) holds each part's sizes and weights; loading
checks that the parts belong together (V's latent plus the relative state is M's latent, M's
LSTM size is C's h, V's rays are the env's) and refuses a mismatch with
``WorldModelMismatchError`` naming both sides.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.mdn_rnn import MDNRNN
from fa_marl.algos.world_model.vae import VAE, latent, lidar_slice
from fa_marl.common.manifest import CheckpointError, read_torch_checkpoint
from fa_marl.config import EnvConfig

PAYLOAD_FORMAT = "fa_marl.world_model/1"


class WorldModelMismatchError(CheckpointError):
    """V, M and C of a checkpoint that do not belong together, or do not fit the env."""


class WorldModelAgent:
    """V + M + C acting step by step. ``params`` is C's flat parameter vector."""

    def __init__(self, config: EnvConfig, vae: VAE, m: MDNRNN, shape: ControllerShape, params):
        self.config = config
        self.lidar = lidar_slice(config)
        check_parts(config, vae, m, shape, len(params))
        self.vae, self.m, self.shape = vae.eval(), m.eval(), shape
        self.params = torch.as_tensor(np.asarray(params), dtype=torch.float32)
        self.reset()

    def reset(self) -> None:
        self.h, self.c = self.m.initial_state(1)

    @torch.no_grad()
    def act(self, observation: np.ndarray, perturb: np.ndarray | None = None) -> np.ndarray:
        """C's action for ``observation``; ``perturb`` (exploration noise while collecting)
        is added and the sum clipped to [-1, 1]. M reads the action that is returned, so h
        follows what the env is sent."""
        obs = torch.as_tensor(np.asarray(observation, dtype=np.float32))[None]
        z = latent(self.vae, obs, self.lidar)
        action = self.shape.act(self.params[None], z[None], self.h[:, 0][None])[0]
        if perturb is not None:
            action = (action + torch.as_tensor(perturb, dtype=torch.float32)).clamp(-1.0, 1.0)
        out = self.m.step(z, action, self.h, self.c)
        self.h, self.c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        return action[0].numpy().astype(np.float64)

    def hidden(self) -> torch.Tensor:
        """h_t, the LSTM output C reads next step ([H])."""
        return self.h[0, 0].clone()

    def to_payload(self, mode: str) -> dict[str, Any]:
        return to_payload(mode, self.vae, self.m, self.shape, self.params)


def to_payload(mode: str, vae: VAE, m: MDNRNN, shape: ControllerShape, params) -> dict[str, Any]:
    """Tensors and plain values only (``torch.load(weights_only=True)`` reads it)."""

    def weights(module):
        return {k: v.detach().clone() for k, v in module.state_dict().items()}

    return {
        "format": PAYLOAD_FORMAT,
        "mode": mode,
        "vae": {
            "rays": vae.rays,
            "latent": vae.latent,
            "hidden": vae.hidden,
            "state": weights(vae),
        },
        "mdn": {
            "latent": m.latent,
            "action": m.action,
            "hidden": m.hidden,
            "mixtures": m.mixtures,
            "head_width": m.head_width,
            "state": weights(m),
        },
        "controller": {
            **shape.to_dict(),
            "params": torch.as_tensor(np.asarray(params), dtype=torch.float32).clone(),
        },
    }


def load_run_parts(run_dir: str | Path) -> tuple[VAE, MDNRNN, ControllerShape, torch.Tensor]:
    """(V, M, C's shape, C's parameters) of a training run's ``checkpoints/best.pt``."""
    path = Path(run_dir) / "checkpoints" / "best.pt"
    if not path.is_file():
        raise CheckpointError(f"{run_dir} holds no checkpoints/best.pt: not a World Model run")
    return parts_from_payload(read_torch_checkpoint(path, "World Model checkpoint"))


def parts_from_payload(payload: Any) -> tuple[VAE, MDNRNN, ControllerShape, torch.Tensor]:
    """(V, M, C's shape, C's parameters) from a payload; a foreign file or weights that do
    not fit their sizes raise ``CheckpointError``."""
    if not isinstance(payload, dict) or payload.get("format") != PAYLOAD_FORMAT:
        raise CheckpointError(f"not a World Model checkpoint ({PAYLOAD_FORMAT})")
    try:
        v, m_rec, c = payload["vae"], payload["mdn"], payload["controller"]
        vae = VAE(v["rays"], v["latent"], v["hidden"])
        vae.load_state_dict(v["state"])
        m = MDNRNN(
            m_rec["latent"],
            m_rec["action"],
            m_rec["hidden"],
            m_rec["mixtures"],
            m_rec.get("head_width", 0),  # absent in files written before M had the option
        )
        m.load_state_dict(m_rec["state"])
        box = c.get("box")  # absent in files written before C had a box
        shape = ControllerShape(c["latent"], c["hidden"], c["actions"], c["width"], box)
        params = torch.as_tensor(c["params"], dtype=torch.float32)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise CheckpointError(
            f"World Model checkpoint is incomplete or its weights do not fit: {err}"
        ) from None
    return vae, m, shape, params


def check_parts(config: EnvConfig, vae: VAE, m: MDNRNN, shape: ControllerShape, n_params: int):
    """Refuse parts that do not belong together or do not fit ``config``'s observation."""
    lidar = lidar_slice(config)
    rays, relative = lidar.stop - lidar.start, lidar.start
    problems = []
    if vae.rays != rays:
        problems.append(f"V reads {vae.rays} lidar rays, the env has {rays}")
    if vae.latent + relative != m.latent:
        problems.append(
            f"V's latent ({vae.latent}) plus the relative state ({relative}) is "
            f"{vae.latent + relative} values, M models {m.latent}"
        )
    if shape.latent != m.latent:
        problems.append(f"C reads a {shape.latent}-value z, M models {m.latent}")
    if shape.hidden != m.hidden:
        problems.append(f"C reads a {shape.hidden}-unit h, M's LSTM has {m.hidden}")
    if shape.actions != m.action:
        problems.append(f"C outputs {shape.actions} actions, M reads {m.action}")
    if n_params != shape.size:
        problems.append(f"C has {n_params} parameters, its shape needs {shape.size}")
    if problems:
        raise WorldModelMismatchError(
            "World Model parts do not belong together: " + "; ".join(problems)
        )
