"""C: the controller ``a = tanh(W [z, h] + b)`` (optionally one hidden tanh layer), as a
flat parameter vector that CMA-ES searches, evaluated for a whole population at once.

z is V's latent (``vae.latent``), h M's LSTM output (``MDNRNN``, the state after reading the
previous step), a robot_0's action in [-1, 1]; with a ``box`` (``WorldModelConfig.goal_box``)
the tanh spans that part of it, ``a = mid + half * tanh(...)``, so all-zero parameters give
the box's centre.
"""

from __future__ import annotations

import torch


class ControllerShape:
    """The sizes of C: ``inputs = latent + hidden`` values in, ``actions`` out, ``width``
    hidden units (0: linear, the paper's); ``box``: ``(low, high)`` action bounds that the
    tanh spans (None: [-1, 1])."""

    def __init__(
        self,
        latent: int,
        hidden: int,
        actions: int = 2,
        width: int = 0,
        box: tuple[list[float], list[float]] | None = None,
    ) -> None:
        self.latent, self.hidden, self.actions, self.width = latent, hidden, actions, width
        self.inputs = latent + hidden
        self.box = None if box is None else ([*map(float, box[0])], [*map(float, box[1])])
        if self.box is not None:
            low, high = (torch.tensor(b, dtype=torch.float32) for b in self.box)
            inside = bool(((low >= -1) & (low < high) & (high <= 1)).all())
            if low.shape != (actions,) or high.shape != (actions,) or not inside:
                raise ValueError(f"box {box} must be {actions} ordered ranges within [-1, 1]")
            self._mid, self._half = (high + low) / 2, (high - low) / 2

    @property
    def size(self) -> int:
        """Number of parameters (the CMA-ES dimension)."""
        if self.width == 0:
            return self.inputs * self.actions + self.actions
        return self.inputs * self.width + self.width + self.width * self.actions + self.actions

    def to_dict(self) -> dict[str, int]:
        return {
            "latent": self.latent,
            "hidden": self.hidden,
            "actions": self.actions,
            "width": self.width,
            "box": None if self.box is None else [list(self.box[0]), list(self.box[1])],
        }

    def act(self, params: torch.Tensor, z: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """Actions [P, R, A] for a population: ``params`` [P, size], ``z`` [P, R, latent],
        ``h`` [P, R, hidden] (R rollouts per candidate)."""
        if params.shape[-1] != self.size:
            raise ValueError(f"controller expects {self.size} parameters, got {params.shape[-1]}")
        squashed = self._squashed(params, torch.cat([z, h], dim=-1))
        return squashed if self.box is None else self._mid + self._half * squashed

    def _squashed(self, params: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """The tanh output [P, R, A] in [-1, 1] for inputs ``x`` [P, R, inputs]."""
        p = params.shape[0]
        if self.width == 0:
            w = params[:, : self.inputs * self.actions].reshape(p, self.inputs, self.actions)
            b = params[:, self.inputs * self.actions :].reshape(p, 1, self.actions)
            return torch.tanh(torch.bmm(x, w) + b)
        i = 0
        w1 = params[:, i : i + self.inputs * self.width].reshape(p, self.inputs, self.width)
        i += self.inputs * self.width
        b1 = params[:, i : i + self.width].reshape(p, 1, self.width)
        i += self.width
        w2 = params[:, i : i + self.width * self.actions].reshape(p, self.width, self.actions)
        i += self.width * self.actions
        b2 = params[:, i:].reshape(p, 1, self.actions)
        return torch.tanh(torch.bmm(torch.tanh(torch.bmm(x, w1) + b1), w2) + b2)

    def act_one(self, params: torch.Tensor, z: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One candidate, one state: ``z`` [latent], ``h`` [hidden] -> action [A]."""
        return self.act(params[None], z[None, None], h[None, None])[0, 0]
