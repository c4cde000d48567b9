"""A rule tried against the adversary: the heuristic's goal turned within the front cone.

The adversarial person shakes the heuristic off by turning (its |turn rate| reaches its
1 rad/s limit; the heuristic robot's mean bearing error against it is about 59 degrees,
against a 25-degree cone). Two guesses at a better goal, both 1.5 m from the person and
turned by a ``lean`` of at most ``max_lean_deg`` from its heading, so that a robot that
reaches the goal is inside the cone:

- toward the person's mean direction of travel over the last ``window_s`` s (``gain`` x the
  angle between that direction and the heading): a person that wiggles about its route's
  direction comes back to the robot;
- ahead of the person's turn (``anticipate_s`` x its turn rate): where the heading will be.

The person's track is dead-reckoned from robot_0's own observation (the measured person
speed and turn rate, integrated every control step), so the rule reads nothing privileged.
Run as any policy, e.g.

    fa-marl eval --policy experiments.adversary.lean_goal:LeanGoal --person adversary \
        --suite v1 --seed 500 --policy-arg window_s=5

(from the repository root). The outcome on v1 re-drawn with seed 500 against `adversary` is
in the README ("A learned adversarial person", after "The robust robot"): no gain.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fa_marl.algos.policies import Policy, heuristic_action
from fa_marl.config import EnvConfig
from fa_marl.envs.geometry import wrap_angle
from fa_marl.envs.observation import robot_layout

MIN_TRAVEL = 0.2
"""m: below this displacement over the window the direction of travel is not used."""


class LeanGoal(Policy):
    """The goal ``ahead`` m from the person, turned by the lean (see the module docstring)."""

    action_mode = "goal"

    def __init__(
        self,
        config: EnvConfig,
        window_s: float = 3.0,
        max_lean_deg: float = 15.0,
        gain: float = 1.0,
        anticipate_s: float = 0.0,
        ahead: float | None = None,
    ) -> None:
        super().__init__(config)
        self.window = max(1, round(window_s / config.dt))
        self.max_lean = math.radians(max_lean_deg)
        self.gain, self.anticipate = gain, anticipate_s
        self.ahead = config.best_distance if ahead is None else ahead
        self.velocity = robot_layout(config).slices["person_velocity"]
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.heading = 0.0  #: the person's dead-reckoned heading, rad, in the episode's frame
        self.track: list[np.ndarray] = []  #: its dead-reckoned positions, m, oldest first

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        limits, dt = self.config.person, self.config.dt
        speed = float(observation[self.velocity][0]) * limits.max_speed
        turn_rate = float(observation[self.velocity][1]) * limits.max_turn_rate
        position = np.zeros(2)
        if self.track:
            self.heading += turn_rate * dt
            step = speed * dt * np.array([math.cos(self.heading), math.sin(self.heading)])
            position = self.track[-1] + step
        self.track.append(position)
        del self.track[: -self.window - 1]
        lean = turn_rate * self.anticipate
        travel = self.track[-1] - self.track[0]
        if np.hypot(*travel) > MIN_TRAVEL:
            lean += self.gain * wrap_angle(math.atan2(travel[1], travel[0]) - self.heading)
        lean = float(np.clip(lean, -self.max_lean, self.max_lean))
        return heuristic_action(
            self.config, self.ahead * math.cos(lean), self.ahead * math.sin(lean)
        )
