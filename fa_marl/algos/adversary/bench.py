"""``fa-marl bench --only adversary``: frames/s of the adversary's collection on each face.

TorchRL's ``Collector`` with the adversary's exploring policy (the residual PPO actor, the
heuristic robot) on ``AdversaryConfig``'s 16 envs, one face at a time: ``single``
(``AdversaryTorchRLEnv``), ``multi`` (the multi-agent layout on
``BatchedMultiAgentTorchRLEnv``: robot and scripted-person modules, the reward transform)
and ``pettingzoo`` (the same on 16 ``PettingZooWrapper`` envs in a ``SerialEnv``). It is the
measurement behind ``AdversaryConfig.face``'s default.
"""

from __future__ import annotations

from fa_marl.benchmark import Figure, register_benchmark


def time_adversary_collection(face: str, frames: int, num_envs: int = 16) -> float:
    """Collector frames/s of the adversary's policy on ``face`` (``num_envs`` envs)."""
    import torch
    from torchrl.collectors import Collector
    from torchrl.envs import ExplorationType

    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.train import make_pieces
    from fa_marl.evaluation.scale_bench import collector_frames_per_s

    batch = num_envs * 20
    cfg = AdversaryConfig(
        face=face,
        num_envs=num_envs,
        frames_per_batch=batch,
        minibatch_size=batch,
        eval_interval=batch,
    )
    torch.manual_seed(0)
    pieces = make_pieces(cfg, cfg.env_config())
    pieces.env.set_seed(0)
    collector = Collector(
        pieces.env,
        pieces.policy,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=frames,
        exploration_type=ExplorationType.RANDOM,
        auto_register_policy_transforms=False,
    )
    return collector_frames_per_s(collector)


@register_benchmark("adversary")
def bench_adversary(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """The adversary's collection frames/s on its three faces (best of ``repeats``)."""
    figures = []
    rates = {}
    for face in ("single", "multi", "pettingzoo"):
        rates[face] = max(time_adversary_collection(face, steps) for _ in range(repeats))
        figures.append(
            Figure(
                f"adversary_collect_{face}_frames_per_s",
                f"adversary Collector, 16 envs, face {face}",
                rates[face],
                "frames/s",
            )
        )
    for face in ("multi", "pettingzoo"):
        figures.append(
            Figure(
                f"adversary_collect_{face}_vs_single",
                f"  {face} over single",
                rates[face] / rates["single"],
                "x",
            )
        )
    return figures
