"""Does ``torch.compile`` make the plain-PyTorch TD3 update (the bench's reference) faster?

    python experiments/td3/compiled_update.py [--updates 200] [--rounds 3]

The bench's ``ReferenceTD3`` update (256x256 nets, batch 256, one thread), eager and through
``torch.compile`` (compile time printed), timed in turn within each round.
"""

from __future__ import annotations

import argparse
import time

import torch

from fa_marl.algos.td3.bench import ReferenceTD3, reference_update_loop
from fa_marl.algos.td3.config import TD3Config
from fa_marl.envs.observation import robot_layout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = TD3Config()
    size = robot_layout(cfg.env_config()).size
    eager = reference_update_loop(cfg)
    start = time.perf_counter()
    compiled = reference_update_loop(cfg, torch.compile(ReferenceTD3(cfg, size).update))
    compiled(4)
    print(f"compile and first updates: {time.perf_counter() - start:.1f} s")
    eager(10)
    for _ in range(args.rounds):
        for name, run in (("eager", eager), ("compiled", compiled)):
            start = time.perf_counter()
            run(args.updates)
            print(f"{name}: {args.updates / (time.perf_counter() - start):.1f} updates/s")


if __name__ == "__main__":
    main()
