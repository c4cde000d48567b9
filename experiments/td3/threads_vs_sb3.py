"""Does a second torch thread lift TD3's frames/s over Stable-Baselines3's? The training loop
in process and with ``collector_process``, and SB3's TD3, each with 1 and with 2 intra-op
threads, all in turn within each round (the bench's loops, ``fa_marl.algos.td3.bench``).

    python experiments/td3/threads_vs_sb3.py --frames 400 --rounds 3

Prints each loop's frames/s per round, then the median over rounds of each loop's frames/s
over SB3's at the same thread count (and the collector-process loop with 2 threads over SB3
with 1). Needs the ``sb3`` extra.
"""

from __future__ import annotations

import argparse
import json
import statistics

import torch

from fa_marl.algos.td3.bench import time_sb3_frames, time_training_frames
from fa_marl.algos.td3.config import TD3Config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=400, help="timed frames per loop")
    parser.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    args = parser.parse_args()
    cfg = TD3Config()
    loops = {
        "sb3": lambda: time_sb3_frames(cfg, args.frames),
        "ours": lambda: time_training_frames(cfg, args.frames),
        "process": lambda: time_training_frames(cfg.replace(collector_process=True), args.frames),
    }
    if time_sb3_frames(cfg, 10, fill=10) is None:
        raise SystemExit("stable-baselines3 is not installed: pip install -e '.[sb3]'")
    rates: dict[str, list[float]] = {f"{n}_t{t}": [] for t in (1, 2) for n in loops}
    for _ in range(args.rounds):
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for name, measure in loops.items():
                rates[f"{name}_t{threads}"].append(measure())
        print(json.dumps({k: [round(x, 1) for x in v] for k, v in rates.items()}), flush=True)

    def ratio(a: str, b: str) -> float:
        return statistics.median(x / y for x, y in zip(rates[a], rates[b], strict=True))

    for threads in (1, 2):
        for name in ("ours", "process"):
            over = ratio(f"{name}_t{threads}", f"sb3_t{threads}")
            print(f"{threads} thread(s): {name} / sb3 = {over:.3f}")
    print(f"sb3, 2 threads / 1 thread = {ratio('sb3_t2', 'sb3_t1'):.3f}")
    print(f"process with 2 threads / sb3 with 1 = {ratio('process_t2', 'sb3_t1'):.3f}")


if __name__ == "__main__":
    main()
