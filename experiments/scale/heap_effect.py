"""What keeping freed memory in the heap (``fa_marl.common.heap``) changes, on this machine.

    python experiments/scale/heap_effect.py [--pairs 3]

1. A compiled loop writing four (128, 77, 8) float64 arrays (0.6 MB each, as the planner's
   rollouts do): into fresh ``np.empty`` arrays each call, against into the same arrays
   (ms per call, best of 3 x 300 calls), in this process with the heap setting as imported.
2. Batched planning at N = 64 (``scale_bench.time_batched_planning``), each pair of runs in
   two fresh processes back to back: ``FA_MARL_KEEP_FREED_MEMORY=0`` and the default.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from numba import njit

SHAPE = (128, 77, 8)


@njit(cache=True)
def _fill(a, b, c, d):
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            for k in range(a.shape[2]):
                x = i + j * 0.5 + k * 0.25
                a[i, j, k], b[i, j, k], c[i, j, k], d[i, j, k] = x, -x, 2 * x, x * x


def fresh_vs_reused(calls: int = 300, rounds: int = 3) -> tuple[float, float]:
    """ms per call writing into fresh arrays, and into reused ones."""
    reused = [np.empty(SHAPE) for _ in range(4)]
    _fill(*reused)
    best = [np.inf, np.inf]
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            _fill(*[np.empty(SHAPE) for _ in range(4)])
        best[0] = min(best[0], (time.perf_counter() - start) / calls * 1e3)
        start = time.perf_counter()
        for _ in range(calls):
            _fill(*reused)
        best[1] = min(best[1], (time.perf_counter() - start) / calls * 1e3)
    return best[0], best[1]


def planning_rate(keep: bool) -> float:
    code = (
        "from fa_marl.evaluation.scale_bench import time_batched_planning; "
        "print(time_batched_planning(64, 3))"
    )
    env = {**os.environ, "FA_MARL_KEEP_FREED_MEMORY": "1" if keep else "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    return float(out.stdout.decode().split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3)
    args = parser.parse_args()
    import fa_marl.envs  # noqa: F401  (applies the heap setting unless opted out)

    fresh, reused = fresh_vs_reused()
    print(f"four 0.6 MB arrays per call: fresh {fresh:.2f} ms, reused {reused:.2f} ms")
    for _ in range(args.pairs):
        off, on = planning_rate(False), planning_rate(True)
        print(f"batched planning N = 64: opted out {off:,.0f}, default {on:,.0f} env-steps/s")


if __name__ == "__main__":
    main()
