"""The World Model's hyperparameters (V, M, C and the data rounds): one dataclass.

The defaults follow Ha and Schmidhuber, "Recurrent World Models Facilitate Policy Evolution"
(NeurIPS 2018) and their CarRacing code where the task allows; each field says where it
departs and why. Sizes are in elements, times in env steps (0.1 s each) unless stated.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fa_marl.algos.td3.config import TRAIN_SCENARIO
from fa_marl.config import (
    ROBOT_ACTION_MODES,
    ConfigError,
    EnvConfig,
    goal_box_bounds,
    require_non_negative,
    require_positive,
)
from fa_marl.evaluation.suite import check_training_suite

#: the data-collection behaviours: uniformly random goals held for ``random_hold_steps``,
#: the heuristic's goal plus Gaussian noise, and the current controller plus noise
BEHAVIOURS = ("random", "noisy-heuristic", "controller")

#: where the dream's reward comes from (``WorldModelConfig.dream_reward``)
DREAM_REWARDS = ("head", "state")

#: the dream's geometry (``WorldModelConfig.dream_kinematics``; ``kinematics.dream_kinematics``
#: builds it): all of z drawn (Ha's), ``LatentKinematics`` with the newest poses from the
#: drawn velocities or drawn, or ``UnicycleRobot``
DREAM_KINEMATICS = ("off", "velocities", "drawn", "unicycle", "learned")
#: the kinematics whose dreamed robot a model of the navigation stack drives (goal mode):
#: ``UnicycleRobot`` with MCTS's unicycle or its learned model
DREAM_ROBOT_MODELS = ("unicycle", "learned")
#: the dreamed person's velocities (``kinematics.UnicycleRobot``, a diagnostic of
#: ``experiments/world_model/dream_reward_ranking.py --person``): M's draw, or its start's
DREAM_PEOPLE = ("drawn", "constant")


@dataclass(frozen=True)
class WorldModelConfig:
    """Everything a World Model run depends on (recorded in the run folder's config.json)."""

    mode: str = "goal"
    """Robot action mode: ``goal`` (C picks the goal in the person's frame for the navigation
    stack) or ``velocity`` (C drives the wheels)."""
    seed: int = 0
    """Seeds torch, numpy, CMA-ES and the training scenario stream."""

    # -- data (real rollouts) -----------------------------------------------------------
    random_episodes: int = 30
    """Round 0: episodes with random goals (Ha: 10,000 random CarRacing rollouts; here each
    episode is about 300 steps of a slow env, and the robot's world is far simpler)."""
    noisy_heuristic_episodes: int = 30
    """Round 0: episodes of the heuristic's goal plus noise, so that M also sees the states
    a good controller visits (the random robot mostly loses the person). In velocity mode
    the same constant action means 0.3 of the top speed straight ahead, plus the noise."""
    controller_episodes: int = 20
    """Rounds 1 and later: episodes driven by the current C plus noise (Ha's iterative
    procedure)."""
    random_hold_steps: int = 10
    """A random goal is held this many steps (1 s): a goal re-drawn every 0.1 s makes the
    navigation stack dither in place."""
    random_in_box: bool = False
    """Random goals are drawn from C's ``goal_box`` (the goals its candidates choose from)
    instead of the env's whole +-``goal_range`` box, where the robot mostly loses the
    person. Needs a ``goal_box``."""
    action_noise: float = 0.15
    """Std of the Gaussian noise on the heuristic's or the controller's action while
    collecting, in action units (goal mode: 0.75 m)."""

    # -- V ----------------------------------------------------------------------------
    latent_size: int = 16
    """Size of V's latent of the lidar scan (Ha: 32 for 64x64 RGB frames; a 64-ray scan
    needs fewer). The relative state (robot and person histories, velocities, heading,
    previous action: 47 values at the defaults) passes through V unencoded: it is already
    small and the reward is a function of it, so M predicts it directly."""
    vae_hidden: int = 128
    """Width of V's encoder and decoder hidden layers (an MLP: the scan is 1-D)."""
    vae_kl_weight: float = 0.01
    """Weight of the KL term against the summed squared error. Ha's 1.0 sums the error over
    12,288 pixels; over 64 rays it let the KL win: the posterior collapsed and V
    reconstructed 6x worse than a PCA of the same size (held-out 7.0 vs 1.18, measured on
    this run's round-0 scans). 0.01 is a Gaussian decoder with a std of 0.07 of the lidar
    range; it reconstructed 1.09, better than the PCA."""
    vae_learning_rate: float = 2e-3
    """Adam step size of V (measured: 1e-3 had not converged in 60 epochs)."""
    vae_epochs: int = 60
    """Passes over the training scans (the best held-out epoch is kept)."""

    # -- M ----------------------------------------------------------------------------
    rnn_hidden: int = 128
    """LSTM units (Ha: 256 for CarRacing; 128 measured enough here and halves the dream's
    cost per step)."""
    mixtures: int = 5
    """Gaussians per latent dimension in the MDN head (Ha: 5)."""
    rnn_head_width: int = 0
    """Units of one hidden ReLU layer in M's mixture head, over (h_{t+1}, z_t, a_t) (0:
    linear, Ha's). What the navigation stack does with a goal is not linear in z and a."""
    rnn_scale_changes: bool = False
    """M's mixture models each latent dimension's change divided by its std on round 0's
    training steps (``MDNRNN.set_delta_scale``). Off: raw changes, under which the robot's
    position (0.0045 latent units a step) moves less than the log-std floor's std (0.0067)."""
    rnn_wrap_heading: bool = False
    """M treats robot_0's relative heading (an angle / pi) as an angle: its change and its
    next value wrapped into [-1, 1) (``MDNRNN.angle_mask``). Off: a turn through 180
    degrees is a change of about 2 there, a rare far mode of the mixture (12 of 5,139
    held-out steps of one run) whose weight pulled the expected change of all the others."""
    rnn_chunk_steps: int = 128
    """M trains on windows of this many steps (12.8 s), each read from the zero LSTM state.
    Ha trains on whole episodes; here that left M with too few updates to learn what the
    action does (12 updates per epoch on round 0: after 30 epochs its prediction of the
    previous-action field, which is a_t, was no better than copying; with windows it is
    exact). Shorter windows gave more updates but worse long open-loop predictions
    (20-step error on round 0: 1.79 with 32 steps, 1.08 with 64, 0.49 with 128; copying
    the last latent: 0.37)."""
    rnn_open_loop_weight: float = 0.0
    """Weight of M's open-loop term (``mdn_rnn.open_loop_loss``: M fed its own mean
    predictions over ``rnn_open_loop_steps``, the squared error to the real latents) added to
    its one-step loss. The one-step NLL never sees drift; with weight 1 on round 0's data
    the 20-step open-loop error fell to 0.20 from 0.41 without it (copying the last latent:
    0.38) at the same one-step NLL, but the dream still did not rank controllers
    (``experiments/world_model/README.md``, item 9). 0: Ha's loss only, as every run before
    2026-12-21."""
    rnn_open_loop_steps: int = 20
    """Steps M is run open loop in that term (2 s), from the zero LSTM state as a dream."""
    rnn_batch_chunks: int = 2
    """Windows per M update (256 steps per update, as 32 x 8)."""
    rnn_epochs: int = 300
    """Most passes over the training episodes; early stopping usually ends sooner."""
    patience: int = 30
    """Epochs without a better validation loss before M's training stops (the best epoch's
    weights are kept). Long: M's validation loss is noisy from epoch to epoch while its
    reward error still falls (measured on round 0: still falling at epoch 120)."""
    validation_fraction: float = 0.2
    """Share of the episodes (never of the steps: a split by episode) held out."""
    learning_rate: float = 1e-3
    """Adam step size of M (Ha: 1e-3)."""
    batch_size: int = 128
    """Scans per V update."""

    # -- C ----------------------------------------------------------------------------
    controller_hidden: int = 0
    """0: the paper's linear controller ``a = tanh(W [z, h] + b)``; n > 0: one hidden tanh
    layer of n units."""
    goal_box: tuple[float, float, float, float] | None = None
    """Goal mode: the goals C chooses from, ``(ahead_min, ahead_max, left_min, left_max)`` in
    m in the person's frame; C's tanh spans this box (``ControllerShape.box``). None (Ha's
    set-up): the env's whole box, +-``goal_range`` (5 m), so C's all-zero start puts the
    goal on the person. ``(-1, 4, -2.5, 2.5)``, as the shipped ``td3``: the all-zero start
    is the front point 1.5 m ahead, the heuristic's constant goal, and CMA-ES searches the
    state-dependent correction around it."""
    popsize: int = 64
    """CMA-ES population (Ha: 64)."""
    rollouts: int = 16
    """Rollouts per candidate, its fitness the mean return (Ha: 16)."""
    sigma0: float = 0.1
    """CMA-ES initial step size (Ha: 0.1); the search starts at all-zero parameters."""
    weight_decay: float = 0.01
    """Fitness penalty ``weight_decay * mean(params ** 2)`` (Ha's ``compute_weight_decay``,
    coefficient 0.01)."""
    generations: int = 30
    """CMA-ES generations per round (a round's new data corrects the dream more than more
    generations inside a wrong one would)."""
    rounds: int = 3
    """Iterations of (collect real data with C, retrain M, retrain C in the dream); round 0
    collects with the random and noisy-heuristic behaviours. Not part of what defines a
    run: resuming with a larger ``rounds`` extends a finished one."""
    controller_in: str = "dream"
    """Where C is trained: ``dream`` (inside M, batched) or ``real`` (real episodes in
    worker processes)."""
    dream_reward: str = "head"
    """Where the dream's reward comes from: ``head`` (M's reward and episode-end heads, Ha
    and Schmidhuber's dream) or ``state`` (the env's reward function of M's predicted z,
    ``latent_reward.LatentReward``: LBGP's terms from the predicted robot position, and the
    env's ends where the person is lost or hit; M's episode-end head still ends a route)."""
    temperature: float = 1.0
    """Dream temperature: mixture logits are divided by it and the Gaussians' std scaled by
    its square root (Ha: 1.15 for Doom, 1.0 for CarRacing)."""
    dream_steps: int = 300
    """Length of a dream rollout (30 s: the typical real episode here ends when the person
    reaches the route's end, about 300 steps); a predicted episode end stops it sooner."""
    dream_start_every: int = 0
    """Where dreams start: 0, V's latents of the real episodes' first observations (Ha's);
    n > 0, of every n-th real observation (the first included), so dreams also start
    mid-episode, where a controller's choices differ most."""
    dream_kinematics: str = "off"
    """The dream's geometry (``kinematics.DREAM_KINEMATICS``): ``off``, all of z_{t+1} is
    M's draw (Ha's); ``velocities`` / ``drawn``, its pose histories, relative heading and
    previous action are rebuilt from z_t and the action (``LatentKinematics``, exact on
    real steps to a millimetre), the newest poses from the drawn velocities or drawn;
    ``unicycle`` (goal mode), also the robot's velocities come from MCTS's model of the
    navigation stack, not from M (``UnicycleRobot``); ``learned`` (goal mode), from MCTS's
    learned model of the stack (``robot_mlp_v1.pt``)."""
    done_threshold: float = 0.5
    """A dream rollout ends when M's predicted episode-end probability exceeds this."""
    real_rollout_workers: int = 2
    """Worker processes for real-env rollouts of candidates (``controller_in="real"`` and
    the dream/real diagnostic)."""
    correlation_candidates: int = 16
    """Per round: this many candidates of the last generation are also run in the real env
    (``correlation_episodes`` each, the same scenarios for all) for the dream/real Spearman
    correlation and the real per-generation curve. These steps are diagnostics, counted
    apart: no decision of the learner reads them."""
    correlation_episodes: int = 4
    """Real episodes per candidate for the diagnostic."""

    # -- evaluation -------------------------------------------------------------------
    eval_suite: str = "smoke"
    """Evaluated after each round (never ``v1``: it is the final score)."""
    eval_every: int = 0
    """Also evaluate CMA-ES's current mean on ``eval_suite`` every this many generations
    inside a round, from generation 0 (0: only after the round). Each evaluation is a
    candidate for ``best.pt`` and a point of the smoke curve against real steps, as TD3's
    ``eval_interval``; its episodes, like TD3's, are not counted as training steps."""
    eval_episodes: int | None = None
    """Evaluate only the first N episodes of ``eval_suite`` (tests); None: all."""
    eval_overrides: dict[str, Any] = field(default_factory=dict)
    """Env overrides of the evaluation episodes (tests shorten them)."""
    train_overrides: dict[str, Any] = field(default_factory=lambda: dict(TRAIN_SCENARIO))
    """Env overrides of the training episodes: TD3's randomised scenario distribution (0-12
    obstacles, one moving), so both learners see the same world."""
    threads: int = 1
    """torch intra-op threads of the training process."""

    def __post_init__(self) -> None:
        if self.mode not in ROBOT_ACTION_MODES:
            raise ConfigError(f"mode must be one of {ROBOT_ACTION_MODES}, got {self.mode!r}")
        if self.controller_in not in ("dream", "real"):
            raise ConfigError(
                f"controller_in must be 'dream' or 'real', got {self.controller_in!r}"
            )
        if self.dream_reward not in DREAM_REWARDS:
            raise ConfigError(
                f"dream_reward must be one of {DREAM_REWARDS}, got {self.dream_reward!r}"
            )
        positive = (
            "latent_size",
            "vae_hidden",
            "vae_epochs",
            "rnn_hidden",
            "mixtures",
            "rnn_chunk_steps",
            "rnn_open_loop_steps",
            "rnn_batch_chunks",
            "rnn_epochs",
            "patience",
            "batch_size",
            "popsize",
            "rollouts",
            "generations",
            "rounds",
            "dream_steps",
            "random_hold_steps",
            "real_rollout_workers",
            "threads",
        )
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.popsize < 2:
            raise ConfigError(f"popsize must be >= 2 (CMA-ES), got {self.popsize}")
        for name in (
            "random_episodes",
            "noisy_heuristic_episodes",
            "controller_episodes",
            "eval_every",
            "rnn_head_width",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.random_episodes + self.noisy_heuristic_episodes < 2:
            raise ConfigError("round 0 needs at least 2 episodes (one to train, one to validate)")
        if not 0 < self.validation_fraction < 1:
            raise ConfigError(
                f"validation_fraction must lie in (0, 1), got {self.validation_fraction}"
            )
        if not (math.isfinite(self.rnn_open_loop_weight) and self.rnn_open_loop_weight >= 0):
            raise ConfigError(
                "rnn_open_loop_weight must be a finite number >= 0, got "
                f"{self.rnn_open_loop_weight}"
            )
        require_positive(self, "sigma0", "temperature", "learning_rate", "vae_learning_rate")
        require_non_negative(self, "weight_decay", "action_noise", "vae_kl_weight")
        if self.controller_hidden < 0:
            raise ConfigError(f"controller_hidden must be >= 0, got {self.controller_hidden}")
        if self.dream_kinematics not in DREAM_KINEMATICS:
            raise ConfigError(
                f"dream_kinematics must be one of {DREAM_KINEMATICS}, got {self.dream_kinematics!r}"
            )
        if self.dream_kinematics in DREAM_ROBOT_MODELS and self.mode != "goal":
            raise ConfigError(
                f"dream_kinematics {self.dream_kinematics!r} drives to goals: it needs mode 'goal'"
            )
        if self.dream_start_every < 0:
            raise ConfigError(f"dream_start_every must be >= 0, got {self.dream_start_every}")
        if not 0 < self.done_threshold < 1:
            raise ConfigError(f"done_threshold must lie in (0, 1), got {self.done_threshold}")
        if not 2 <= self.correlation_candidates <= self.popsize or self.correlation_episodes < 1:
            raise ConfigError(
                "correlation_candidates must lie in [2, popsize] and correlation_episodes >= 1"
            )
        check_training_suite(self.eval_suite, self.eval_episodes)
        self.controller_box()  # bad overrides or a bad goal box fail here, before any work
        if self.random_in_box and self.goal_box is None:
            raise ConfigError("random_in_box draws from goal_box: set a goal_box")

    def env_config(self) -> EnvConfig:
        """The training env: ``EnvConfig(robot_action=mode)`` with ``train_overrides``."""
        return EnvConfig(robot_action=self.mode).with_overrides(dict(self.train_overrides))

    def controller_box(self) -> tuple[list[float], list[float]] | None:
        """``goal_box`` as C's action bounds (``goal_box_bounds``), None without a box."""
        return goal_box_bounds(self.goal_box, self.mode, self.env_config().goal_range)

    def eval_config(self) -> EnvConfig:
        """The env config of the evaluation episodes (the suite pins each scenario)."""
        config = EnvConfig(robot_action=self.mode)
        return config.with_overrides(dict(self.eval_overrides)) if self.eval_overrides else config

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        if self.goal_box is not None:
            data["goal_box"] = list(self.goal_box)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> WorldModelConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown WorldModelConfig fields: {sorted(unknown)}")
        if data.get("goal_box") is not None:
            data = {**data, "goal_box": tuple(data["goal_box"])}
        return cls(**data)

    @classmethod
    def from_run(cls, run_dir: str | Path) -> WorldModelConfig:
        """The config of a ``fa-marl train world-model`` run folder (its ``config.json``),
        without fields that this version no longer has (runs of older versions)."""
        record = json.loads((Path(run_dir) / "config.json").read_text())
        known = {f.name for f in dataclasses.fields(cls)}
        return cls.from_dict({k: v for k, v in record["train_config"].items() if k in known})

    def replace(self, **changes: Any) -> WorldModelConfig:
        return dataclasses.replace(self, **changes)
