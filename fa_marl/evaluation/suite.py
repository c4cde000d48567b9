"""Fixed, versioned, seeded evaluation suites: every method is scored on the same episodes.

A suite is a tuple of ``EpisodeSpec``: route type x robot start placement x obstacle density
x seed. ``suite_scenario(spec)`` turns a spec into the exact ``Scenario`` of that episode
(``generate_scenario`` with the spec's route, placement and obstacle count, at the spec's
seed), so an episode is fully defined by its spec and the environment's code.

Suites:

* ``v1``: 5 route types x 5 start placements x 3 densities x 2 seeds = 150 episodes. FROZEN:
  ``v1`` never changes (``tests/test_evaluation.py`` pins its fingerprint); a changed suite
  gets a new name (``v2``, ...).
* ``smoke``: 10 episodes covering every route type, placement and density, for tests.

Densities are static obstacle counts (cylinders and boxes, ``ScenarioConfig`` sizes):
``none`` 0, ``sparse`` 4, ``dense`` 10. Seeds are ``base_seed + index`` (no ``hash()``, so they
do not depend on the Python process). Episodes run with the env's default time limit
(``max_steps`` = 400 steps = 40 s); a 15 m route walked at 0.5 m/s ends after about 30 s.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Any

from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS, ConfigError, EnvConfig
from fa_marl.envs.scenario import Scenario, generate_scenario

DENSITIES = ("none", "sparse", "dense")
DENSITY_OBSTACLES = {"none": 0, "sparse": 4, "dense": 10}
"""Static obstacle count per density label."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One evaluation episode: which scenario family and which seed."""

    index: int  #: position in the suite, 0-based
    route_type: str  #: one of ROUTE_TYPES
    start_placement: str  #: one of START_PLACEMENTS
    density: str  #: one of DENSITIES
    seed: int  #: scenario seed (also the policy's reset seed)

    @property
    def n_obstacles(self) -> int:
        return DENSITY_OBSTACLES[self.density]

    def to_dict(self) -> dict[str, object]:
        return {
            "index": self.index,
            "route_type": self.route_type,
            "start_placement": self.start_placement,
            "density": self.density,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class Suite:
    """A named, versioned, ordered list of episodes."""

    name: str
    version: int
    episodes: tuple[EpisodeSpec, ...]
    description: str = ""
    base_seed: int = 0

    def __len__(self) -> int:
        return len(self.episodes)

    def fingerprint(self) -> str:
        """SHA-256 (hex, first 16 chars) of the episode list: changes iff any spec changes."""
        text = json.dumps([e.to_dict() for e in self.episodes], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def reseeded(self, base_seed: int) -> Suite:
        """The same grid with seeds ``base_seed + index``, named ``NAME@seedS``.

        For checking that results do not hinge on the suite's particular scenarios; such a
        run is NOT comparable with one on the suite itself.
        """
        episodes = tuple(
            EpisodeSpec(e.index, e.route_type, e.start_placement, e.density, base_seed + e.index)
            for e in self.episodes
        )
        return Suite(
            f"{self.name}@seed{base_seed}", self.version, episodes, self.description, base_seed
        )

    def every(self, stride: int) -> Suite:
        """Every ``stride``-th episode (from the first), named ``NAME/everyN``: a cheaper
        suite for tuning. On v1 it keeps the mix of routes and starts, but v1's densities
        repeat every 6 episodes (none, none, sparse, sparse, dense, dense), so a stride that is
        a multiple of 3 drops some: ``every(3)`` holds no dense episode, ``every(6)`` only
        empty scenes; ``every(2)``, ``every(4)`` and ``every(5)`` keep all three."""
        if int(stride) != stride or stride < 1:
            raise ValueError(f"stride must be an integer >= 1, got {stride}")
        return Suite(
            f"{self.name}/every{stride}",
            self.version,
            self.episodes[::stride],
            self.description,
            self.base_seed,
        )

    def describe(self) -> str:
        """The suite's definition as a text table (one row per episode)."""
        head = (
            f"suite {self.name} (version {self.version}): {len(self)} episodes, "
            f"base seed {self.base_seed}, fingerprint {self.fingerprint()}\n"
        )
        if self.description:
            head += self.description + "\n"
        head += (
            "densities: "
            + ", ".join(f"{d} = {DENSITY_OBSTACLES[d]} obstacles" for d in DENSITIES)
            + "\n\n"
        )
        rows = [f"{'index':>5}  {'route':<12} {'placement':<13} {'density':<8} {'seed':>8}"]
        rows += [
            f"{e.index:>5}  {e.route_type:<12} {e.start_placement:<13} {e.density:<8} {e.seed:>8}"
            for e in self.episodes
        ]
        return head + "\n".join(rows)


def grid_suite(
    name: str,
    version: int,
    base_seed: int,
    seeds_per_cell: int,
    routes=ROUTE_TYPES,
    placements=START_PLACEMENTS,
    densities=DENSITIES,
    description: str = "",
) -> Suite:
    """The full product routes x placements x densities x seeds, in that nesting order."""
    episodes = []
    for route in routes:
        for placement in placements:
            for density in densities:
                for _ in range(seeds_per_cell):
                    index = len(episodes)
                    episodes.append(
                        EpisodeSpec(index, route, placement, density, base_seed + index)
                    )
    return Suite(name, version, tuple(episodes), description, base_seed)


def _smoke() -> Suite:
    """10 episodes: each route twice, every placement twice, every density at least 3x."""
    base = 900_000
    cells = (
        ("straight", "ahead", "none"),
        ("left_curve", "beside_left", "sparse"),
        ("right_curve", "beside_right", "dense"),
        ("zigzag", "behind", "none"),
        ("random", "far", "sparse"),
        ("straight", "far", "dense"),
        ("left_curve", "behind", "none"),
        ("right_curve", "ahead", "sparse"),
        ("zigzag", "beside_left", "dense"),
        ("random", "beside_right", "dense"),
    )
    episodes = tuple(EpisodeSpec(i, *cell, base + i) for i, cell in enumerate(cells))
    return Suite("smoke", 1, episodes, "a small subset of the v1 grid, for tests", base)


_SUITES = {
    "v1": grid_suite(
        "v1",
        1,
        base_seed=100_000,
        seeds_per_cell=2,
        description=("5 route types x 5 start placements x 3 obstacle densities x 2 seeds; frozen"),
    ),
    "smoke": _smoke(),
}


def suite_names() -> list[str]:
    return list(_SUITES)


def get_suite(name: str) -> Suite:
    """The suite registered as ``name``, or ``NAME@seedS``: that suite re-drawn with seeds
    ``S + index`` (``Suite.reseeded``, the tuning suites). An unknown name lists the known
    ones."""
    base, sep, seed = name.partition("@seed")
    if base not in _SUITES:
        raise KeyError(f"unknown suite {name!r}; known suites: {', '.join(_SUITES)}")
    if not sep:
        return _SUITES[base]
    if not seed.isdigit():
        raise KeyError(f"suite {name!r}: the part after '@seed' must be a seed >= 0")
    return _SUITES[base].reseeded(int(seed))


def check_training_suite(name: str, episodes: int | None = None) -> None:
    """Refuse (``ConfigError``) a learner's evaluation suite that does not exist, or that is
    ``v1`` itself: the suite a run evaluates picks its best checkpoint, so it is a tuning
    suite (``smoke``, ``v1@seedS``), and v1 stays the final score. ``episodes``, how many of
    its first episodes are evaluated (None: all), must be at least 1."""
    if episodes is not None and episodes < 1:
        raise ConfigError(f"eval_episodes must be >= 1 or None, got {episodes}")
    try:
        suite = get_suite(name)
    except KeyError as err:
        raise ConfigError(f"eval_suite: {err.args[0]}") from None
    if suite is _SUITES["v1"]:
        raise ConfigError(
            "eval_suite 'v1' would pick checkpoints on the final score: use smoke or a "
            "re-drawn v1 such as v1@seed1000"
        )


PER_EPISODE_FIELDS = ("scenario.route_type", "scenario.start_placement", "scenario.n_obstacles")
"""Config fields a suite sets per episode (from the spec); ``overrides`` may replace them."""


def suite_config(
    spec: EpisodeSpec,
    base_config: EnvConfig | None = None,
    overrides: dict[str, Any] | None = None,
) -> EnvConfig:
    """``base_config`` with the scenario distribution pinned to the spec's family, then the
    user's ``overrides`` (dotted names, ``EnvConfig.with_overrides``) on top.

    The overrides win: ``{"scenario.n_obstacles": 14}`` runs every episode with 14 obstacles
    whatever its density label (the run records it, and episodes.csv the count that ran).
    """
    base_config = base_config or EnvConfig()
    k = spec.n_obstacles
    scenario = replace(
        base_config.scenario,
        route_type=spec.route_type,
        start_placement=spec.start_placement,
        n_obstacles=(k, k),
    )
    config = base_config.replace(scenario=scenario)
    return config.with_overrides(overrides) if overrides else config


def suite_scenario(
    spec: EpisodeSpec,
    base_config: EnvConfig | None = None,
    overrides: dict[str, Any] | None = None,
) -> tuple[EnvConfig, Scenario]:
    """The env config and the exact scenario of one suite episode (deterministic)."""
    config = suite_config(spec, base_config, overrides)
    return config, generate_scenario(config, spec.seed)


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 (hex, 16 chars) of a scenario's arrays: detects a changed scenario generator."""
    h = hashlib.sha256()
    h.update(f"{scenario.seed}|{scenario.route_type}|{scenario.start_placement}".encode())
    for name in ("route", "person_start", "robot_start", "circles", "boxes", "moving"):
        array = getattr(scenario, name)
        h.update(name.encode())
        h.update(array.astype("<f8").tobytes())
    return h.hexdigest()[:16]
