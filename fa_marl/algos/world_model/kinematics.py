"""The geometric part of a dreamed latent, rebuilt from the one before it and the predicted
velocities instead of drawn from M's mixture.

z = [V's latent of the scan, robot_0's relative state] (``vae.latent``). Of the relative
state's 47 values, 43 follow from the previous step's and four new numbers, the measured
velocities (v, w) of robot and person at the step's end:

- the person's frame turns by dθ = w_p dt and moves by v_p dt along the heading halfway
  through the turn; a point p of the old frame is ``R(-dθ) (p - d)`` in the new one;
- the pose histories shift by one sample (``history_dt`` is the step): every older sample
  is the previous one carried into the new frame, the person's newest is the origin, the
  robot's newest its previous position moved v_r dt along its heading halfway through its
  turn (w_r dt), carried into the new frame;
- the relative heading changes by (w_r - w_p) dt; the previous action is the step's
  action, clipped to [-1, 1], as the env records it.

On the env's own observations (``tests/test_world_model_kinematics.py``, goal-mode episodes
with random goals) the person's history is rebuilt to within 0.6 mm, the robot's to within
1.5 mm on average and 1 cm where it pushes something, the relative heading to within 1e-5
of a half turn and the previous action exactly; with the newest poses given
(``newest="drawn"``) the older samples are exact (float32); integrated over 2 s, the
robot's real velocities put it within millimetres of its real position
(``experiments/world_model/robot_models.py``). M's mixture draws each of those 43 values
on its own: in a long dream they drift apart, the histories stop describing one path, and
the robot's position no longer follows its dreamed speed. With ``DreamEnv(kinematics=...)``
M's draw keeps V's latent and the four velocities, and this rebuilds the rest.

Positions are clipped to [-1, 1] as the env clips them (6 m from the person); a saturated
history point is carried on from its clipped value (the env's would be the true point's).

``UnicycleRobot`` goes one step further (goal mode): the robot's velocities are not M's draw
but what MCTS's model of the navigation stack (``fa_marl.algos.mcts.models.RobotModel``, a
unicycle pursuing the goal within the robot's limits, 0.24 m off the real stack after 2 s)
makes of the step's goal; M still dreams the person, the scan and the reward. With
``learned`` it is MCTS's learned model of the stack instead (``robot_mlp.LearnedRobotModel``,
the shipped ``robot_mlp_v1.pt``, MCTS's default: 0.08 m off after 2 s).
``dream_kinematics`` builds the one a ``WorldModelConfig.dream_kinematics`` names.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from fa_marl.algos.mcts.models import RobotModel
from fa_marl.algos.world_model.config import DREAM_KINEMATICS, DREAM_PEOPLE, DREAM_ROBOT_MODELS
from fa_marl.config import EnvConfig
from fa_marl.envs.observation import robot_layout

NEWEST = ("velocities", "drawn")  #: where the newest poses come from (``LatentKinematics``)


class LatentKinematics:
    """z_{t+1}'s histories, relative heading and previous action from z_t, the step's
    action and z_{t+1}'s velocities (latents [..., D], D = ``scan_dims`` + 47).

    Args:
        config: the env whose observation layout and limits the latents follow.
        scan_dims: the size of V's scan latent, z's first values.
        newest: ``velocities``: the newest poses (the robot's position, the person's step,
            the relative heading) follow the drawn velocities, as above; ``drawn``: they are
            M's draw (the robot's newest sample, the person's previous position in its new
            frame, the relative heading) and only the older samples are carried on (the
            frame's turn still from the person's drawn w).
    """

    def __init__(self, config: EnvConfig, scan_dims: int, newest: str = "velocities") -> None:
        if not math.isclose(config.history_dt, config.dt):
            raise ValueError(
                f"the histories must advance one sample a step: history_dt "
                f"{config.history_dt} s, dt {config.dt} s"
            )
        if newest not in NEWEST:
            raise ValueError(f"newest must be one of {NEWEST}, got {newest!r}")
        self.newest = newest
        layout = robot_layout(config)
        s = {
            name: slice(scan_dims + sl.start, scan_dims + sl.stop)
            for name, sl in layout.slices.items()
        }
        self.robot_history, self.person_history = s["robot_history"], s["person_history"]
        self.robot_velocity, self.person_velocity = s["robot_velocity"], s["person_velocity"]
        self.heading = s["relative_heading"].start
        self.previous_action = s["previous_action"]
        self.latent_size = s["lidar"].start
        self.k = config.history_len
        dt, scale = config.dt, config.position_scale
        #: metres per step at full speed, in latent units; radians per step at full turn rate
        self.robot_step = config.robot.max_speed * dt / scale
        self.person_step = config.person.max_speed * dt / scale
        self.robot_turn = config.robot.max_turn_rate * dt
        self.person_turn = config.person.max_turn_rate * dt

    def __call__(
        self, latent: torch.Tensor, next_latent: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """``next_latent`` with its geometric values rebuilt and its velocities clipped to
        [-1, 1] as the env clips them (a new tensor)."""
        if latent.shape[-1] != self.latent_size or next_latent.shape != latent.shape:
            raise ValueError(
                f"latents must be [..., {self.latent_size}] and alike, got "
                f"{tuple(latent.shape)} and {tuple(next_latent.shape)}"
            )
        k = self.k
        out = next_latent.clone()
        for velocity in (self.robot_velocity, self.person_velocity):  # the env's range
            out[..., velocity] = out[..., velocity].clamp(-1.0, 1.0)
        robot_v, robot_w = out[..., self.robot_velocity].unbind(-1)
        person_v, person_w = out[..., self.person_velocity].unbind(-1)
        turn = person_w * self.person_turn  # dθ, rad
        cos, sin = torch.cos(turn), torch.sin(turn)
        drawn = next_latent[..., self.person_history].unflatten(-1, (k, 2))
        if self.newest == "drawn":  # the old frame's origin in the new frame: o'
            origin_x, origin_y = drawn[..., -2, 0], drawn[..., -2, 1]
        else:  # o' = R(-dθ) (-d), d the person's step along its heading halfway through
            half = 0.5 * turn
            step_x = person_v * self.person_step * torch.cos(half)
            step_y = person_v * self.person_step * torch.sin(half)
            origin_x, origin_y = -(cos * step_x + sin * step_y), sin * step_x - cos * step_y

        def carry(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """Old-frame points (x, y) [..., n] in the new frame: R(-dθ) p + o'."""
            c, s = cos[..., None], sin[..., None]
            return c * x + s * y + origin_x[..., None], -s * x + c * y + origin_y[..., None]

        robot = latent[..., self.robot_history].unflatten(-1, (k, 2))
        person = latent[..., self.person_history].unflatten(-1, (k, 2))
        robot_x, robot_y = carry(robot[..., 1:, 0], robot[..., 1:, 1])
        if self.newest == "drawn":
            newest = next_latent[..., self.robot_history][..., -2:].unbind(-1)
            relative = next_latent[..., self.heading]
        else:
            heading = math.pi * latent[..., self.heading]  # the robot's, in the old frame
            mid = heading + 0.5 * robot_w * self.robot_turn
            moved_x = robot[..., -1, 0] + robot_v * self.robot_step * torch.cos(mid)
            moved_y = robot[..., -1, 1] + robot_v * self.robot_step * torch.sin(mid)
            newest = carry(moved_x[..., None], moved_y[..., None])
            newest = newest[0][..., 0], newest[1][..., 0]
            relative = latent[..., self.heading] + (robot_w * self.robot_turn - turn) / math.pi
        robot_x = torch.cat([robot_x, newest[0][..., None]], -1)
        robot_y = torch.cat([robot_y, newest[1][..., None]], -1)
        person_x, person_y = carry(person[..., 1:, 0], person[..., 1:, 1])
        zero = torch.zeros_like(person_x[..., :1])
        person_x, person_y = torch.cat([person_x, zero], -1), torch.cat([person_y, zero], -1)

        out[..., self.robot_history] = torch.stack([robot_x, robot_y], -1).flatten(-2).clamp(-1, 1)
        out[..., self.person_history] = (
            torch.stack([person_x, person_y], -1).flatten(-2).clamp(-1, 1)
        )
        out[..., self.heading] = torch.remainder(relative + 1.0, 2.0) - 1.0
        out[..., self.previous_action] = action.clamp(-1.0, 1.0)
        return out


