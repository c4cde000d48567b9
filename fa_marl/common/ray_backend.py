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
from concurrent.futures import Future, as_completed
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


class RayExecutor:
    """A ``concurrent.futures``-style executor over Ray tasks: ``submit`` returns a
    ``Future``, so loops written for ``ProcessPoolExecutor`` (``wait``, ``as_completed``)
    run on Ray unchanged. A context manager: it connects to (or starts) Ray on entry and
    shuts down on exit only a Ray it started. Each task takes one CPU."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.workers = workers
        self.address = address
        self._ray = None
        self._started = False
        self._tasks: dict[Any, Any] = {}

    def __enter__(self) -> RayExecutor:
        self._ray = import_ray()
        self._started = _init(self._ray, self.address, self.workers)
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` as a Ray task (retried if its worker dies)."""
        task = self._tasks.get(fn)
        if task is None:
            task = self._ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)
            task = self._tasks[fn] = task(fn)
        return task.remote(*args).future()

    def put(self, value: Any) -> Any:
        """Store ``value`` once in Ray's object store (pass the ref to many tasks)."""
        return self._ray.put(value)


def ray_map(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int | None = None,
    address: str | None = None,
    on_result: Callable[[Any], None] | None = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` as Ray tasks, one CPU each; results in job order.

    ``fn`` must be importable by the workers (a module-level function of an installed
    package). ``on_result`` is called with each result as it arrives (progress bars). An
    error raised by a job reaches the caller as that error; a task whose workers kept
    dying raises ``BackendError``.
    """
    with RayExecutor(workers, address) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        results: list[Any] = [None] * len(futures)
        for future in as_completed(futures):
            results[futures[future]] = _result(pool._ray, future)
            if on_result is not None:
                on_result(results[futures[future]])
        return results


def _result(ray, future: Future) -> Any:
    try:
        return future.result()
    except ray.exceptions.RayTaskError as err:  # the job itself raised
        raise err.as_instanceof_cause() from None
    except ray.exceptions.RayError as err:  # its workers kept dying
        raise BackendError(f"a Ray task failed after {TASK_RETRIES} retries: {err}") from None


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
