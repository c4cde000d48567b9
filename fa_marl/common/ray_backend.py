"""Ray as the execution backend of fa-marl's embarrassingly parallel jobs (``--backend ray``).

Evaluation episodes, dataset-collection shards and the World Model's real-environment
CMA-ES candidates are pure functions of their job, so running them as Ray tasks changes
where they run, not what they return: ``ray_map`` gives the results in job order. A worker
that dies mid-task (killed, out of memory, a lost node) has its task retried by Ray
(``max_retries``), and the retried task computes the same result. Errors raised by a job
itself are not retried: they reach the caller.

Where Ray runs: ``address`` (``--ray-address``), else ``RAY_ADDRESS`` from the environment,
connects to a running cluster; with neither, an embedded local Ray is started on this
machine with ``workers`` CPUs and shut down afterwards. A Ray that the caller has already
initialised is used as it is. Ray is the optional ``ray`` extra (``pip install
"fa-marl[ray]"``); the local backend (processes on this machine) stays the default.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

BACKENDS = ("local", "ray")
TASK_RETRIES = 3  #: times Ray re-runs a task whose worker died (Ray's own default)


class BackendError(RuntimeError):
    """The chosen backend cannot run: Ray missing, or a task that failed for good."""


def import_ray():
    try:
        import ray
    except ImportError:
        raise BackendError(
            'the ray backend needs Ray: pip install "fa-marl[ray]" (or use --backend local)'
        ) from None
    return ray


def check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def ray_map(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int | None = None,
    address: str | None = None,
    on_result: Callable[[Any], None] | None = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` as Ray tasks, one CPU each; results in job order.

    ``fn`` must be importable by the workers (a module-level function of an installed
    package). ``on_result`` is called with each result as it arrives (progress bars).
    """
    ray = import_ray()
    started = _init(ray, address, workers)
    try:
        task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(fn)
        refs = [task.remote(job) for job in jobs]
        position = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(refs)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    results[position[ref]] = ray.get(ref)
                except ray.exceptions.RayTaskError as err:  # the job itself raised
                    raise err.as_instanceof_cause() from None
                except ray.exceptions.RayError as err:  # workers kept dying
                    raise BackendError(
                        f"a Ray task failed after {TASK_RETRIES} retries: {err}"
                    ) from None
                if on_result is not None:
                    on_result(results[position[ref]])
        return results
    finally:
        if started:
            ray.shutdown()


def _init(ray, address: str | None, workers: int | None) -> bool:
    """Connect to or start Ray; True if this call started it (and must shut it down)."""
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    quiet = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address:
        ray.init(address=address, **quiet)
    else:
        ray.init(num_cpus=workers or os.cpu_count() or 1, **quiet)
    return True
