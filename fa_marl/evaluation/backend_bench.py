"""``fa-marl bench --only backends``: the wall time of one evaluation suite (the heuristic on
``smoke``) with 1 and 2 local worker processes and on an embedded local Ray with 2 CPUs
(Ray's start-up included, as a user pays it), with the results checked to be identical."""

from __future__ import annotations

import time

from fa_marl.benchmark import Figure, register_benchmark

SUITE = "smoke"


def _wall(**kwargs) -> tuple[float, list]:
    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    start = time.perf_counter()
    results = evaluate("heuristic", get_suite(SUITE), progress=False, **kwargs)
    return time.perf_counter() - start, [r.metrics for r in results]


@register_benchmark("backends")
def bench_backends(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """Suite wall time (heuristic on smoke): 1 and 2 local workers, and Ray with 2 CPUs."""
    one, reference = min((_wall(workers=1) for _ in range(repeats)), key=lambda x: x[0])
    two, metrics_two = min((_wall(workers=2) for _ in range(repeats)), key=lambda x: x[0])
    figures = [
        Figure("suite_wall_s_local_1", f"{SUITE} suite, 1 local worker", one, "s"),
        Figure("suite_wall_s_local_2", f"{SUITE} suite, 2 local workers", two, "s"),
    ]
    try:
        ray_wall, metrics_ray = _wall(workers=2, backend="ray")
    except RuntimeError as err:  # Ray not installed: say so, measure the rest
        print(f"backends: Ray skipped ({err})")
        return figures
    if metrics_ray != reference or metrics_two != reference:
        raise RuntimeError("the backends gave different results: a bug, not a timing")
    figures.append(
        Figure(
            "suite_wall_s_ray_2", f"{SUITE} suite, Ray (2 CPUs, start-up included)", ray_wall, "s"
        )
    )
    return figures