class UnicycleRobot:
    """``LatentKinematics`` (newest poses from the velocities) with the robot's velocities
    in z_{t+1} replaced by a model of the navigation stack stepping toward the step's goal
    (goal mode: the action times ``goal_range`` m, in the person's frame, riding with the
    person during the step): ``RobotModel``'s unicycle, or ``model`` (any object with its
    ``step(state, goal, goal_next)``, e.g. ``LearnedRobotModel`` without obstacle sectors).
    Obstacles are not modelled (the stack steers around them).

    ``person``: ``drawn``, the person's velocities are M's draw; ``constant``, they stay
    those of z_t (a dream from a start walks the person on at its start's speed and turn
    rate): not learned, a diagnostic of how much of the dream's ranking M's person costs.
    """

    def __init__(
        self, config: EnvConfig, scan_dims: int, model=None, person: str = "drawn"
    ) -> None:
        if config.robot_action != "goal":
            raise ValueError(
                f"the unicycle robot drives to goals: robot_action must be 'goal', got "
                f"{config.robot_action!r}"
            )
        self.config = config
        self.kinematics = LatentKinematics(config, scan_dims, newest="velocities")
        self.latent_size = self.kinematics.latent_size
        if getattr(model, "n_sectors", 0):
            raise ValueError(
                "the dream has no obstacle points: its robot model must not read obstacle "
                f"sectors, this one reads {model.n_sectors}"
            )
        self.model = RobotModel(config) if model is None else model
        if person not in DREAM_PEOPLE:
            raise ValueError(f"the dream's person must be one of {DREAM_PEOPLE}, got {person!r}")
        self.person = person

    def __call__(
        self, latent: torch.Tensor, next_latent: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """As ``LatentKinematics``, for latents [B, D] and actions [B, 2]."""
        cfg, kin = self.config, self.kinematics
        if latent.ndim != 2 or latent.shape[-1] != self.latent_size:
            raise ValueError(f"latents must be [B, {self.latent_size}], got {tuple(latent.shape)}")
        if self.person == "constant":
            next_latent = next_latent.clone()
            next_latent[:, kin.person_velocity] = latent[:, kin.person_velocity]
        z = latent.detach().double().numpy()
        newest, velocity = kin.robot_history.stop - 2, kin.robot_velocity.start
        state = np.stack(  # the robot in the old person frame: x, y (m), heading, v, w
            [
                z[:, newest] * cfg.position_scale,
                z[:, newest + 1] * cfg.position_scale,
                z[:, kin.heading] * math.pi,
                z[:, velocity] * cfg.robot.max_speed,
                z[:, velocity + 1] * cfg.robot.max_turn_rate,
            ],
            1,
        )
        goal = np.clip(action.detach().double().numpy(), -1.0, 1.0) * cfg.goal_range
        person = np.clip(next_latent[:, kin.person_velocity].detach().double().numpy(), -1, 1)
        turn = person[:, 1] * cfg.person.max_turn_rate * cfg.dt
        step = person[:, 0] * cfg.person.max_speed * cfg.dt
        c, s = np.cos(turn), np.sin(turn)
        goal_next = np.stack(  # the goal where the person's step takes it: d + R(dθ) goal
            [
                step * np.cos(0.5 * turn) + c * goal[:, 0] - s * goal[:, 1],
                step * np.sin(0.5 * turn) + s * goal[:, 0] + c * goal[:, 1],
            ],
            1,
        )
        self.model.step(state, goal, goal_next)
        drawn = next_latent.clone()
        drawn[:, velocity] = torch.as_tensor(state[:, 3] / cfg.robot.max_speed)
        drawn[:, velocity + 1] = torch.as_tensor(state[:, 4] / cfg.robot.max_turn_rate)
        return kin(latent, drawn, action)


def dream_kinematics(
    name: str, config: EnvConfig, scan_dims: int, person: str = "drawn"
) -> LatentKinematics | UnicycleRobot | None:
    """The dream's geometry that ``name`` (one of ``DREAM_KINEMATICS``) names, with the
    person ``person`` (``DREAM_PEOPLE``; other than ``drawn`` only with a robot model:
    ``unicycle`` or ``learned``); None for ``off``."""
    if name not in DREAM_KINEMATICS:
        raise ValueError(f"dream kinematics must be one of {DREAM_KINEMATICS}, got {name!r}")
    if person != "drawn" and name not in DREAM_ROBOT_MODELS:
        raise ValueError(
            f"the dream's person {person!r} needs dream kinematics 'unicycle' or 'learned', "
            f"got {name!r}"
        )
    if name == "off":
        return None
    if name == "unicycle":
        return UnicycleRobot(config, scan_dims, person=person)
    if name == "learned":
        from fa_marl.algos.mcts.robot_mlp import load_robot_mlp

        return UnicycleRobot(config, scan_dims, load_robot_mlp(config), person=person)
    return LatentKinematics(config, scan_dims, newest=name)
