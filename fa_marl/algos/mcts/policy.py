"""The MCTS policies: plan robot_0's goal by searching over goal sequences with a model.

Every ``replan_every`` control steps the policy forecasts the person over the search horizon,
builds a ``Rollout`` (robot model, obstacles, reward) and runs a UCT search
(``fa_marl.algos.mcts.tree``) over sequences of goals from the goal set, one goal per
``period_steps``; it sends the first goal of the best path simulated (``final="best_path"``;
``visits``: the most visited first goal) and holds it in the person's frame until the next
search. A search that runs out of its time budget (``time_budget_s``) sends the best goal so
far by that choice, or the heuristic's goal if not one simulation finished (anytime).

Five built-in variants differ only in the person model (``fa_marl.algos.mcts.models``):

* ``mcts``: the track model, a learned forecast from the person's tracked poses over the
  last 15 s (``fa_marl.algos.mcts.track``; it reads no scan);
* ``mcts-reactive``: a track model that also reads the robot's own poses over those 15 s,
  trained on the scripted person's walks and the learned adversary's
  (``track_robot_v1.pt``): for a person who reacts to the robot;
* ``mcts-hinn``: the HINN, fed the person's features with its scan rebuilt from the robot's
  own lidar points (``scan="person"`` reads the person's own, privileged, scan instead);
* ``mcts-cv``: a constant-velocity person;
* ``mcts-oracle``: the simulator's true future of the person, and the true obstacles
  (privileged: the upper bound of this search with this robot model).

What the policies read from the live env (``privileged = True`` in the API's sense): robot_0's
own pose, command and lidar (odometry and sensing a robot has), the person's tracked pose,
history and velocity (robot_0's observation holds these too, in the person's frame), and,
for ``mcts-oracle`` only, a copy of the simulator. ``mcts``, ``mcts-hinn`` and ``mcts-cv``
never read the person's scan, the route or the obstacle map.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.algos.checkpointed import display_path
from fa_marl.algos.mcts.config import MCTSConfig
from fa_marl.algos.mcts.models import (
    PERSON_MODELS,
    PersonForecaster,
    RobotModel,
    Rollout,
    robot_obstacles,
    stack_points,
)
from fa_marl.algos.mcts.tree import SearchResult, SearchTree
from fa_marl.algos.policies import Policy, heuristic_action, register_policy
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs.geometry import to_frame
from fa_marl.envs.world import PERSON, ROBOT


@register_policy("mcts")
class MCTSPolicy(Policy):
    """UCT search over goal sequences in the person's frame, planned with a person model, a
    model of the navigation stack and the robot's lidar (see ``fa_marl.algos.mcts``).

    Args:
        config: env config (``robot_action="goal"``).
        person_model: ``track`` (default for ``mcts``), ``hinn``, ``cv`` or ``oracle``.
        scan: the HINN's lidar input: ``robot`` (rebuilt from robot_0's lidar, default) or
            ``person`` (the person's own scan, privileged).
        checkpoint: the person model's checkpoint: the HINN's (default: the shipped
            ``hinn_v1.pt``) or the track model's (default: the shipped ``track_v1.pt``;
            ``mcts-reactive``'s: ``track_robot_v1.pt``).
        n_simulations, batch, depth, period_steps, replan_every, gamma, exploration,
        virtual_loss, rollout_s, lead_s, widening, leaf_goal, final, collision_margin,
            obstacle_contact, zone_bonus, time_budget_s, robot_model, turn_gain, lead_time:
            the search settings, see
            ``MCTSConfig`` (defaults there).
        robot_checkpoint: the ``mlp`` robot model's checkpoint (default: the shipped
            ``robot_mlp_v1.pt``).
        ahead, lateral: the goal set's distances ahead of and offsets left of the person, m.
        log_search: a folder; every search's root statistics are appended to
            ``search-<episode seed>.jsonl`` there (default: not logged).
    """

    action_mode = "goal"
    privileged = True
    default_person_model = "track"
    default_track_model: str | None = None
    """The track model's checkpoint file in ``fa_marl/checkpoints`` (None: ``track_v1.pt``)."""

    def __init__(
        self,
        config: EnvConfig,
        person_model: str | None = None,
        scan: str = "robot",
        checkpoint: str | None = None,
        n_simulations: int | None = None,
        batch: int | None = None,
        depth: int | None = None,
        period_steps: int | None = None,
        replan_every: int | None = None,
        gamma: float | None = None,
        exploration: float | None = None,
        virtual_loss: float | None = None,
        rollout_s: float | None = None,
        lead_s: list | None = None,
        widening: float | None = None,
        leaf_goal: str | None = None,
        final: str | None = None,
        collision_margin: float | None = None,
        obstacle_contact: str | None = None,
        zone_bonus: float | None = None,
        time_budget_s: float | None = None,
        robot_model: str | None = None,
        robot_checkpoint: str | None = None,
        turn_gain: float | None = None,
        lead_time: float | None = None,
        ahead: list | None = None,
        lateral: list | None = None,
        log_search: str | None = None,
    ) -> None:
        super().__init__(config)
        settings = {
            key: value
            for key, value in (
                ("n_simulations", n_simulations),
                ("batch", batch),
                ("depth", depth),
                ("period_steps", period_steps),
                ("replan_every", replan_every),
                ("gamma", gamma),
                ("exploration", exploration),
                ("virtual_loss", virtual_loss),
                ("rollout_s", rollout_s),
                ("lead_s", lead_s),
                ("widening", widening),
                ("leaf_goal", leaf_goal),
                ("final", final),
                ("collision_margin", collision_margin),
                ("obstacle_contact", obstacle_contact),
                ("zone_bonus", zone_bonus),
                ("time_budget_s", time_budget_s),
                ("robot_model", robot_model),
                ("turn_gain", turn_gain),
                ("lead_time", lead_time),
                ("ahead", ahead),
                ("lateral", lateral),
            )
            if value is not None
        }
        self.settings = MCTSConfig().with_overrides(**settings)
        self.settings.check_env(config)
        kind = person_model or self.default_person_model
        if kind not in PERSON_MODELS:
            raise ConfigError(f"person_model must be one of {PERSON_MODELS}, got {kind!r}")
        hinn = track_model = None
        if kind == "hinn":
            from fa_marl.algos.hinn_policy import HinnPolicy

            hinn = HinnPolicy(config, checkpoint=checkpoint)  # verified load, clear errors
        elif kind == "track":
            from fa_marl.algos.mcts.track_train import DEFAULT_CHECKPOINT, load_track_model

            if checkpoint is None and self.default_track_model is not None:
                checkpoint = str(DEFAULT_CHECKPOINT.parent / self.default_track_model)
            track_model = load_track_model(checkpoint)
            self.track_checkpoint = display_path(Path(checkpoint or DEFAULT_CHECKPOINT))
        elif checkpoint is not None:
            raise ConfigError(f"checkpoint is a person model's; person_model={kind!r} takes none")
        self.hinn = hinn
        self.forecaster = PersonForecaster(kind, config, hinn, scan, track_model)
        if self.settings.robot_model == "mlp":
            from fa_marl.algos.mcts.robot_mlp import DEFAULT_CHECKPOINT, load_robot_mlp

            self.robot_model = load_robot_mlp(config, robot_checkpoint)
            self.robot_checkpoint = display_path(Path(robot_checkpoint or DEFAULT_CHECKPOINT))
        elif robot_checkpoint is not None:
            raise ConfigError(
                "robot_checkpoint is the mlp robot model's; robot_model=unicycle takes none"
            )
        else:
            self.robot_model = RobotModel(config, self.settings.turn_gain, self.settings.lead_time)
            self.robot_checkpoint = None
        s = self.settings
        self.goal_offsets = np.array(s.goals() + [s.default_goal], dtype=float)
        self.goal_leads = np.array(s.goal_leads(config.dt) + [0])
        self.tree = SearchTree(
            s.n_actions,
            s.depth,
            s.period_steps,
            s.gamma,
            s.exploration,
            s.virtual_loss,
            max_nodes=s.n_simulations + 1,
            tail=s.tail_steps(config.dt),
            widening=s.widening,
            child_order=s.widening_order() if s.widening is not None else None,
            final=s.final,
        )
        self.log_dir = Path(log_search) if log_search else None
        self.last_search: dict[str, Any] | None = None  #: the latest search's diagnostics
        self._action = heuristic_action(config, *s.default_goal)
        self._seed: int | None = None
        self._steps = 0

    def reset(self, seed: int | None = None) -> None:
        self._action = heuristic_action(self.config, *self.settings.default_goal)
        self._seed, self._steps = seed, 0
        self.last_search = None
        self.forecaster.reset()

    def set_person(self, person: Any) -> None:
        """The person policy walking the live episode (``run_episode`` hands it over after
        the resets): the ``oracle`` person model rolls a copy of it; the others ignore it."""
        self.forecaster.person = person

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "person_model": self.forecaster.kind,
            "scan": self.forecaster.scan if self.forecaster.kind == "hinn" else None,
            "settings": {
                k: list(v) if isinstance(v, tuple) else v for k, v in vars(self.settings).items()
            },
        }
        if self.hinn is not None:
            out["hinn"] = self.hinn.describe()
        if self.robot_checkpoint is not None:
            out["robot_checkpoint"] = self.robot_checkpoint
        if self.forecaster.track_model is not None:
            spec = self.forecaster.track_model.spec.to_dict()
            out["track_model"] = {"checkpoint": self.track_checkpoint, "spec": spec}
        return out

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if env is None or getattr(env, "world", None) is None:
            raise ValueError(
                "the mcts policies plan from the live, reset env (the robot's pose and lidar, "
                "the person's tracked pose): act() needs it"
            )
        self.forecaster.observe(env)
        if self._steps % self.settings.replan_every == 0:
            result = self.search(env)
            # Out of time before one simulation finished (anytime): the heuristic's goal.
            chosen = result.action if result.simulations else -1
            goal = self.goal_offsets[chosen]
            if self.goal_leads[chosen]:  # around the forecast's later pose: now's offset
                goal = to_frame(self.last_search["goals_world"][chosen], env.world.poses()[PERSON])
            self._action = np.clip(goal / self.config.goal_range, -1.0, 1.0)
        self._steps += 1
        return self._action.copy()

    def search(self, env: Any) -> SearchResult:
        """One search from the env's current state; records ``last_search``."""
        s = self.settings
        start = time.perf_counter()
        forecast = self.forecaster(env, s.horizon_steps(self.config.dt))
        robot_state = np.concatenate((env.world.poses()[ROBOT], env.world.command[ROBOT]))
        obstacles = robot_obstacles(env, ground_truth=self.forecaster.kind == "oracle")
        rollout = Rollout(
            self.config,
            robot_state,
            forecast,
            obstacles,
            self.goal_offsets,
            s.period_steps,
            self.robot_model,
            s.collision_margin,
            s.obstacle_contact,
            s.zone_bonus,
            s.leaf_goal,
            self.goal_leads,
            stack_points(env) if self.robot_model.n_sectors else None,
        )
        self.tree.reset()
        budget = s.time_budget_s
        if budget is not None:  # the forecast's time counts against it
            budget = max(budget - (time.perf_counter() - start), 0.0)
        result = self.tree.search(rollout.evaluate, s.n_simulations, s.batch, budget)
        self.last_search = {
            "step": int(env.steps),
            "goals_world": rollout.goal_world[0, :-1],  # (A, 2): the goal set now
            "visits": result.visits,
            "values": result.values,
            "best_returns": result.best_returns,
            "chosen": result.action,
            "simulations": result.simulations,
            "elapsed_s": time.perf_counter() - start,
            "forecast": forecast,
        }
        if self.log_dir is not None:
            self._log(self.last_search)
        return result

    def render_candidates(self) -> np.ndarray | None:
        """(A, 3) world x, y and a shade in [0, 1] of the latest search, for the renderer: the
        value the goal was chosen by (its best path's return under ``final="best_path"``,
        its mean return under ``visits``), scaled over the visited goals; unvisited 0."""
        last = self.last_search
        if last is None:
            return None
        key = "best_returns" if self.settings.final == "best_path" else "values"
        values = np.asarray(last[key], float)
        visited = np.isfinite(values)
        shade = np.zeros(len(values))
        if visited.any():
            lo, hi = values[visited].min(), values[visited].max()
            shade[visited] = (values[visited] - lo) / (hi - lo) if hi > lo else 1.0
        return np.column_stack((last["goals_world"], shade))

    def _log(self, record: dict[str, Any]) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        path = self.log_dir / f"search-{self._seed}.jsonl"
        row = {
            "step": record["step"],
            "chosen": record["chosen"],
            "goal_person": self.goal_offsets[record["chosen"]].tolist(),
            "visits": record["visits"].astype(int).tolist(),
            "values": _rounded(record["values"]),
            "best_returns": _rounded(record["best_returns"]),
            "simulations": record["simulations"],
            "elapsed_s": round(record["elapsed_s"], 5),
        }
        with path.open("a") as f:
            f.write(json.dumps(row) + "\n")


def _rounded(values) -> list[float | None]:
    """Per goal a value to 5 decimals for the search log, None where never tried (NaN)."""
    return [None if not math.isfinite(v) else round(float(v), 5) for v in values]


@register_policy("mcts-reactive")
class MCTSReactivePolicy(MCTSPolicy):
    """``mcts`` with the track model that also reads the robot's own poses
    (``track_robot_v1.pt``, ``TrackSpec.robot_history``), trained on scripted and
    adversarial walks: the forecast of a person who reacts to where the robot is."""

    default_track_model = "track_robot_v1.pt"


@register_policy("mcts-hinn")
class MCTSHinnPolicy(MCTSPolicy):
    """``mcts`` with the HINN as the person model (0.5 s of history, the person's scan rebuilt
    from the robot's lidar)."""

    default_person_model = "hinn"


@register_policy("mcts-cv")
class MCTSConstantVelocityPolicy(MCTSPolicy):
    """``mcts`` with a constant-velocity person model (no learned model)."""

    default_person_model = "cv"


@register_policy("mcts-oracle")
class MCTSOraclePolicy(MCTSPolicy):
    """``mcts`` with the simulator's true future of the person and the true obstacles
    (privileged): the upper bound of the search with its robot model."""

    default_person_model = "oracle"
