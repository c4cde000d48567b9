"""How fast this machine is right now, against the machine the throughput targets came from.

``../shared/reference/perf-anchors.md`` (the project's performance anchors) gives
env-steps/s of a few fixed workloads measured on "a 2-core CPU machine like yours"; the
targets of the scale issue were set on it. This machine's speed moves 2-3x within minutes
(a slow spell runs everything at a third to a half of a fast one's speed), so a figure alone
says as much about the spell as about the code. ``anchor_rates`` times three of the
anchors' workloads, rebuilt here from their descriptions, and ``machine_speed`` gives this
machine's speed as the geometric mean of measured / anchor; a figure divided by it is the
figure the anchors' machine would have measured (``experiments/scale/normalized.py`` times
the two in turn).

The workloads (``ANCHORS``: name, anchor env-steps/s, what it times):

- ``pendulum``: Gymnasium's ``Pendulum-v1`` stepped raw (the unwrapped env, a fixed action):
  Python and small-numpy overhead, like most of an env step.
- ``pymunk_physics``: pymunk, 2 dynamic circles and 10 static obstacles, one 0.1 s step as 5
  substeps, physics only: the C library behind the simulator.
- ``pymunk_lidar``: the same plus 64 rays for each of the 2 agents cast one by one with
  ``segment_query_first`` from Python: per-call overhead into C.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fa_marl.benchmark import Figure, _best_time, register_benchmark

#: name -> (the anchors' env-steps/s, what it times)
ANCHORS: dict[str, tuple[float, str]] = {
    "pendulum": (100_000.0, "gymnasium Pendulum-v1, raw step, fixed action"),
    "pymunk_physics": (100_000.0, "pymunk, 2 dynamic circles + 10 static, 5 substeps"),
    "pymunk_lidar": (3_400.0, "the same + 64 rays x 2 agents, segment_query_first"),
}

RAYS = 64  #: rays per agent in ``pymunk_lidar``
SUBSTEPS = 5  #: substeps of a 0.1 s step
LIDAR_RANGE = 5.0  #: m


def pendulum_steps(steps: int) -> Callable[[], None]:
    """A run of ``steps`` raw ``Pendulum-v1`` steps (the env made and reset once, here)."""
    import gymnasium

    env = gymnasium.make("Pendulum-v1").unwrapped
    env.reset(seed=0)
    action = np.array([0.5], dtype=np.float32)

    def run() -> None:
        for _ in range(steps):
            env.step(action)

    return run


def pymunk_steps(steps: int, lidar: bool) -> Callable[[], None]:
    """A run of ``steps`` steps of the pymunk anchor: 2 agents (circles of 0.25 m) driving
    at fixed velocities among 10 static circles in a 10 m square (positions fixed by a
    seed), each step 5 substeps of 0.02 s; with ``lidar``, 64 rays of 5 m per agent."""
    import pymunk

    space = pymunk.Space()
    rng = np.random.default_rng(0)
    agents = []
    for index, (x, y) in enumerate(((3.0, 5.0), (6.0, 4.0))):
        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, 0.25))
        body.position = (x, y)
        body.velocity = (0.3 * math.cos(index), 0.3 * math.sin(index))
        shape = pymunk.Circle(body, 0.25)
        shape.filter = pymunk.ShapeFilter(group=index + 1)
        space.add(body, shape)
        agents.append((body, shape.filter))
    for x, y, r in zip(rng.uniform(1, 9, 10), rng.uniform(1, 9, 10), rng.uniform(0.2, 0.5, 10)):
        space.add(pymunk.Circle(space.static_body, float(r), offset=(float(x), float(y))))
    angles = np.linspace(-math.pi, math.pi, RAYS, endpoint=False)
    directions = [(LIDAR_RANGE * math.cos(a), LIDAR_RANGE * math.sin(a)) for a in angles]
    ranges = np.empty(RAYS)

    def run() -> None:
        for _ in range(steps):
            for _ in range(SUBSTEPS):
                space.step(0.1 / SUBSTEPS)
            if lidar:
                for body, own in agents:
                    x, y = body.position
                    for i, (dx, dy) in enumerate(directions):
                        hit = space.segment_query_first((x, y), (x + dx, y + dy), 0.0, own)
                        ranges[i] = LIDAR_RANGE if hit is None else hit.alpha * LIDAR_RANGE

    return run


def anchor_runs(scale: float = 1.0) -> dict[str, tuple[Callable[[], None], int]]:
    """Each anchor's timed run and its steps; ``scale`` 1 takes about 0.2 s per run on the
    anchors' machine."""
    steps = {"pendulum": 20_000, "pymunk_physics": 20_000, "pymunk_lidar": 700}
    steps = {name: max(int(n * scale), 1) for name, n in steps.items()}
    return {
        "pendulum": (pendulum_steps(steps["pendulum"]), steps["pendulum"]),
        "pymunk_physics": (pymunk_steps(steps["pymunk_physics"], False), steps["pymunk_physics"]),
        "pymunk_lidar": (pymunk_steps(steps["pymunk_lidar"], True), steps["pymunk_lidar"]),
    }


def anchor_rates(runs: dict[str, tuple[Callable[[], None], int]], repeats: int) -> dict:
    """Env-steps/s of each anchor run, the best of ``repeats``."""
    return {name: steps / _best_time(run, repeats) for name, (run, steps) in runs.items()}


def machine_speed(rates: dict[str, float]) -> float:
    """This machine's speed relative to the anchors' (1 = as fast; 0.5 = half as fast): the
    geometric mean over the anchors of measured / anchor env-steps/s."""
    if set(rates) != set(ANCHORS):
        raise ValueError(f"rates for {sorted(ANCHORS)} expected, got {sorted(rates)}")
    logs = [math.log(rates[name] / ANCHORS[name][0]) for name in ANCHORS]
    return math.exp(sum(logs) / len(logs))


@register_benchmark("anchors")
def bench_anchors(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """This machine's speed against the performance anchors' machine (three workloads)."""
    rates = anchor_rates(anchor_runs(), repeats)
    figures = [
        Figure(
            f"anchor_{name}_steps_per_s",
            f"{label} (anchors' machine: {ANCHORS[name][0]:,.0f})",
            rates[name],
            "env-steps/s",
        )
        for name, (_, label) in ANCHORS.items()
    ]
    speed = machine_speed(rates)
    return figures + [
        Figure("machine_speed_vs_anchors", "  this machine's speed / the anchors'", speed, "x")
    ]
