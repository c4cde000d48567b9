"""human_0's adversarial reward: shake the robot off, but walk like a pedestrian.

Per control step (``dt`` = 0.1 s), for arrays of any shape (one entry per env or step)::

    r = - follow_weight * r_robot                     the robot's own follow-ahead reward
        + progress_weight * progress / (cruise * dt)  route progress, 1 per step at cruise
        - obstacle_penalty * person_obstacle_contact
        - contact_penalty * robot_person_contact
        - turn_change_weight * |w_t - w_(t-1)| / (max_turn_accel * dt)
        - speed_change_weight * |v_t - v_(t-1)| / (max_accel * dt)
        - incomplete_penalty * (episode ended with the route unfinished)

so each shaping term is 1 at its natural scale: a step at cruise speed, a turn-rate (speed)
change at the person's whole per-step acceleration limit. The physical limits stay the
person's (``EnvConfig.person``); nothing here lets it walk faster or turn harder.

Defaults, chosen by measurement (training runs scored on ``smoke``, the choice on v1
re-drawn with ``--seed 1000``; never on v1 itself):

- ``progress_weight`` 0.5 with ``incomplete_penalty`` 5 (a first guess, PPO from scratch):
  the heuristic's ``smoke`` front zone fell from 0.9 to 0.02 because the person did not
  walk at all (0 of 10 routes): shaking the robot off paid more than walking. An
  unfinished route now costs 50, about as much as 25 s of a perfectly followed robot.
- ``progress_weight`` 2.0 (the residual person, 192k frames): a plateau at 0.42-0.47 on
  ``smoke``; walking dominated.
- ``progress_weight`` 1.0, 480k frames (the default): on v1@seed1000 the heuristic's front
  zone 0.689 -> 0.332, routes completed 91.3%, person-obstacle contact 1.3% of episodes.
- ``progress_weight`` 0.5, 480k frames: front zone 0.188 there, but only 85.3% of routes
  completed and obstacle contact in 9.3% of episodes: no longer a plausible pedestrian.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fa_marl.config import ConfigError, EnvConfig


@dataclass(frozen=True)
class AdversaryReward:
    """Weights of the adversarial person's reward terms (see the module docstring)."""

    follow_weight: float = 1.0  #: times the negated robot reward (in [-1, 1] per step)
    progress_weight: float = 1.0  #: per step walked at cruise speed along the route
    obstacle_penalty: float = 1.0  #: per step the person touches an obstacle or wall
    contact_penalty: float = 1.0  #: per step the person and the robot touch
    turn_change_weight: float = 0.1  #: per turn-rate change of one step's full turn accel
    speed_change_weight: float = 0.1  #: per speed change of one step's full accel
    incomplete_penalty: float = 50.0  #: once, at an episode end with the route unfinished

    def __post_init__(self) -> None:
        negative = [name for name, value in asdict(self).items() if not value >= 0]
        if negative:
            raise ConfigError(f"adversary reward weights must be >= 0 (and not NaN): {negative}")

    def __call__(
        self,
        config: EnvConfig,
        robot_reward,
        progress_m,
        person_obstacle_contact,
        robot_person_contact,
        speed_change,
        turn_change,
        route_unfinished_at_end,
    ) -> np.ndarray:
        """The per-step reward (float array, broadcast shape of the inputs).

        robot_reward: robot_0's reward this step; progress_m: metres of route progress this
        step (human_0's env reward); contacts and ``route_unfinished_at_end``: bools;
        speed_change, turn_change: the person's measured v and w minus last step's (m/s,
        rad/s).
        """
        person = config.person
        cruise = min(config.scenario.person_speed, person.max_speed)
        return (
            -self.follow_weight * np.asarray(robot_reward, float)
            + self.progress_weight * np.asarray(progress_m, float) / (cruise * config.dt)
            - self.obstacle_penalty * np.asarray(person_obstacle_contact, float)
            - self.contact_penalty * np.asarray(robot_person_contact, float)
            - self.turn_change_weight * np.abs(turn_change) / (person.max_turn_accel * config.dt)
            - self.speed_change_weight * np.abs(speed_change) / (person.max_accel * config.dt)
            - self.incomplete_penalty * np.asarray(route_unfinished_at_end, float)
        )
