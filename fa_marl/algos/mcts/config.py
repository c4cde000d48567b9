"""MCTS's parameters: one dataclass, every default stated and justified.

Times are in seconds and distances in metres; goals are offsets in the person's frame
(x ahead, y to the person's left), the frame goal-mode actions speak.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fa_marl.algos.mcts.models import LEAF_GOALS, OBSTACLE_CONTACTS, ROBOT_MODELS
from fa_marl.algos.mcts.tree import FINAL_CHOICES
from fa_marl.config import ConfigError, EnvConfig


@dataclass(frozen=True)
class MCTSConfig:
    """Everything one search depends on (recorded in every run folder through the policy's
    arguments)."""

    ahead: tuple[float, ...] = (0.75, 1.25, 1.75, 2.25)
    """Goal distances ahead of the person, m. They bracket the reward's optimum (1.5 m) and
    the front zone's band (1.0-2.0 m): a goal short of the zone lets the robot cut a corner
    toward where the person turns, one beyond it keeps the robot ahead while it accelerates."""
    lateral: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    """Goal offsets to the person's left, m. +-1 m at 1.5 m ahead is about +-34 degrees, just
    outside the 25-degree cone: enough to move toward a coming turn before the person takes it."""
    n_simulations: int = 256
    """Simulations per decision (the issue's real-time figure is set at 256)."""
    batch: int = 32
    """Simulations selected (with a virtual loss) and evaluated per tensor call. 32 keeps 8
    rounds of tree statistics between the evaluations of 256 simulations."""
    period_steps: int = 5
    """Control steps a goal is held in the tree (one tree level), 0.5 s: the HINN's shortest
    horizon, and long enough for the robot to move toward a goal (0.4 m at full speed)."""
    depth: int = 4
    """Tree levels: 4 x 0.5 s = 2 s looked ahead, the HINN's longest horizon (the issue asks
    for at least 2 s)."""
    replan_every: int = 2
    """Control steps between two searches: 0.2 s, the 5 Hz at which Leisiazar et al. plan.
    Between searches the chosen goal is held in the person's frame (it moves with the person)."""
    gamma: float = 0.97
    """Discount per control step (0.1 s): the tree's last step (2 s) weighs 0.54, the leaf
    rollout's last (5 s) 0.22. 0.9 scored lower in tuning (experiments/mcts/README.md)."""
    exploration: float = 0.5
    """The UCB constant ``c`` of TorchRL's ``UCBScore`` (``mean + c sqrt(N) / (1 + n)``) on
    returns per step in [-1, 1] (returns are divided by the horizon's discounted length)."""
    virtual_loss: float = 1.0
    """Per-step return a simulation in flight counts as having lost (in [0, 2]): spreads the
    simulations of one batch over the tree."""
    rollout_s: float = 3.0
    """Seconds the rollout policy drives after the tree's last level, scored as the leaf's
    value (the person forecast continues at its last velocity there). Without it, a robot
    behind or beside the person sees no plan reach the front zone within the tree's 2 s, and
    the search prefers keeping its distance to passing the person."""
    default_goal: tuple[float, float] = (1.5, 0.0)
    """Goal the rollout policy holds below an expanded leaf down to the full depth: the
    heuristic's, so a leaf is valued by what following it with the heuristic would earn."""
    lead_s: tuple[float, ...] = ()
    """Extra goals, one per entry: ``default_goal`` around the person's forecast pose this
    many seconds later (held that far ahead of the forecast at every step). Where the
    forecast turns, such a goal is where the person's front will be, not where it is: a
    plan can move toward a coming turn without the lateral goals' fixed offsets. Empty: the
    grid of ``ahead`` x ``lateral`` only."""
    widening: float | None = None
    """Progressive widening below the root (``SearchTree``'s ``widening``), None: off. A node
    after ``n`` visits may try ``1 + floor(n ** widening)`` goals: first the goal that led to
    it (held for another level), then the others nearest to that goal. Off, every node tries
    all 20 goals before any twice, and 256 simulations grow the tree 2 levels deep
    (``experiments/mcts/tree_shape.py``), whatever ``depth`` says."""
    leaf_goal: str = "default"
    """What the robot does below a path's last tree node, down to the tree's full depth:
    ``default`` (drive to ``default_goal``) or ``hold`` (keep the path's last goal; the leaf
    rollout after the tree's last level still drives to ``default_goal``). With 20 goals
    and 256 simulations the tree rarely grows past its second level (every node tries all 20
    goals before any of them is taken twice), so ``default`` values a first goal by half a
    second of it and ``hold`` by the whole tree's 2 s."""
    final: str = "best_path"
    """How the search picks the goal it sends: ``best_path`` (the first goal of the best path
    any simulation scored: the models are deterministic, so a goal is worth its best
    continuation; with 20 goals and 256 simulations each first goal's mean averages about
    12 continuations tried once each, ``experiments/mcts/tree_shape.py``) or ``visits``
    (the root's most visited goal, UCT's robust choice; the default until 2026-12-25).
    ``best_path`` gained +0.016 [+0.005, +0.026] front zone over ``visits``, paired over the
    325 episodes of five tuning suites (experiments/mcts/README.md, "The goal of the best
    path")."""
    collision_margin: float = 0.05
    """Extra distance, m, kept between the robot's body and a lidar point in the model."""
    obstacle_contact: str = "end"
    """A predicted robot-obstacle contact in the model: ``end`` (the episode ends, every later
    step scores -1) or ``penalty`` (that step scores the obstacle reward, the robot drives
    on: the real navigation stack steers around what the model's straight approach hits)."""
    zone_bonus: float = 0.0
    """Added to a predicted step's reward where the model puts the robot in the person's
    front zone (``fa_marl.envs.reward.in_front_zone``): 0 scores the env's reward alone; a
    positive weight makes the search value time in the zone, the benchmark's headline
    figure, above the reward's smooth terms."""
    time_budget_s: float | None = None
    """Wall time one search may take; when it runs out, the best action found so far is
    returned (anytime). None: no limit (the search runs all ``n_simulations``)."""
    robot_model: str = "mlp"
    """The model of the navigation stack the search plans with: ``mlp``
    (``fa_marl.algos.mcts.robot_mlp``, fitted to the stack's own steps: 0.08 m mean position
    error after 2 s against the unicycle's 0.28 m, ``experiments/mcts/train_robot_model.py``)
    or ``unicycle`` (``RobotModel``, two fitted gains). ``mlp`` gained +0.021 [+0.001,
    +0.040] front zone over ``unicycle``, paired over 125 episodes of two tuning suites
    (experiments/mcts/README.md, "A robot model learned from the navigation stack")."""
    turn_gain: float = 0.8
    """The unicycle robot model's heading gain, rad/s per rad of bearing to its aim point."""
    lead_time: float = 1.5
    """How far ahead the robot model extrapolates the moving goal to aim at it, s. Both fit to
    the navigation stack (``experiments/mcts/calibrate_robot_model.py``, v1 re-drawn with
    seed 2000): 0.24 m mean position error after 2 s, against 0.50 m aiming at the goal."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if not self.ahead or not self.lateral:
            raise ConfigError("mcts needs a non-empty goal set: ahead and lateral must list values")
        if not all(math.isfinite(t) and t > 0 for t in self.lead_s):
            raise ConfigError(f"mcts lead_s must list seconds > 0, got {self.lead_s}")
        for key in ("ahead", "lateral", "default_goal"):
            values = getattr(self, key)
            if not all(math.isfinite(v) for v in values):
                raise ConfigError(f"mcts {key} must be finite distances in m, got {values}")
        for key in ("n_simulations", "batch", "period_steps", "depth", "replan_every"):
            value = getattr(self, key)
            if int(value) != value or value < 1:
                raise ConfigError(f"mcts {key} must be an integer >= 1, got {value}")
        if not 0 < self.gamma <= 1:
            raise ConfigError(f"mcts gamma must lie in (0, 1], got {self.gamma}")
        if not (math.isfinite(self.exploration) and self.exploration >= 0):
            raise ConfigError(f"mcts exploration must be >= 0, got {self.exploration}")
        if not 0 <= self.virtual_loss <= 2:
            raise ConfigError(f"mcts virtual_loss must lie in [0, 2], got {self.virtual_loss}")
        if not (math.isfinite(self.rollout_s) and self.rollout_s >= 0):
            raise ConfigError(f"mcts rollout_s must be >= 0 s, got {self.rollout_s}")
        if self.widening is not None and not (
            math.isfinite(self.widening) and 0 < self.widening <= 1
        ):
            raise ConfigError(f"mcts widening must lie in (0, 1] or be None, got {self.widening}")
        if self.leaf_goal not in LEAF_GOALS:
            raise ConfigError(f"mcts leaf_goal must be one of {LEAF_GOALS}, got {self.leaf_goal!r}")
        if self.final not in FINAL_CHOICES:
            raise ConfigError(f"mcts final must be one of {FINAL_CHOICES}, got {self.final!r}")
        if self.obstacle_contact not in OBSTACLE_CONTACTS:
            raise ConfigError(
                f"mcts obstacle_contact must be one of {OBSTACLE_CONTACTS}, "
                f"got {self.obstacle_contact!r}"
            )
        if not (math.isfinite(self.zone_bonus) and 0 <= self.zone_bonus <= 2):
            raise ConfigError(f"mcts zone_bonus must lie in [0, 2], got {self.zone_bonus}")
        if not (math.isfinite(self.collision_margin) and self.collision_margin >= 0):
            raise ConfigError(f"mcts collision_margin must be >= 0 m, got {self.collision_margin}")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise ConfigError(f"mcts time_budget_s must be > 0 s or None, got {self.time_budget_s}")
        if self.robot_model not in ROBOT_MODELS:
            raise ConfigError(
                f"mcts robot_model must be one of {ROBOT_MODELS}, got {self.robot_model!r}"
            )
        if not (math.isfinite(self.turn_gain) and self.turn_gain > 0):
            raise ConfigError(f"mcts turn_gain must be > 0, got {self.turn_gain}")
        if not (math.isfinite(self.lead_time) and self.lead_time >= 0):
            raise ConfigError(f"mcts lead_time must be >= 0 s, got {self.lead_time}")

    @property
    def n_actions(self) -> int:
        return len(self.ahead) * len(self.lateral) + len(self.lead_s)

    def tail_steps(self, dt: float) -> int:
        """Control steps of the leaf value's rollout."""
        return int(round(self.rollout_s / dt))

    def horizon_steps(self, dt: float) -> int:
        """Control steps the search scores: the tree's levels and the leaf rollout."""
        return self.depth * self.period_steps + self.tail_steps(dt)

    def goals(self) -> list[tuple[float, float]]:
        """The goal set's offsets (A, 2): every ahead x lateral pair, then ``default_goal``
        once per ``lead_s`` entry; person frame, m."""
        grid = [(a, y) for a in self.ahead for y in self.lateral]
        return grid + [self.default_goal] * len(self.lead_s)

    def goal_leads(self, dt: float) -> list[int]:
        """Per goal of ``goals()``, how many control steps later the person's forecast pose
        it is placed around (0 for the grid)."""
        grid = len(self.ahead) * len(self.lateral)
        return [0] * grid + [int(round(t / dt)) for t in self.lead_s]

    def widening_order(self) -> np.ndarray:
        """(A, A): row ``a`` lists the goals nearest to goal ``a`` first (``a`` itself, then by
        distance in the person's frame, ties by index): the order a node reached by goal
        ``a`` widens to."""
        goals = np.asarray(self.goals(), dtype=float)
        distance = np.linalg.norm(goals[:, None] - goals[None], axis=-1)
        return np.argsort(distance, axis=1, kind="stable")

    def check_env(self, config: EnvConfig) -> None:
        """Every goal must be expressible as a goal action of ``config``."""
        reach = max(abs(v) for g in self.goals() + [self.default_goal] for v in g)
        if reach > config.goal_range:
            raise ConfigError(
                f"mcts goals reach {reach} m but the env's goal actions stop at "
                f"goal_range={config.goal_range} m"
            )

    def with_overrides(self, **overrides: Any) -> MCTSConfig:
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigError(f"unknown mcts settings {unknown}; known: {sorted(names)}")
        fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
        return dataclasses.replace(self, **fixed)
