"""Where the TorchRL TD3 update spends its time, part by part, beside plain PyTorch.

    python experiments/td3/update_parts.py [--updates 300] [--compile]

Times each part of one update (sampling, the critic loss's forward passes, its backward, the
optimiser steps, the actor loss, the target update) for the training loop's update
(``LeanTD3Loss`` on ``TensorDictReplayBuffer``) and for the bench's ``ReferenceTD3``
(plain PyTorch), 256x256, batch 256, one thread; the actor parts every second update, as in
training. ``--compile`` also times the update with ``torch.compile`` of TorchRL's
``value_loss`` and ``actor_loss`` on TorchRL's real vmap over the twin critics (the
pseudo-vmap of ``deactivate_vmap=True`` recompiles on every call), eager and compiled in
turn over 3 rounds. Ms per update, averaged over ``--updates`` after 100 warm-up updates.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import torch
from torch import nn

from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.bench import ReferenceTD3, synthetic_transitions
from fa_marl.algos.td3.config import TD3Config
from fa_marl.envs.observation import robot_layout


def timed_parts(update, updates: int) -> dict[str, float]:
    """Ms per update of each part ``update(i, tick)`` marks with ``tick(part)`` (the time since
    the previous mark), averaged over ``updates`` after 100 warm-up updates."""
    times: dict[str, float] = defaultdict(float)
    for i in range(100 + updates):
        if i == 100:
            times.clear()
        t = time.perf_counter()

        def tick(part: str) -> None:
            nonlocal t
            now = time.perf_counter()
            times[part] += now - t
            t = now

        update(i, tick)
    return {k: v / updates * 1e3 for k, v in times.items()}


def torchrl_pieces(cfg: TD3Config):
    """The training loop's loss, target updater, optimisers (actor, critic) and a replay
    buffer of synthetic transitions."""
    env_config = cfg.env_config()
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, updater = F.make_loss(cfg, actor, qvalue, env_config)
    opt_actor, opt_critic = F.make_optimizers(cfg, loss)
    buffer = F.make_replay_buffer(cfg.replace(buffer_size=20_000))
    buffer.extend(synthetic_transitions(robot_layout(env_config).size))
    return loss, updater, opt_actor, opt_critic, buffer


def torchrl_parts(cfg: TD3Config, updates: int) -> dict[str, float]:
    loss, updater, opt_actor, opt_critic, buffer = torchrl_pieces(cfg)

    def update(i, tick) -> None:
        batch = buffer.sample()
        tick("sample")
        q_loss, _ = loss.value_loss(batch)
        tick("critic loss forward")
        q_loss.backward()
        tick("critic backward")
        opt_critic.step()
        opt_critic.zero_grad(set_to_none=True)
        tick("critic step")
        if i % 2:
            actor_loss, _ = loss.actor_loss(batch)
            tick("actor loss forward")
            actor_loss.backward()
            tick("actor backward")
            opt_actor.step()
            opt_actor.zero_grad(set_to_none=True)
            tick("actor step")
            updater.step()
            tick("target update")

    return timed_parts(update, updates)


def reference_parts(cfg: TD3Config, updates: int) -> dict[str, float]:
    data = synthetic_transitions(robot_layout(cfg.env_config()).size)
    obs, action = data["observation"], data["action"]
    reward, next_obs = data["next", "reward"], data["next", "observation"]
    terminated = data["next", "terminated"].float()
    ref = ReferenceTD3(cfg, obs.shape[-1])

    def update(i, tick) -> None:
        idx = torch.randint(len(obs), (cfg.batch_size,))
        o, a, r, no, te = obs[idx], action[idx], reward[idx], next_obs[idx], terminated[idx]
        tick("sample")
        with torch.no_grad():
            noise = (torch.randn_like(a) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            next_a = (torch.tanh(ref.actor_target(no)) + noise).clamp(-1.0, 1.0)
            next_in = torch.cat([no, next_a], -1)
            target = r + cfg.gamma * (1.0 - te) * torch.min(
                ref.qf1_target(next_in), ref.qf2_target(next_in)
            )
        q_in = torch.cat([o, a], -1)
        q_loss = nn.functional.mse_loss(ref.qf1(q_in), target) + nn.functional.mse_loss(
            ref.qf2(q_in), target
        )
        tick("critic loss forward")
        ref.q_optimizer.zero_grad(set_to_none=True)
        q_loss.backward()
        tick("critic backward")
        ref.q_optimizer.step()
        tick("critic step")
        if i % 2:
            actor_loss = -ref.qf1(torch.cat([o, torch.tanh(ref.actor(o))], -1)).mean()
            tick("actor loss forward")
            ref.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            tick("actor backward")
            ref.actor_optimizer.step()
            tick("actor step")
            torch._foreach_lerp_(ref.targets, ref.sources, cfg.tau)
            tick("target update")

    return timed_parts(update, updates)


def compiled_vs_eager(cfg: TD3Config, updates: int) -> None:
    loss, updater, opt_actor, opt_critic, buffer = torchrl_pieces(cfg.replace(vmap_critics=True))
    value_c, actor_c = torch.compile(loss.value_loss), torch.compile(loss.actor_loss)

    def run(value_loss, actor_loss, n: int) -> float:
        start = time.perf_counter()
        for i in range(n):
            batch = buffer.sample()
            q_loss, _ = value_loss(batch)
            q_loss.backward()
            opt_critic.step()
            opt_critic.zero_grad(set_to_none=True)
            if i % 2:
                a_loss, _ = actor_loss(batch)
                a_loss.backward()
                opt_actor.step()
                opt_actor.zero_grad(set_to_none=True)
                updater.step()
        return (time.perf_counter() - start) / n * 1e3

    start = time.perf_counter()
    run(value_c, actor_c, 4)
    print(f"compile and first updates: {time.perf_counter() - start:.1f} s")
    for _ in range(3):
        eager = run(loss.value_loss, loss.actor_loss, updates)
        compiled = run(value_c, actor_c, updates)
        print(f"real vmap: eager {eager:.2f} ms/update, compiled {compiled:.2f} ms/update")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--compile", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = TD3Config()
    ours, ref = torchrl_parts(cfg, args.updates), reference_parts(cfg, args.updates)
    print(f"{'ms per update':24s} {'TorchRL':>8s} {'PyTorch':>8s}")
    for part in ours:
        print(f"{part:24s} {ours[part]:8.3f} {ref[part]:8.3f}")
    print(f"{'total':24s} {sum(ours.values()):8.3f} {sum(ref.values()):8.3f}")
    if args.compile:
        compiled_vs_eager(cfg, max(args.updates // 5, 20))


if __name__ == "__main__":
    main()
