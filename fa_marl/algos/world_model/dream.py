"""M as an environment: the "dream", a TorchRL ``ModelBasedEnvBase`` batched over many
rollouts, and ``predict`` for planners.

``DreamEnv`` (batch [N]) keeps, per rollout, the latent z_t (``latent``), M's LSTM output
h_t (``hidden``, what C reads) and the LSTM state. A reset draws z_0 from a bank of real
episode starts (V's latents of real first observations) and zeroes the LSTM state, as a
real episode begins. A step runs M on (z_t, a_t): z_{t+1} = z_t + a draw from its mixture at
``temperature``, the predicted reward, and ``done`` when the predicted episode-end
probability exceeds ``done_threshold``. With a ``reward_model`` (``LatentReward``) the reward
is instead the env's reward function of the predicted z_{t+1}, and a rollout also ends where
the env would end it (the person lost, a robot-person collision). With ``kinematics``
(``LatentKinematics``) z_{t+1}'s pose histories, relative heading and previous action are
rebuilt from z_t, the action and the drawn velocities instead of drawn. ``rollout`` is TorchRL's
(a done rollout is reset in place when ``break_when_any_done=False``;
``population_returns`` counts each rollout up to its first end only).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.model_based import ModelBasedEnvBase

from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.kinematics import LatentKinematics
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.mdn_rnn import MDNRNN


class DreamEnv(ModelBasedEnvBase):
    """N rollouts of M at once.

    Args:
        m: the trained MDN-RNN.
        starts: [S, D] real start latents to draw z_0 from; or, with ``paired=True``, [N, D]:
            rollout i always starts from row i (CMA-ES gives every candidate the same ones).
        batch_size: N, the rollouts stepped per call.
        temperature: the dream's temperature (``mdn_rnn.sample_mixture``).
        done_threshold: episode-end probability above which a rollout ends.
        seed: seeds the draws of starts and of the mixture.
        reward_model: the env's reward and ends on z_{t+1} in place of M's reward head
            (None: M's heads, Ha and Schmidhuber's dream).
        kinematics: rebuilds z_{t+1}'s geometric values (None: all of z_{t+1} is M's draw).
    """

    def __init__(
        self,
        m: MDNRNN,
        starts: torch.Tensor,
        batch_size: int,
        temperature: float = 1.0,
        done_threshold: float = 0.5,
        seed: int = 0,
        paired: bool = False,
        reward_model: LatentReward | None = None,
        kinematics: LatentKinematics | None = None,
    ) -> None:
        super().__init__(
            m.module,  # the base class keeps it as ``world_model``; ``_step`` runs M itself
            batch_size=torch.Size([batch_size]),
            allow_done_after_reset=True,
        )
        self.m = m.eval()
        self.starts = torch.as_tensor(starts, dtype=torch.float32)
        if self.starts.ndim != 2 or self.starts.shape[1] != m.latent:
            raise ValueError(f"starts must be [S, {m.latent}], got {tuple(self.starts.shape)}")
        if paired and len(self.starts) != batch_size:
            raise ValueError(
                f"paired starts must be [{batch_size}, D], got {len(self.starts)} rows"
            )
        self.paired = paired
        if reward_model is not None and reward_model.latent_size != m.latent:
            raise ValueError(
                f"reward_model reads {reward_model.latent_size}-value latents, M models {m.latent}"
            )
        self.reward_model = reward_model
        if kinematics is not None and kinematics.latent_size != m.latent:
            raise ValueError(
                f"kinematics reads {kinematics.latent_size}-value latents, M models {m.latent}"
            )
        self.kinematics = kinematics
        self.temperature = float(temperature)
        self.done_threshold = float(done_threshold)
        self.generator = torch.Generator().manual_seed(seed)
        n, d, h = batch_size, m.latent, m.hidden
        self.observation_spec = Composite(
            latent=Unbounded((n, d)),
            hidden=Unbounded((n, h)),
            recurrent_state_h=Unbounded((n, 1, h)),
            recurrent_state_c=Unbounded((n, 1, h)),
            shape=(n,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, m.action))
        self.reward_spec = Unbounded((n, 1))

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.generator.manual_seed(seed)

    def _draw_starts(self, k: int) -> torch.Tensor:
        if self.paired:
            return self.starts.clone()
        idx = torch.randint(len(self.starts), (k,), generator=self.generator)
        return self.starts[idx]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        h, c = self.m.initial_state(n)
        fresh = TensorDict(
            {
                "latent": self._draw_starts(n),
                "hidden": h[:, 0],
                "recurrent_state_h": h,
                "recurrent_state_c": c,
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
            batch_size=[n],
        )
        # a partial reset (``_reset`` set for some rollouts) returns fresh values for all;
        # EnvBase keeps the others' state (``_update_during_reset``)
        return fresh

    @torch.no_grad()
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        z = tensordict["latent"]
        out = self.m.step(
            z,
            tensordict["action"],
            tensordict["recurrent_state_h"],
            tensordict["recurrent_state_c"],
        )
        delta = self.m.sample_delta(out, self.temperature, self.generator)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        next_latent = self.m.advance(z, delta)
        if self.kinematics is not None:
            next_latent = self.kinematics(z, next_latent, tensordict["action"])
        out.set("next_latent", next_latent)
        self.m.outcome_module(out)  # reward and episode end read (z_{t+1}, h_{t+1})
        done = torch.sigmoid(out["done_logit"]) > self.done_threshold
        reward = out["reward_pred"]
        if self.reward_model is not None:
            reward, ended = self.reward_model(out["next_latent"])
            done = done | ended
        return TensorDict(
            {
                "latent": out["next_latent"],
                "hidden": h[:, 0],
                "recurrent_state_h": h,
                "recurrent_state_c": c,
                "reward": reward,
                "done": done,
                "terminated": done.clone(),
            },
            batch_size=self.batch_size,
        )


class PopulationController(nn.Module):
    """C for a CMA-ES population in the dream: rollout i belongs to candidate i // R."""

    def __init__(self, shape: ControllerShape, params: torch.Tensor, rollouts: int) -> None:
        super().__init__()
        self.shape, self.params, self.rollouts = shape, params, rollouts

    def forward(self, latent: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        p = self.params.shape[0]
        z = latent.reshape(p, self.rollouts, -1)
        h = hidden.reshape(p, self.rollouts, -1)
        return self.shape.act(self.params, z, h).reshape(p * self.rollouts, -1)


@torch.no_grad()
def population_returns(
    env: DreamEnv, shape: ControllerShape, params: torch.Tensor, rollouts: int, steps: int
) -> torch.Tensor:
    """[P, R] dream returns of P candidates, R rollouts each (``env`` has N = P * R), every
    rollout counted from its start to its first predicted end or ``steps``."""
    policy = TensorDictModule(
        PopulationController(shape, params, rollouts),
        in_keys=["latent", "hidden"],
        out_keys=["action"],
    )
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    reward = td["next", "reward"].squeeze(-1)  # [N, T]
    done = td["next", "done"].squeeze(-1).float()
    alive = torch.cumprod(1.0 - done, dim=1)
    counted = torch.cat([torch.ones_like(alive[:, :1]), alive[:, :-1]], dim=1)  # ends count
    return (reward * counted).sum(1).reshape(params.shape[0], rollouts)


@torch.no_grad()
def predict(
    m: MDNRNN,
    start: torch.Tensor,
    actions: torch.Tensor,
    state: tuple[torch.Tensor, torch.Tensor] | None = None,
    temperature: float | None = None,
    generator: torch.Generator | None = None,
    kinematics: LatentKinematics | None = None,
) -> dict[str, torch.Tensor]:
    """M as a predictive model for planners: from latents ``start`` [B, D] (and LSTM
    ``state``, zero by default) under ``actions`` [B, T, A], the future latents [B, T, D]
    (the mixture means; draws at ``temperature`` if given), rewards [B, T] and episode-end
    probabilities [B, T]. ``kinematics``: as ``DreamEnv``'s."""
    b, t = actions.shape[:2]
    h, c = state if state is not None else m.initial_state(b)
    z = start
    latents, rewards, dones = [], [], []
    for k in range(t):
        out = m.step(z, actions[:, k], h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        if temperature is None:
            delta = m.expected_delta(out)
        else:
            delta = m.sample_delta(out, temperature, generator)
        next_z = m.advance(z, delta)
        z = next_z if kinematics is None else kinematics(z, next_z, actions[:, k])
        reward, done_logit = m.outcome(z, out["hidden"])
        latents.append(z)
        rewards.append(reward.squeeze(-1))
        dones.append(torch.sigmoid(done_logit).squeeze(-1))
    return {
        "latents": torch.stack(latents, 1),
        "rewards": torch.stack(rewards, 1),
        "done_prob": torch.stack(dones, 1),
    }
