"""How much front-zone time the robot's speed limit leaves: a bound and an estimate per episode.

For every episode of a suite, a policy (the heuristic by default) is run once for the
person's walk (the scripted person only reacts to the robot as an obstacle, so its walk is
nearly the same under any robot policy). Then two figures per episode, for a robot that
could move in any direction at ``robot.max_speed`` with no acceleration or turn limit and no
obstacles (a relaxation of the real robot: what it cannot do, the real robot cannot either):

* ``entry``: the robot cannot be in the zone before it could have reached it: step t counts
  only if some point of the zone at t lies within ``max_speed x t x dt`` of the robot's start.
  The bound is the fraction of the episode's steps from the first such step on.
* ``pursuit``: the most steps in the zone of any path of that point robot, by dynamic
  programming over a lattice of ``--cell`` m around the person's walk (moves of at most
  ``max_speed x dt`` between lattice points per step, the zone tested at lattice points).
  The lattice makes it an estimate, not a bound: a move is a lattice vector no longer than
  the speed limit allows, so at the default 0.025 m cell (3.2 cells per step) the robot is
  6% slower than its limit along the lattice's axes (3 cells, 0.075 m) and up to about 12%
  between them, and the zone is tested at lattice points. A real policy can beat it on
  some episodes (the heuristic does on 16 of v1's 150, by up to 0.07); ``entry`` it cannot.

Both are printed per route type and start placement beside the policies' own fractions
(``--compare NAME`` evaluates more policies on the same episodes). ``--person adversary``
takes the walks a learned person took against ``--policy``; such a person reacts to the
robot, so against another robot it walks otherwise: the figures are for ``--policy``'s
walks, and a ``--compare`` policy's column is its fraction on its own walks:

    python experiments/mcts/zone_ceiling.py --suite v1 --seed 1000 --stride 3 --out OUT.json
    python experiments/mcts/zone_ceiling.py --suite v1 --person adversary --out OUT.json
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fa_marl.common.files import atomic_write_json
from fa_marl.config import EnvConfig
from fa_marl.envs.reward import FRONT_ZONE_BEARING_DEG, FRONT_ZONE_DIST_TOL
from fa_marl.evaluation.episodes import EpisodeResult
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import get_suite

ZONE_SAMPLES = 21  #: zone points per side (distances x bearings) in ``zone_points``


def zone_points(person: np.ndarray, best: float, n: int = ZONE_SAMPLES) -> np.ndarray:
    """(n * n, 2) world points (m) spread over the front zone of the world pose ``person``
    (x, y m, theta rad): distances strictly inside ``best +- FRONT_ZONE_DIST_TOL`` m,
    bearings strictly inside ``+- FRONT_ZONE_BEARING_DEG``."""
    edge = 1e-6
    d = np.linspace(best - FRONT_ZONE_DIST_TOL + edge, best + FRONT_ZONE_DIST_TOL - edge, n)
    half = math.radians(FRONT_ZONE_BEARING_DEG) - edge
    b = person[2] + np.linspace(-half, half, n)
    dd, bb = np.meshgrid(d, b)
    return np.stack((person[0] + dd * np.cos(bb), person[1] + dd * np.sin(bb)), -1).reshape(-1, 2)


def entry_bound(result: EpisodeResult, config: EnvConfig) -> float:
    """Fraction of the episode's steps at or after the first one whose zone the robot could
    have reached from its start at full speed (see the module doc). Reads the world poses
    (x, y m, theta rad) ``robot_poses[0]`` and ``person_poses[1:]`` (step k's pose is the
    state after action k, as the episode's trace)."""
    start = result.robot_poses[0, :2]
    steps = len(result.person_poses) - 1  # trace step k is the state after action k
    reach = config.robot.max_speed * config.dt
    # Zone points are spread at most this far apart: counting a step as reachable when its
    # nearest sampled point is within reach + spacing keeps the figure a bound.
    gaps = ZONE_SAMPLES - 1
    spacing = 2 * FRONT_ZONE_DIST_TOL / gaps + (config.best_distance + FRONT_ZONE_DIST_TOL) * (
        2 * math.radians(FRONT_ZONE_BEARING_DEG) / gaps
    )
    for k in range(1, steps + 1):
        points = zone_points(result.person_poses[k], config.best_distance)
        if np.min(np.hypot(*(points - start).T)) <= reach * k + spacing:
            return (steps - k + 1) / steps
    return 0.0


def lattice_radius(config: EnvConfig, cell: float) -> float:
    """The robot's move per step in lattice cells; a cell must be at most half a move."""
    reach = config.robot.max_speed * config.dt
    if not 0 < cell <= reach / 2:
        raise ValueError(
            f"cell must lie in (0, {reach / 2:g}] m (half the robot's {reach:g} m per step), "
            f"got {cell}"
        )
    return reach / cell


def pursuit_estimate(result: EpisodeResult, config: EnvConfig, cell: float) -> float:
    """Most steps in the zone of a point robot at ``max_speed`` (lattice DP on cells of
    ``cell`` m in the world frame, see the module doc), as a fraction of the episode's
    steps; the same poses as ``entry_bound``."""
    radius = lattice_radius(config, cell)
    person = result.person_poses
    start = result.robot_poses[0, :2]
    steps = len(person) - 1
    outer = config.best_distance + FRONT_ZONE_DIST_TOL
    lo = np.minimum(person[:, :2].min(0), start) - outer - 0.5
    hi = np.maximum(person[:, :2].max(0), start) + outer + 0.5
    shape = tuple(int(n) for n in np.ceil((hi - lo) / cell).astype(int) + 1)
    r = int(math.floor(radius))
    moves = [
        (i, j) for i in range(-r, r + 1) for j in range(-r, r + 1) if i * i + j * j <= radius**2
    ]
    w = int(math.ceil(outer / cell)) + 1  # the zone lies within w cells of the person
    offsets = cell * np.arange(-w, w + 1)
    ox, oy = np.meshgrid(offsets, offsets, indexing="ij")
    best = config.best_distance
    value = np.zeros(shape)  # most zone steps from step k on, per lattice point
    for k in range(steps, 0, -1):
        moved = np.full(shape, -np.inf)
        for i, j in moves:  # the best lattice point one move away
            src = value[max(i, 0) : shape[0] + min(i, 0), max(j, 0) : shape[1] + min(j, 0)]
            dst = moved[max(-i, 0) : shape[0] + min(-i, 0), max(-j, 0) : shape[1] + min(-j, 0)]
            np.maximum(dst, src, out=dst)
        # The zone at step k on the lattice points around the person.
        x, y, theta = person[k]
        ci, cj = np.rint((np.array([x, y]) - lo) / cell).astype(int)
        dx = lo[0] + cell * ci + ox - x
        dy = lo[1] + cell * cj + oy - y
        d = np.hypot(dx, dy)
        bearing = np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - theta)))))
        zone = (np.abs(d - best) < FRONT_ZONE_DIST_TOL) & (bearing < FRONT_ZONE_BEARING_DEG)
        moved[ci - w : ci + w + 1, cj - w : cj + w + 1] += zone
        value = moved  # at step k the robot stands where it moved to from step k - 1
    i0, j0 = np.rint((start - lo) / cell).astype(int)
    first = max(
        value[i0 + i, j0 + j] for i, j in moves if 0 <= i0 + i < shape[0] and 0 <= j0 + j < shape[1]
    )
    return float(first) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="v1")
    parser.add_argument("--seed", type=int, default=None, help="re-draw the suite's seeds")
    parser.add_argument("--stride", type=int, default=1, help="every N-th episode")
    parser.add_argument(
        "--policy", default="heuristic", help="the policy whose run gives the walks"
    )
    parser.add_argument("--compare", action="append", default=[], help="more policies to score")
    parser.add_argument(
        "--person",
        default="scripted",
        help="the person (e.g. adversary: its walk against --policy)",
    )
    parser.add_argument("--cell", type=float, default=0.025, help="lattice cell, m")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="per-episode JSON")
    args = parser.parse_args()
    config = Setup(args.policy).config()
    try:
        lattice_radius(config, args.cell)
    except ValueError as error:  # before minutes of evaluation, not after
        parser.error(f"--{error}")
    full = get_suite(args.suite)
    if args.seed is not None:
        full = full.reseeded(args.seed)
    suite = full.every(args.stride)
    runs = {
        name: evaluate(Setup(name, person=args.person), suite, args.workers, False)
        for name in [args.policy, *args.compare]
    }
    rows = []
    for result in tqdm(runs[args.policy], desc="bounds", unit="ep"):
        rows.append(
            {
                "index": result.index,
                "route": result.spec.route_type,
                "placement": result.spec.start_placement,
                "steps": len(result.person_poses) - 1,
                "entry": entry_bound(result, config),
                "pursuit": pursuit_estimate(result, config, args.cell),
            }
        )
    for name, results in runs.items():
        for row, result in zip(rows, results, strict=True):
            assert result.index == row["index"], "evaluate returns episodes in suite order"
            row[name] = result.metrics["front_zone_frac"]
    columns = ["entry", "pursuit", *runs]
    print(
        f"suite {suite.name}, person {args.person}, {len(rows)} episodes; front-zone fraction "
        "(mean over episodes)"
    )
    print("| group | n | " + " | ".join(columns) + " |")
    print("|---|---:|" + "---:|" * len(columns))
    groups = [("all", rows)]
    for key in ("route", "placement"):
        for label in dict.fromkeys(r[key] for r in rows):
            groups.append((label, [r for r in rows if r[key] == label]))
    for label, members in groups:
        means = [np.mean([r[c] for r in members]) for c in columns]
        print(f"| {label} | {len(members)} | " + " | ".join(f"{m:.3f}" for m in means) + " |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.out, {"suite": suite.name, "episodes": rows})


if __name__ == "__main__":
    main()
