"""A user's own policy, outside fa_marl, for the CLI's ``--policy module:Class`` tests."""

from __future__ import annotations

import numpy as np

from fa_marl.algos.policies import Policy


class StandStill(Policy):
    """Velocity mode: never moves (like ``idle``, but not registered)."""

    action_mode = "velocity"

    def act(self, observation, env=None):
        return np.zeros(2)


class GoalAhead(Policy):
    """Goal mode: a fixed goal ``ahead`` m in front of the person."""

    action_mode = "goal"

    def __init__(self, config, ahead: float = 1.5) -> None:
        super().__init__(config)
        self.ahead = ahead

    def act(self, observation, env=None):
        return np.array([self.ahead / self.config.goal_range, 0.0])
