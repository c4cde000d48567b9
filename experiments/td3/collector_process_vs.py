"""Paired frames/s of TD3's training loop with the in-process ``Collector`` and with
``collector_process`` (TorchRL's ``MultiAsyncCollector``), alternating, so that both see the
same spells of a shared machine.

    python experiments/td3/collector_process_vs.py [FRAMES] [ROUNDS]

Prints one line per round: in-process frames/s, collector-process frames/s (goal mode, one
update per frame, the default sizes; ``fa_marl.algos.td3.bench.time_training_frames``).
"""

from __future__ import annotations

import sys

import torch

from fa_marl.algos.td3.bench import time_training_frames
from fa_marl.algos.td3.config import TD3Config

if __name__ == "__main__":  # the collector's worker process re-imports this file
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 1500
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    cfg = TD3Config()
    torch.set_num_threads(cfg.threads)
    print("in-process frames/s, collector-process frames/s")
    for _ in range(rounds):
        here = time_training_frames(cfg, frames)
        there = time_training_frames(cfg.replace(collector_process=True), frames)
        print(f"{here:.1f}, {there:.1f}", flush=True)
