"""The privileged oracle: the study's heuristic applied to the person's TRUE future pose.

Where the heuristic sends the robot to 1.5 m ahead of the person's current pose, the oracle
sends it to 1.5 m ahead of where the person really is ``lookahead`` seconds later. It is the
reference that any person predictor (HINN, constant velocity, ...) tries to approach: a
perfect ``lookahead``-second predictor driving the heuristic's goal rule.

How the future is known: the oracle copies the live simulator (``copy.deepcopy(env)``, pymunk
world included), and rolls the copy forward with a copy of the person policy that walks the
live episode (the evaluation hands it over with ``set_person``: the scripted person, a
learned adversary; ``ScriptedHuman`` when none was handed over) and the robot holding the
heuristic's goal action, then reads the person's pose. The live env is never touched, so the
real episode continues exactly as if no rollout had happened. If the episode ends during the
rollout, the last pose reached is used. The future is the person's true one up to the
robot's influence: in the rollout the robot follows the heuristic, in reality it follows the
oracle, and the person's walker avoids (an adversary: reacts to) the robot it sees.

Cost and the one approximation: a rollout costs ``k = round(lookahead / dt)`` env steps plus a
simulator copy. To keep a full v1 evaluation in minutes, one rollout of ``k + replan_every - 1``
steps serves ``replan_every`` consecutive steps (default 5 = 0.5 s): at the j-th step after a
rollout, the goal uses the rolled-out pose at ``j + k`` steps, which is again exactly
``lookahead`` s ahead of that step, predicted from a state j steps old. ``replan_every=1`` is
the exact (about 5x slower) variant. ``lookahead=0`` reduces to the heuristic.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from fa_marl.algos.policies import Policy, heuristic_action, register_policy
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.geometry import to_frame
from fa_marl.envs.scripted_human import ScriptedHuman

_PERSON = 1


@register_policy("oracle")
class OraclePolicy(Policy):
    """Heuristic goal (``ahead`` m ahead, ``left`` m left) around the person's true pose
    ``lookahead`` s in the future (privileged; goal mode).

    Args:
        config: env config (``robot_action="goal"``).
        lookahead: how far ahead the person's pose is taken, s (>= 0; default 1.0).
        ahead, left: the goal offset in the future person's frame, m (default: the reward's
            optimum ``best_distance`` straight ahead).
        replan_every: steps served by one rollout (>= 1; default 5, see the module doc).
    """

    action_mode = "goal"
    privileged = True

    def __init__(
        self,
        config: EnvConfig,
        lookahead: float = 1.0,
        ahead: float | None = None,
        left: float = 0.0,
        replan_every: int = 5,
    ) -> None:
        super().__init__(config)
        if not (math.isfinite(lookahead) and lookahead >= 0):
            raise ValueError(f"lookahead must be a finite number of seconds >= 0, got {lookahead}")
        if int(replan_every) != replan_every or replan_every < 1:
            raise ValueError(f"replan_every must be an integer >= 1, got {replan_every}")
        self.lookahead = float(lookahead)
        self.k = int(round(lookahead / config.dt))  #: rollout length, steps
        self.replan_every = int(replan_every)
        self.ahead = config.best_distance if ahead is None else float(ahead)
        self.left = float(left)
        self.human = ScriptedHuman(config)
        self._heuristic = heuristic_action(config, self.ahead, self.left)
        self._plan: np.ndarray | None = None  # (replan_every, 3) future person poses
        self._plan_step = -1  # env.steps when the plan was made

    def reset(self, seed: int | None = None) -> None:
        self._plan, self._plan_step = None, -1

    def set_person(self, person: Any) -> None:
        """The person policy walking the live episode (``run_episode`` hands it over after
        the resets): the rollouts walk a copy of it."""
        self.human = person

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if env is None or getattr(env, "world", None) is None:
            raise ValueError("the oracle is privileged: act() needs the live, reset env")
        if self.k == 0:
            return self._heuristic.copy()  # the future is now: exactly the heuristic
        person_now = env.world.poses()[_PERSON]
        future = self.future_pose(env)
        heading = future[2]
        c, s = math.cos(heading), math.sin(heading)
        goal_world = future[:2] + np.array(
            [self.ahead * c - self.left * s, self.ahead * s + self.left * c]
        )
        goal_person = to_frame(goal_world, person_now)
        return np.clip(goal_person / self.config.goal_range, -1.0, 1.0)

    def future_pose(self, env: Any) -> np.ndarray:
        """The person's world pose (3,) ``lookahead`` s after the env's current step."""
        j = env.steps - self._plan_step
        if self._plan is None or not 0 <= j < self.replan_every:
            self._plan = self._rollout(env)
            self._plan_step, j = env.steps, 0
        return self._plan[j]

    def _rollout(self, env: Any) -> np.ndarray:
        """Person poses at steps now + k + j, j = 0 .. replan_every - 1 (padded at the end)."""
        steps = self.k + self.replan_every - 1
        return simulated_person_future(env, steps, self._heuristic, self.human)[self.k :]


def simulated_person_future(
    env: Any, steps: int, robot_action: np.ndarray, human: Any = None
) -> np.ndarray:
    """The person's true world poses (steps + 1, 3) from now, read from a copy of the live
    env rolled forward with ``human`` walking the person and the robot holding the goal action
    ``robot_action``. ``human``: a person policy (its ``act``, on a copy, so that the live
    person's state is untouched; a privileged one reads the copied env) or a callable on
    human_0's observation; default ``ScriptedHuman``. The live env is never touched; after
    the episode's end the last pose repeats."""
    renderer = getattr(env, "_renderer", None)
    memo = {id(renderer): None} if renderer is not None else {}
    if hasattr(human, "act"):  # one copy, so that a person holding the env holds the copy
        sim, person = copy.deepcopy((env, human), memo)
        person_env = sim if getattr(person, "privileged", False) else None
        walk = lambda obs: person.act(obs, person_env)  # noqa: E731
    else:
        sim = copy.deepcopy(env, memo)  # the live env stays untouched
        walk = human or ScriptedHuman(sim.config)
    sim.render_mode = None
    # human_0's current observation (what the walker acts on this step).
    human_obs = sim.observe(HUMAN_AGENT)
    poses = [sim.world.poses()[_PERSON]]
    for _ in range(steps):
        if not sim.agents:
            break
        actions = {ROBOT_AGENT: robot_action, HUMAN_AGENT: walk(human_obs)}
        observations, *_ = sim.step(actions)
        human_obs = observations[HUMAN_AGENT]
        poses.append(sim.world.poses()[_PERSON])
    poses += [poses[-1]] * (steps + 1 - len(poses))
    return np.array(poses)
