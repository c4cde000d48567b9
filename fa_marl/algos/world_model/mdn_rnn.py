"""M: the MDN-RNN. TorchRL's ``LSTMModule`` over (z_t, a_t), a mixture density head over
z_{t+1}, and reward and episode-end heads, as TensorDict modules.

Keys (one step; [B] or, in recurrent mode, [B, T]):

- in: ``latent`` z_t (D), ``action`` a_t (2), ``is_init`` (1, True at an episode's first
  step: the LSTM state starts at zero there), ``recurrent_state_h`` / ``recurrent_state_c``
  ([1, H], step mode only);
- out: ``hidden`` h_{t+1} (H, the LSTM output after reading z_t and a_t), the next LSTM state
  under ``("next", "recurrent_state_h" / "recurrent_state_c")``, and the mixture head read
  from h_{t+1}: ``mdn_logits``, ``mdn_mean``, ``mdn_log_std`` ([D, K] each: for every latent
  dimension its own mixture of K Gaussians over the CHANGE z_{t+1} - z_t, Ha and
  Schmidhuber's per-dimension mixture).

The reward and episode-end heads (``MDNRNN.outcome``, a TensorDict module of their own) read
the NEXT latent with h_{t+1}: ``reward_pred`` (r_t in [-1, 1], the env's reward of the step)
and ``done_logit`` (log-odds that the step ends the episode by termination: a collision or a
lost person; the time limit and the route's end are the dream's horizon). Training feeds
them the real z_{t+1}; the dream feeds its own draw. Why not from h alone, as Ha's: the
reward is a function of the robot's pose in the person's frame, which is IN z_{t+1}; read
from h alone the reward's held-out RMSE was 0.26 (std 0.42), from (z_{t+1}, h_{t+1}) 0.087
(measured on seed 0's rounds 0-1).

Modelling the change rather than z_{t+1} itself is our choice: most of the relative state
(the pose histories) shifts by one sample per step, which a change model gets for free, and
the copy-last-latent baseline of the report is then the model's zero.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import LSTMModule, set_recurrent_mode

#: bounds of the mixture's log std: a floor of -5 (std 0.0067 in latent units) keeps the
#: nearly deterministic dimensions (the shifting pose histories) from growing gradients that
#: made training jump (a floor of -7 did, measured)
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class _Concat(nn.Module):
    def forward(self, latent: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.cat([latent, action], dim=-1)


class _MixtureHead(nn.Module):
    """(h_{t+1}, [z_t, a_t]) -> (mixture logits, means, log stds), each [D, K].

    The step's input reaches the head directly as well as through the LSTM (a skip
    connection; Ha's head reads h only). Why: through the LSTM alone M never learned what
    the action does, not even the observation's previous-action field, which IS a_t (its
    one-step prediction equalled copying the last latent, on 16k real steps); with the skip
    such a change is linear in the head's input. ``width`` > 0 puts one hidden ReLU layer
    of that many units in front of the mixture's parameters (0: Ha's linear head)."""

    def __init__(self, hidden: int, latent: int, action: int, mixtures: int, width: int = 0):
        super().__init__()
        self.latent, self.mixtures = latent, mixtures
        inputs, outputs = hidden + latent + action, 3 * latent * mixtures
        if width:
            self.mdn = nn.Sequential(nn.Linear(inputs, width), nn.ReLU(), nn.Linear(width, outputs))
        else:
            self.mdn = nn.Linear(inputs, outputs)

    def forward(self, h: torch.Tensor, za: torch.Tensor):
        out = self.mdn(torch.cat([h, za], dim=-1)).unflatten(-1, (self.latent, self.mixtures, 3))
        logits, mean, log_std = out.unbind(-1)
        return logits, mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


class _OutcomeHead(nn.Module):
    """(z_{t+1}, h_{t+1}) -> (reward in [-1, 1], episode-end logit): an MLP."""

    def __init__(self, latent: int, hidden: int, width: int = 128) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(latent + hidden, width),
            nn.ReLU(),
            nn.Linear(width, width),
            nn.ReLU(),
            nn.Linear(width, 2),
        )

    def forward(self, next_latent: torch.Tensor, h: torch.Tensor):
        out = self.net(torch.cat([next_latent, h], dim=-1))
        return torch.tanh(out[..., :1]), out[..., 1:]


class MDNRNN(nn.Module):
    """M. ``module`` is the TensorDict pipeline concat -> LSTMModule -> mixture head;
    ``outcome_module`` the reward and episode-end heads on (``next_latent``, ``hidden``).

    ``head_width``: the mixture head's hidden layer (``_MixtureHead``; 0: linear). The
    mixture is over the change in units of ``delta_scale`` (a buffer, [D], ones until
    ``set_delta_scale``): (z_{t+1} - z_t) / delta_scale, so that a dimension whose changes
    are smaller than the log-std floor's std (the robot's position moves 0.0045 latent units
    a step, the floor's std is 0.0067) still has a mean the likelihood pays for.

    ``angle_mask`` (a buffer, [D] bools, all False until set) marks dimensions that are
    angles / pi wrapping at +-1 (robot_0's relative heading): their change is wrapped into
    [-1, 1) (``change``) and their next value too (``advance``), so that a turn through
    +-180 degrees is a small change, not a jump of 2 (which the mixture otherwise meets as
    a rare far mode that pulls its mean)."""

    def __init__(
        self, latent: int, action: int, hidden: int, mixtures: int, head_width: int = 0
    ) -> None:
        super().__init__()
        self.latent, self.action, self.hidden, self.mixtures = latent, action, hidden, mixtures
        self.head_width = int(head_width)
        self.register_buffer("delta_scale", torch.ones(latent))
        self.register_buffer("angle_mask", torch.zeros(latent, dtype=torch.bool))
        self.lstm = LSTMModule(
            input_size=latent + action, hidden_size=hidden, in_key="za", out_key="hidden"
        )
        self.mixture = _MixtureHead(hidden, latent, action, mixtures, self.head_width)
        self.module = TensorDictSequential(
            TensorDictModule(_Concat(), in_keys=["latent", "action"], out_keys=["za"]),
            self.lstm,
            TensorDictModule(
                self.mixture,
                in_keys=["hidden", "za"],
                out_keys=["mdn_logits", "mdn_mean", "mdn_log_std"],
            ),
        )
        self.outcome_head = _OutcomeHead(latent, hidden)
        self.outcome_module = TensorDictModule(
            self.outcome_head,
            in_keys=["next_latent", "hidden"],
            out_keys=["reward_pred", "done_logit"],
        )

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """As ``nn.Module``'s; an M saved before ``delta_scale`` or ``angle_mask`` existed
        models unscaled changes (ones) of no angles (all False)."""
        defaults = {
            "delta_scale": torch.ones(self.latent),
            "angle_mask": torch.zeros(self.latent, dtype=torch.bool),
        }
        state_dict = {**{k: v for k, v in defaults.items() if k not in state_dict}, **state_dict}
        return super().load_state_dict(state_dict, strict, assign)

    def change(self, latent: torch.Tensor, next_latent: torch.Tensor) -> torch.Tensor:
        """z_{t+1} - z_t, wrapped into [-1, 1) on the angle dimensions."""
        delta = next_latent - latent
        return torch.where(self.angle_mask, wrap_half_turns(delta), delta)

    def advance(self, latent: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        """z_t + a change, wrapped into [-1, 1) on the angle dimensions."""
        moved = latent + delta
        return torch.where(self.angle_mask, wrap_half_turns(moved), moved)

    def set_delta_scale(self, batch: dict[str, torch.Tensor], floor: float = 1e-4) -> None:
        """``delta_scale`` from a padded batch (``pad_episodes``): each dimension's std of
        z_{t+1} - z_t over the valid steps, at least ``floor`` (dimensions that never move,
        e.g. the person's newest position in its own frame)."""
        mask = batch["mask"].bool()
        delta = self.change(batch["latent"], batch["next_latent"])[mask]
        self.delta_scale.copy_(delta.std(0).clamp(min=floor))

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The zero LSTM state (h, c), each [batch, 1, H]."""
        zeros = torch.zeros(batch, 1, self.hidden)
        return zeros, zeros.clone()

    def step(self, latent, action, h, c) -> TensorDict:
        """One step for a batch [B]: the pipeline in step mode from state (h, c)."""
        batch = latent.shape[0]
        td = TensorDict(
            {
                "latent": latent,
                "action": action,
                "is_init": torch.zeros(batch, 1, dtype=torch.bool),
                "recurrent_state_h": h,
                "recurrent_state_c": c,
            },
            batch_size=[batch],
        )
        return self.module(td)

    def expected_delta(self, out) -> torch.Tensor:
        """The mixture's expected change z_{t+1} - z_t (latent units)."""
        return self.delta_scale * mixture_mean(out["mdn_logits"], out["mdn_mean"])

    def sample_delta(self, out, temperature: float, generator=None) -> torch.Tensor:
        """A draw of z_{t+1} - z_t at ``temperature`` (latent units)."""
        return self.delta_scale * sample_mixture(
            out["mdn_logits"], out["mdn_mean"], out["mdn_log_std"], temperature, generator
        )

    def delta_log_prob(self, out, delta: torch.Tensor) -> torch.Tensor:
        """log p(z_{t+1} - z_t), summed over dims (a density over latent units: the
        scale's log-Jacobian included)."""
        scaled = delta / self.delta_scale
        log_p = mixture_log_prob(out["mdn_logits"], out["mdn_mean"], out["mdn_log_std"], scaled)
        return log_p - torch.log(self.delta_scale).sum()

    def outcome(self, next_latent: torch.Tensor, hidden: torch.Tensor):
        """(reward [..., 1], episode-end logit [..., 1]) of a step that led to
        ``next_latent`` with LSTM output ``hidden`` ([..., H])."""
        return self.outcome_head(next_latent, hidden)

    def sequences(self, latent, action) -> TensorDict:
        """Whole sequences [B, T] from the zero state (recurrent mode)."""
        b, t = latent.shape[:2]
        is_init = torch.zeros(b, t, 1, dtype=torch.bool)
        is_init[:, 0] = True
        td = TensorDict({"latent": latent, "action": action, "is_init": is_init}, [b, t])
        with set_recurrent_mode(True):
            return self.module(td)


def wrap_half_turns(x: torch.Tensor) -> torch.Tensor:
    """An angle in units of pi, wrapped into [-1, 1)."""
    return torch.remainder(x + 1.0, 2.0) - 1.0


def mixture_log_prob(logits, mean, log_std, x) -> torch.Tensor:
    """log p(x) under per-dimension mixtures ([..., D, K] parameters, x [..., D]), summed
    over the D dimensions."""
    log_w = torch.log_softmax(logits, dim=-1)
    z = (x.unsqueeze(-1) - mean) / log_std.exp()
    log_n = -0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)
    return torch.logsumexp(log_w + log_n, dim=-1).sum(-1)


def mixture_mean(logits, mean) -> torch.Tensor:
    """The mixture's expectation per dimension."""
    return (torch.softmax(logits, dim=-1) * mean).sum(-1)


def sample_mixture(logits, mean, log_std, temperature: float, generator=None) -> torch.Tensor:
    """One draw per dimension: a component from softmax(logits / temperature), then its
    Gaussian with std * sqrt(temperature) (Ha and Schmidhuber's temperature).

    The component is drawn with the Gumbel-max trick (argmax of logits / temperature plus
    Gumbel noise: exactly a categorical draw), several times faster on the CPU than
    ``softmax`` + ``multinomial`` over many size-K rows."""
    uniform = torch.rand(logits.shape, generator=generator).clamp_(1e-12, 1.0)
    k = torch.argmax(logits / temperature - torch.log(-torch.log(uniform)), dim=-1, keepdim=True)
    mu = mean.gather(-1, k).squeeze(-1)
    std = log_std.gather(-1, k).squeeze(-1).exp() * math.sqrt(temperature)
    return mu + std * torch.randn(mu.shape, generator=generator)


def sequence_loss(m: MDNRNN, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
    """M's loss on padded sequences: the mixture NLL of z_{t+1} - z_t (per step, summed
    over dims), plus the squared reward error, plus the episode-end cross-entropy, each
    averaged over the valid steps (``mask``)."""
    out = m.sequences(batch["latent"], batch["action"])
    reward, done_logit = m.outcome(batch["next_latent"], out["hidden"])
    mask = batch["mask"]
    n = mask.sum().clamp(min=1)
    delta = m.change(batch["latent"], batch["next_latent"])
    nll = -m.delta_log_prob(out, delta)
    nll = (nll * mask).sum() / n
    rew = (((reward.squeeze(-1) - batch["reward"]) ** 2) * mask).sum() / n
    done = nn.functional.binary_cross_entropy_with_logits(
        done_logit.squeeze(-1), batch["terminal"], reduction="none"
    )
    done = (done * mask).sum() / n
    total = nll / m.latent + rew + done
    return total, {"nll": nll.detach(), "reward_mse": rew.detach(), "done_bce": done.detach()}


def open_loop_loss(m: MDNRNN, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """M fed its own predictions: from each window's first latent and the zero LSTM state
    (as a dream starts), the mixture mean fed back for the window's steps under the real
    actions; the squared error to the real latents, averaged over dims and valid steps.
    This pays for the drift that the one-step NLL never sees."""
    latent, action, mask = batch["latent"], batch["action"], batch["mask"]
    b, steps = mask.shape
    h, c = m.initial_state(b)
    z = latent[:, 0]
    total = latent.new_zeros(())
    for t in range(steps):
        out = m.step(z, action[:, t], h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        z = m.advance(z, m.expected_delta(out))
        error = (m.change(batch["next_latent"][:, t], z) ** 2).mean(-1)
        total = total + (error * mask[:, t]).sum()
    return total / mask.sum().clamp(min=1)


def pad_episodes(latents: list[np.ndarray], actions, rewards, terminals) -> dict[str, torch.Tensor]:
    """Episodes of different lengths as one padded batch: ``latent`` [B, T, D] (z_0..z_{T-1}),
    ``next_latent`` (z_1..z_T), ``action``, ``reward``, ``terminal`` (1 on a terminating
    step) and ``mask`` (1 on real steps)."""
    steps = max(len(a) for a in actions)
    b, d, a_dim = len(actions), latents[0].shape[-1], actions[0].shape[-1]
    out = {
        "latent": torch.zeros(b, steps, d),
        "next_latent": torch.zeros(b, steps, d),
        "action": torch.zeros(b, steps, a_dim),
        "reward": torch.zeros(b, steps),
        "terminal": torch.zeros(b, steps),
        "mask": torch.zeros(b, steps),
    }
    for i, (z, a, r, term) in enumerate(zip(latents, actions, rewards, terminals)):
        t = len(a)
        out["latent"][i, :t] = torch.as_tensor(z[:-1])
        out["next_latent"][i, :t] = torch.as_tensor(z[1:])
        out["action"][i, :t] = torch.as_tensor(a)
        out["reward"][i, :t] = torch.as_tensor(r)
        out["terminal"][i, t - 1] = float(term)
        out["mask"][i, :t] = 1.0
    return out


def chunk_sequences(batch: dict[str, torch.Tensor], length: int) -> dict[str, torch.Tensor]:
    """Cut padded episodes [B, T] into windows [B', length] (the last one padded, empty ones
    dropped); M reads each window from the zero LSTM state."""
    out = {}
    for key, value in batch.items():
        b, t = value.shape[:2]
        n = -(-t // length)
        if n * length > t:
            pad = torch.zeros(b, n * length - t, *value.shape[2:], dtype=value.dtype)
            value = torch.cat([value, pad], dim=1)
        out[key] = value.reshape(b * n, length, *value.shape[2:])
    keep = out["mask"].sum(1) > 0
    return {key: value[keep] for key, value in out.items()}


def train_mdn_rnn(
    m: MDNRNN,
    train: dict[str, torch.Tensor],
    val: dict[str, torch.Tensor],
    *,
    epochs: int,
    patience: int,
    batch_size: int,
    learning_rate: float,
    seed: int,
    chunk_steps: int | None = None,
    open_loop_weight: float = 0.0,
    open_loop_steps: int = 20,
    progress=None,
) -> list[dict[str, float]]:
    """Adam on ``sequence_loss``, over windows of ``chunk_steps`` steps (None: whole
    episodes), ``batch_size`` of them per update; validation on the whole held-out episodes
    after every epoch; stop after ``patience`` epochs without a better validation loss; keep
    the best epoch's weights. Returns one row per epoch (losses and their parts).

    ``open_loop_weight`` > 0 adds ``open_loop_loss`` over windows of ``open_loop_steps``
    steps, times the weight, to the training loss and to the validation loss that picks the
    epoch: the training episodes' windows are shuffled and split evenly over the epoch's
    updates (each window once per epoch), the validation ones scored all at once."""
    open_train = open_val = None
    if open_loop_weight > 0:
        open_train = chunk_sequences(train, open_loop_steps)
        open_val = chunk_sequences(val, open_loop_steps)
    if chunk_steps is not None:
        train = chunk_sequences(train, chunk_steps)
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(m.parameters(), lr=learning_rate)
    episodes = train["latent"].shape[0]
    rows, best, best_state, since = [], float("inf"), None, 0
    for epoch in range(epochs):
        m.train()
        order = torch.randperm(episodes, generator=gen)
        if open_train is not None:  # every open-loop window once per epoch, spread evenly
            updates = -(-episodes // batch_size)
            windows = torch.randperm(len(open_train["mask"]), generator=gen)
            open_batches = torch.tensor_split(windows, updates)
        parts = []
        for i in range(0, episodes, batch_size):
            idx = order[i : i + batch_size]
            loss, info = sequence_loss(m, {k: v[idx] for k, v in train.items()})
            chosen = open_batches[i // batch_size] if open_train is not None else ()
            if len(chosen):  # fewer windows than updates leaves some updates without
                drift = open_loop_loss(m, {k: v[chosen] for k, v in open_train.items()})
                loss = loss + open_loop_weight * drift
                info["open_loop_mse"] = drift.detach()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(m.parameters(), 1.0)
            opt.step()
            parts.append({"loss": loss.item(), **{k: v.item() for k, v in info.items()}})
        m.eval()
        with torch.no_grad():
            val_loss, val_info = sequence_loss(m, val)
            if open_val is not None:
                drift = open_loop_loss(m, open_val)
                val_loss = val_loss + open_loop_weight * drift
                val_info["open_loop_mse"] = drift
        row = {"epoch": epoch}
        keys = dict.fromkeys(k for p in parts for k in p)  # open_loop_mse: where computed
        row.update({f"train_{k}": float(np.mean([p[k] for p in parts if k in p])) for k in keys})
        row.update(
            {"val_loss": val_loss.item(), **{f"val_{k}": v.item() for k, v in val_info.items()}}
        )
        rows.append(row)
        if progress is not None:
            progress(row)
        if not math.isfinite(row["train_loss"]):
            break
        if row["val_loss"] < best:
            best, since = row["val_loss"], 0
            best_state = {k: v.clone() for k, v in m.state_dict().items()}
        else:
            since += 1
            if since >= patience:
                break
    if best_state is not None:
        m.load_state_dict(best_state)
    m.eval()
    return rows


def train_outcome_head(
    m: MDNRNN,
    train: dict[str, torch.Tensor],
    val: dict[str, torch.Tensor],
    *,
    epochs: int = 60,
    patience: int = 10,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> list[dict[str, float]]:
    """Second stage: the reward and episode-end heads alone, on the trained LSTM's outputs
    (frozen) and the real next latents, step by step in shuffled batches.

    Why: trained jointly, early stopping follows the mixture's NLL and ends while the heads
    still learn; alone they get many more updates for little cost (measured on seed 0's
    round 0: held-out reward RMSE 0.255 after the joint training)."""

    def steps(batch):
        with torch.no_grad():
            hidden = m.sequences(batch["latent"], batch["action"])["hidden"]
        keep = batch["mask"].bool()
        return (
            batch["next_latent"][keep],
            hidden[keep],
            batch["reward"][keep],
            batch["terminal"][keep],
        )

    z, h, r, e = steps(train)
    zv, hv, rv, ev = steps(val)

    def loss_of(zb, hb, rb, eb):
        reward, done_logit = m.outcome(zb, hb)
        mse = ((reward.squeeze(-1) - rb) ** 2).mean()
        bce = nn.functional.binary_cross_entropy_with_logits(done_logit.squeeze(-1), eb)
        return mse + bce, mse

    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(m.outcome_head.parameters(), lr=learning_rate)
    rows, best, best_state, since = [], float("inf"), None, 0
    for epoch in range(epochs):
        order = torch.randperm(len(z), generator=gen)
        for i in range(0, len(z), batch_size):
            idx = order[i : i + batch_size]
            loss, _ = loss_of(z[idx], h[idx], r[idx], e[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            val_loss, val_mse = loss_of(zv, hv, rv, ev)
        rows.append(
            {"epoch": epoch, "val_loss": val_loss.item(), "val_reward_rmse": val_mse.sqrt().item()}
        )
        if rows[-1]["val_loss"] < best:
            best, since = rows[-1]["val_loss"], 0
            best_state = {k: v.clone() for k, v in m.outcome_head.state_dict().items()}
        else:
            since += 1
            if since >= patience:
                break
    m.outcome_head.load_state_dict(best_state)
    return rows


@torch.no_grad()
def open_loop_report(
    m: MDNRNN, val: dict[str, torch.Tensor], horizons=(1, 5, 10, 20), every: int = 10
) -> dict[str, float]:
    """M's accuracy on held-out episodes.

    - ``nll_per_step``: the one-step mixture NLL of z_{t+1} - z_t (teacher forced);
    - ``k{K}_mse`` / ``k{K}_copy_mse``: from every ``every``-th step t of every episode (the
      LSTM warmed up on the real z_0..z_{t-1}), M predicts K steps ahead open loop (its
      mixture mean fed back, the real actions applied) and the squared error to the real
      z_{t+K}, averaged over dims, beside copying z_t (the copy-last-latent baseline);
    - ``reward_rmse`` (teacher forced) and ``reward_rmse_mean``: predicting the mean reward.
    """
    latent, action, mask = val["latent"], val["action"], val["mask"]
    b, steps, _ = latent.shape
    h, c = m.initial_state(b)
    states, rewards, nlls = [], [], []
    for t in range(steps):
        states.append((h, c))
        out = m.step(latent[:, t], action[:, t], h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        delta = m.change(latent[:, t], val["next_latent"][:, t])
        nlls.append(-m.delta_log_prob(out, delta))
        rewards.append(m.outcome(val["next_latent"][:, t], out["hidden"])[0].squeeze(-1))
    nll = torch.stack(nlls, 1)
    report = {"nll_per_step": float((nll * mask).sum() / mask.sum())}
    reward = torch.stack(rewards, 1)
    n = mask.sum()
    report["reward_rmse"] = float(torch.sqrt((((reward - val["reward"]) ** 2) * mask).sum() / n))
    mean_r = (val["reward"] * mask).sum() / n
    report["reward_rmse_mean"] = float(
        torch.sqrt((((mean_r - val["reward"]) ** 2) * mask).sum() / n)
    )
    lengths = mask.sum(1).long()
    for k in horizons:
        starts = [(i, t) for i in range(b) for t in range(0, int(lengths[i]) - k + 1, every)]
        if not starts:
            continue
        ii = torch.tensor([s[0] for s in starts])
        tt = torch.tensor([s[1] for s in starts])
        h = torch.stack([states[t][0][i] for i, t in starts])
        c = torch.stack([states[t][1][i] for i, t in starts])
        z = latent[ii, tt]
        for j in range(k):
            out = m.step(z, action[ii, tt + j], h, c)
            h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
            z = m.advance(z, m.expected_delta(out))
        target = val["next_latent"][ii, tt + k - 1]
        report[f"k{k}_mse"] = float((m.change(target, z) ** 2).mean())
        report[f"k{k}_copy_mse"] = float((m.change(target, latent[ii, tt]) ** 2).mean())
    return report
