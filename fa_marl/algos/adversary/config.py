"""The adversary's PPO hyperparameters: one dataclass, every default stated.

PPO (Schulman et al. 2017) from TorchRL's parts, with the usual continuous-control defaults
(Schulman et al.; TorchRL's ``sota-implementations/ppo``; CleanRL's
``ppo_continuous_action``): GAE(0.99, 0.95), ratio clip 0.2, Adam 3e-4, 64x64 tanh networks;
scaled where this task or this machine asks for it, as each field says.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from fa_marl.algos.adversary.reward import AdversaryReward
from fa_marl.config import ConfigError, EnvConfig, require_non_negative, require_positive
from fa_marl.evaluation.suite import check_training_suite

#: the training world: TD3's randomised scenarios (0-12 obstacles, a moving one), and no end
#: when the robot is lost, so that shaking it off does not also cut the episode (and the
#: person's route progress) short
TRAIN_OVERRIDES = {
    "scenario.n_obstacles": [0, 12],
    "scenario.n_moving_obstacles": 1,
    "terminate_on_lost": False,
}


#: ``AdversaryConfig.face``
FACES = ("single", "multi", "pettingzoo")


@dataclass(frozen=True)
class AdversaryConfig:
    """Everything an adversary run depends on (recorded in the run folder's config.json)."""

    seed: int = 0
    """Seeds torch and the training scenario stream."""
    face: str = "single"
    """The env and layout trained on. ``single``: ``AdversaryTorchRLEnv``, human_0 as one
    single-agent TorchRL env with the robot inside. ``multi``: TorchRL's multi-agent layout
    (groups ``robot`` and ``human``, ``BatchedMultiAgentTorchRLEnv``) with the robot as a
    fixed policy module and ``AdversaryRewardTransform`` (``fa_marl.algos.adversary.marl``).
    ``pettingzoo``: the same on TorchRL's ``PettingZooWrapper`` over N ``parallel_env``
    envs in a ``SerialEnv``."""
    centralised_critic: bool = True
    """Multi-agent faces: MAPPO's critic on both groups' observations (True) or IPPO's on
    the person's own (False). The single face's critic reads the person's observation."""
    residual: bool = True
    """The person's action is a correction added to the scripted person's
    (``AdversaryTorchRLEnv``): measured, PPO from scratch walked no route in 16-48k frames
    (0 of 10 on ``smoke``), so the adversary starts from the scripted walker."""
    frames: int = 480_000
    """Person steps to train for (all envs together): 30 evaluation intervals. With the
    default reward the ``smoke`` front zone still fell slowly at 480k (0.39 at 192k, 0.34 at
    464k, the shipped checkpoint; about 15 min on two shared cores)."""
    num_envs: int = 16
    """Envs stepped together (``AdversaryTorchRLEnv``): the collector's frames/s grows about
    5x from 1 to 16 (``fa-marl bench --only collection``)."""
    frames_per_batch: int = 1600
    """Frames per PPO iteration: 100 steps (10 s) of each of the 16 envs."""
    epochs: int = 4
    """Passes over each batch (TorchRL's sota PPO: 10; 4 here, CleanRL's Atari value, to keep
    the updates' share of two cores small)."""
    minibatch_size: int = 400
    """Samples per gradient step (4 per epoch)."""
    learning_rate: float = 3e-4
    """Adam step size (Schulman et al.; TorchRL's sota PPO)."""
    gamma: float = 0.99
    """Discount per 0.1 s step (a 10 s horizon)."""
    lmbda: float = 0.95
    """GAE's lambda (Schulman et al. 2016)."""
    clip_epsilon: float = 0.2
    """PPO's ratio clip (Schulman et al.)."""
    entropy_coeff: float = 0.0
    """Entropy bonus (0: TorchRL's and CleanRL's continuous-control default)."""
    critic_coeff: float = 0.5
    """Weight of the value loss (CleanRL: 0.5)."""
    max_grad_norm: float = 0.5
    """Gradient clip (CleanRL: 0.5); finite and > 0 (torch reads an infinite norm as no clip;
    a large value does the same here)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layers of the actor and of the critic (Schulman et al.: 64x64, tanh)."""
    eval_interval: int = 16_000
    """Frames between evaluations and checkpoints (a multiple of ``frames_per_batch``)."""
    eval_suite: str = "smoke"
    """The person is evaluated against the heuristic robot on this suite (never ``v1``)."""
    eval_episodes: int | None = None
    """Evaluate only the first N episodes of ``eval_suite`` (tests); None: all."""
    eval_overrides: dict[str, Any] = field(default_factory=lambda: {"terminate_on_lost": False})
    """Env overrides of the evaluation episodes: no end when the robot is lost, so that an
    episode runs until the person's route ends or time runs out and ``completion`` is the
    person's (tests also shorten them)."""
    reward: dict[str, float] = field(default_factory=lambda: dataclasses.asdict(AdversaryReward()))
    """``AdversaryReward`` weights."""
    train_overrides: dict[str, Any] = field(default_factory=lambda: dict(TRAIN_OVERRIDES))
    """Env overrides of the training episodes (``TRAIN_OVERRIDES``)."""
    robot: str = "heuristic"
    """The fixed robot policy the person trains and is evaluated against (goal mode):
    ``heuristic`` (round 1) or a learned robot with ``act_batch`` (``td3``, ``td3-robust``:
    the later rounds of ``fa-marl train adversary --robot``)."""
    robot_checkpoint: str | None = None
    """That robot's checkpoint (None: its shipped one)."""
    threads: int = 1
    """torch intra-op threads (the envs share the process)."""

    def __post_init__(self) -> None:
        for name in (
            "frames",
            "num_envs",
            "frames_per_batch",
            "epochs",
            "minibatch_size",
            "threads",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.frames_per_batch % self.num_envs:
            raise ConfigError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs "
                f"({self.num_envs})"
            )
        if self.frames_per_batch % self.minibatch_size:
            raise ConfigError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of "
                f"minibatch_size ({self.minibatch_size})"
            )
        if self.eval_interval < 1 or self.eval_interval % self.frames_per_batch:
            raise ConfigError(
                f"eval_interval ({self.eval_interval}) must be a positive multiple of "
                f"frames_per_batch ({self.frames_per_batch})"
            )
        if not (0 <= self.gamma <= 1 and 0 <= self.lmbda <= 1):
            raise ConfigError(
                f"gamma and lmbda must lie in [0, 1], got gamma={self.gamma}, lmbda={self.lmbda}"
            )
        require_positive(self, "learning_rate", "clip_epsilon", "max_grad_norm")
        require_non_negative(self, "entropy_coeff", "critic_coeff")
        if not all(h >= 1 for h in self.hidden_sizes):
            raise ConfigError(f"hidden_sizes must be positive, got {self.hidden_sizes}")
        if self.face not in FACES:
            raise ConfigError(f"face must be one of {FACES}, got {self.face!r}")
        if self.robot_checkpoint is not None and self.robot == "heuristic":
            raise ConfigError("robot_checkpoint needs a learned robot (robot='heuristic')")
        check_training_suite(self.eval_suite, self.eval_episodes)
        self.reward_terms()
        self.env_config()

    def robot_policy(self) -> Any:
        """The robot policy (``robot``, ``robot_checkpoint``), built for ``env_config()``;
        a robot policy without ``act_batch`` or for another action mode is refused."""
        from fa_marl.algos.adversary.env import HeuristicRobot
        from fa_marl.algos.policies import make_policy, policy_names

        config = self.env_config()
        if self.robot == "heuristic":
            return HeuristicRobot(config)
        if self.robot not in policy_names():
            raise ConfigError(f"unknown robot policy {self.robot!r}; known: {policy_names()}")
        kwargs = {} if self.robot_checkpoint is None else {"checkpoint": self.robot_checkpoint}
        try:
            robot = make_policy(self.robot, config, **kwargs)
        except ValueError as err:  # e.g. a policy for the other action mode
            raise ConfigError(f"robot policy {self.robot!r}: {err}") from None
        if not hasattr(robot, "act_batch"):
            raise ConfigError(
                f"robot policy {self.robot!r} cannot act for N envs at once (no act_batch): "
                "use heuristic, td3 or td3-robust"
            )
        return robot

    def reward_terms(self) -> AdversaryReward:
        try:
            return AdversaryReward(**self.reward)
        except TypeError as err:
            raise ConfigError(f"reward: {err}") from None

    def env_config(self) -> EnvConfig:
        """The training env: the heuristic robot's goal mode, with ``train_overrides``."""
        return EnvConfig(robot_action="goal").with_overrides(dict(self.train_overrides))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["hidden_sizes"] = list(self.hidden_sizes)
        return data
