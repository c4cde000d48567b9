"""What ``LeanTD3Loss``'s critic loss gains: the training update with it and with
``TD3Loss.value_loss`` (the update before 2026-12-22), beside the plain-PyTorch reference.

    python experiments/td3/critic_loss_ab.py [--rounds 30] [--updates 50]

The three updates (256x256, batch 256, one thread, sampling included, the actor every second
update) run in turn within each round, ``--updates`` each, so a slow spell of a shared
machine slows all three; the figures are the median over rounds of each update's time over
the reference's in the same round, with the interquartile range, and the best time of each.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torchrl.objectives import TD3Loss

from fa_marl.algos.td3 import bench as B
from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.config import TD3Config
from fa_marl.algos.td3.train import make_update
from fa_marl.envs.observation import robot_layout


class TD3LossCritic(F.LeanTD3Loss):
    """The update before 2026-12-22: TorchRL's own critic loss, the actor loss on Q1 only."""

    value_loss = TD3Loss.value_loss


def update_loop(cfg: TD3Config, loss_class):
    """``run(n)``: ``n`` training updates with the loss ``loss_class``, sampling from a replay
    buffer of synthetic transitions."""
    env_config = cfg.env_config()
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, updater = F.make_loss(cfg, actor, qvalue, env_config, loss_class=loss_class)
    update = make_update(loss, *F.make_optimizers(cfg, loss), updater)
    buffer = F.make_replay_buffer(cfg.replace(buffer_size=B.N_TRANSITIONS))
    buffer.extend(B.synthetic_transitions(robot_layout(env_config).size))

    def run(n: int) -> None:
        for i in range(n):
            update(buffer.sample(), (i + 1) % cfg.policy_delay == 0)

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=30)
    parser.add_argument("--updates", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = TD3Config()
    loops = {
        "plain PyTorch": B.reference_update_loop(cfg),
        "TD3Loss critic loss": update_loop(cfg, TD3LossCritic),
        "LeanTD3Loss": update_loop(cfg, F.LeanTD3Loss),
    }
    for run in loops.values():
        run(20)
    times: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(args.rounds):
        for name, run in loops.items():
            start = time.perf_counter()
            run(args.updates)
            times[name].append((time.perf_counter() - start) / args.updates * 1e3)
    reference = times["plain PyTorch"]
    print(f"{'update':22s} {'best ms':>8s} {'median ratio':>13s} {'IQR':>14s}")
    for name, values in times.items():
        ratios = sorted(v / r for v, r in zip(values, reference, strict=True))
        q1, _, q3 = statistics.quantiles(ratios, n=4)
        print(
            f"{name:22s} {min(values):8.2f} {statistics.median(ratios):13.3f}"
            f"   [{q1:.3f}, {q3:.3f}]"
        )


if __name__ == "__main__":
    main()
