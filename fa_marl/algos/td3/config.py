"""TD3's hyperparameters: one dataclass, every default stated and justified.

The defaults follow Fujimoto, van Hoof and Meger, "Addressing Function Approximation Error in
Actor-Critic Methods" (ICML 2018) and its reference code (``sfujim/TD3``, the revised version
CleanRL's ``td3_continuous_action.py`` copies), scaled where this task or this machine asks
for it; each field says which.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from fa_marl.config import (
    ROBOT_ACTION_MODES,
    ConfigError,
    EnvConfig,
    goal_box_bounds,
    require_non_negative,
    require_positive,
)
from fa_marl.evaluation.suite import check_training_suite

#: the scenario distribution TD3 trains on, on top of ``EnvConfig()``'s (all five route types
#: and all five start placements are already drawn at random there): 0-12 static obstacles
#: (v1 has 0, 4 and 10) and one moving cylinder (v1 has none), so the policy sees a wider
#: world than it is scored on. Seeds come from the scenario stream of the training seed, never
#: from an evaluation suite's list.
TRAIN_SCENARIO = {"scenario.n_obstacles": [0, 12], "scenario.n_moving_obstacles": 1}

#: ``TD3Config.matmul_dtype``'s choices
MATMUL_DTYPES = ("float32", "bfloat16")


@dataclass(frozen=True)
class TD3Config:
    """Everything a TD3 run depends on (recorded in the run folder's config.json)."""

    mode: str = "goal"
    """Robot action mode: ``goal`` (TD3 picks the goal in the person's frame; the navigation
    stack drives there) or ``velocity`` (TD3 drives the wheels)."""
    seed: int = 0
    """Seeds torch, numpy and the training scenario stream."""
    frames: int = 60_000
    """Real environment steps to train for. Fujimoto et al. train 1M steps on MuJoCo; on two
    shared CPU cores a run of 60k steps (about 15 minutes) is what fits several seeds."""
    action_repeat: int = 1
    """Env steps (0.1 s each) each action is held for (``ActionRepeat``): TD3 decides every
    ``action_repeat`` steps. ``frames`` and every other ``*_frames`` / ``eval_interval``
    count real env steps; ``frames_per_batch`` and ``utd_ratio`` count decisions; the TD(0)
    target discounts by ``gamma`` per real step (``steps_to_next_obs``). Why: at 10 Hz one
    action changes the return by O(dt), so Q(s, a) is nearly flat in a and its action
    gradient is mostly critic error (Tallec, Blier and Ollivier, "Making Deep Q-learning
    methods robust to time discretization", ICML 2019); holding actions longer makes the
    action gaps larger. 1 (every step): the v1 checkpoints; 5: the shipped ``td3`` (v2) and
    ``fa-marl train td3``'s goal-mode default (``cli.GOAL_RECIPE``). Single env only."""
    goal_box: tuple[float, float, float, float] | None = None
    """Goal mode: the goals TD3's actor chooses from, ``(ahead_min, ahead_max, left_min,
    left_max)`` in m in the person's frame (its tanh spans this box; exploration and target
    smoothing are clipped to it). None: the env's whole box, +-``goal_range`` (5 m) on both
    axes, centred on the person. ``(-1, 4, -2.5, 2.5)`` centres it on the front point
    (``best_distance`` 1.5 m ahead, the reward's optimum), so the actor's zero output is the
    heuristic's constant goal and TD3 learns the state-dependent correction around it (the
    shipped ``td3`` and ``fa-marl train td3``'s goal-mode default). The random actions of
    ``init_random_frames`` still cover the env's whole box."""
    termination_reward: float = 0.0
    """Added, in training only, to the reward of a transition that ends its episode by a
    termination (a collision, or the person lost; not the time limit), in reward units. The
    env pays at worst -1 per step and nothing after the end, so for a policy that earns less
    than 0 per step, ending the episode is worth more than going on: it is paid to crash
    (the first ``td3-velocity`` ended 75% of its v1 episodes on a collision or lost).
    ``-1 / (1 - gamma)`` (-100) makes an end cost as much as the worst reward forever, but
    measured in velocity mode it made the robot keep away from the person too (ending on
    a person collision costs as much), so it stayed behind: smoke front zone 0.14-0.19 at
    120-140k steps against 0.47-0.58 for the same run without it
    (``experiments/td3/README.md``). 0 (the default): the env's reward, as both shipped
    ``td3`` policies. Evaluations and logged returns always use the env's."""
    obstacle_collision_reward: float = 0.0
    """Added, in training only, to the reward of a step on which the robot touches an
    obstacle (``info["robot_obstacle_collision"]``; the env pays -1 there and ends the
    episode), in reward units: a cost on the collisions alone, where
    ``termination_reward`` also charges the person collisions and losses that a robot
    overtaking the person risks. 0 (the default): the env's reward."""
    obstacle_proximity_cost: float = 0.0
    """Subtracted, in training only, from the reward of a decision that ends with the robot
    closer than ``obstacle_proximity_margin`` to an obstacle or wall
    (``info["robot_clearance"]``, surface to surface), in reward units, growing linearly from
    0 at the margin to the full cost at contact: a warning before the contact that
    ``obstacle_collision_reward`` charges, seen on many more transitions than the rare
    contacts themselves. 0 (the default): off, as ``td3_goal_v2`` and the earlier velocity
    policies; ``td3_velocity_v3`` was fine-tuned with 2.0."""
    obstacle_proximity_margin: float = 0.25
    """Clearance, m, below which ``obstacle_proximity_cost`` starts: less than the 0.3 m
    each side a robot has in the narrowest gap the scenarios draw (``min_gap`` 1.1 m, robot
    diameter 0.5 m), so passing a gap through its middle costs nothing."""
    keep_evaluated: bool = False
    """Keep the actor of every evaluation as ``checkpoints/step_NNNNNNNNN.pt`` (with its
    manifest), not only the best-scoring one, so that a checkpoint can be chosen afterwards
    on another suite or by another criterion (e.g. obstacle contacts) than the mean return."""
    init_random_frames: int = 5_000
    """Steps of uniformly random actions before learning starts (Fujimoto: 25k of 1M, i.e.
    2.5%; here about 8% of a short run, enough for about 15 whole episodes)."""
    frames_per_batch: int = 100
    """Steps the collector gathers between two bursts of updates. Small batches keep the
    behaviour policy fresh (Fujimoto interleave 1:1); 100 amortises the collector's
    per-batch overhead. The update/step ratio is ``utd_ratio``, not this."""
    utd_ratio: float = 1.0
    """Gradient updates per environment step (Fujimoto: 1)."""
    batch_size: int = 256
    """Transitions per update (Fujimoto's revised code: 256)."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layers of the actor and of each critic (Fujimoto's revised code: 256x256)."""
    actor_lr: float = 3e-4
    """Adam step size of the actor (Fujimoto's revised code: 3e-4)."""
    critic_lr: float = 3e-4
    """Adam step size of the twin critics (Fujimoto's revised code: 3e-4)."""
    gamma: float = 0.99
    """Discount per 0.1 s step: a 10 s horizon, about a third of an episode (Fujimoto: 0.99)."""
    tau: float = 0.005
    """Polyak rate of the target networks (Fujimoto: 0.005)."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update: the "delayed" in TD3 (Fujimoto: 2)."""
    policy_noise: float = 0.2
    """Std of the target-policy smoothing noise, in action units of [-1, 1] (Fujimoto: 0.2;
    goal mode: 1 m in the person's frame)."""
    noise_clip: float = 0.5
    """Clip of the target-policy smoothing noise (Fujimoto: 0.5)."""
    exploration_std: float = 0.1
    """Std of the Gaussian exploration noise added to the actor's action while collecting
    (Fujimoto: 0.1; goal mode: 0.5 m; velocity mode: 0.08 m/s and 0.18 rad/s)."""
    buffer_size: int = 200_000
    """Replay capacity (FIFO). Fujimoto keep every transition of a run (1M of 1M steps); runs
    here are shorter than this, so the default also keeps them all (about 190 MB of float32
    transitions when full; the storage is allocated at the first write). Fixed rather than
    ``frames``, so that a run can be extended with a larger ``frames`` on resume."""
    eval_interval: int = 5_000
    """Steps between two evaluations of the deterministic policy on ``eval_suite``; a run
    folder checkpoint is written at the same points (resume restarts there)."""
    eval_suite: str = "smoke"
    """The suite evaluated during training, which picks ``best.pt``: ``smoke`` or a re-drawn
    suite ``NAME@seedS`` (``v1@seed1000``: v1's grid on other scenarios, a tuning suite);
    never ``v1`` itself, the final score."""
    eval_episodes: int | None = None
    """Evaluate only the first N episodes of ``eval_suite`` (tests); None: all."""
    eval_people: tuple[str, ...] = ("scripted",)
    """The people walking ``eval_suite`` in the evaluations (``scripted``, ``adversary``:
    the ``adversary_checkpoint`` person); the score that picks ``best.pt`` is the mean return
    over all their episodes, so ``fa-marl train robust-robot`` keeps the actor that does best
    against both."""
    eval_overrides: dict[str, Any] = field(default_factory=dict)
    """Env overrides for the evaluation episodes (tests shorten them); none by default."""
    train_overrides: dict[str, Any] = field(default_factory=lambda: dict(TRAIN_SCENARIO))
    """Env overrides for the training episodes (``EnvConfig.with_overrides``): the randomised
    scenario distribution ``TRAIN_SCENARIO`` by default."""
    fused_adam: bool = True
    """Adam's fused CPU kernel (one kernel for all parameters): measured faster than the
    default ``foreach`` Adam for these sizes (``fa_marl.algos.td3.bench``), same maths."""
    vmap_critics: bool = False
    """Evaluate the twin critics with ``torch.vmap`` (TD3Loss's default). Off: on the CPU
    vmap turns each twin layer into a batched ``bmm`` that profiled slower than two plain
    ``addmm`` calls (TD3Loss's ``deactivate_vmap`` loops over the two parameter sets)."""
    matmul_dtype: str = "float32"
    """Precision of the update's matrix products: ``float32``, or ``bfloat16`` (the actor's
    and the critics' hidden layers under ``torch.autocast`` on the CPU; the critics' output
    layer, the losses, the TD target, the weights and Adam stay float32, so a Q-value is
    not rounded to bfloat16's 3 digits). On a CPU with AVX512-BF16 (this machine's EPYC)
    the update takes about 0.65x the float32 time (``fa-marl bench --only td3``,
    ``td3_bf16_updates_per_s``); without it bfloat16 is emulated and slower. Collection and
    evaluation run the actor in float32 either way, and the checkpoints hold float32 weights
    (a run in one precision resumes or fine-tunes in the other)."""
    num_envs: int = 1
    """Training envs stepped together in one process (``BatchedRobotTorchRLEnv``; 1: the
    single env). The collector's frames/s grows about 5x at 16 (``fa-marl bench --only
    collection``), but TD3's time goes to its updates (one per frame), so the shipped runs
    keep 1; ``frames_per_batch`` must be a multiple of it."""
    ray_collectors: int = 0
    """Remote collectors gathering the training frames (TorchRL's ``RayCollector``, one CPU
    each, on the Ray cluster at ``RAY_ADDRESS`` / ``--ray-address``, else an embedded local
    Ray): each steps its own env (``num_envs`` batched ones when > 1) and gets the learner's
    weights after every burst of updates. 0 (default): the in-process ``Collector``; on two
    cores remote collectors only compete with the learner. With Ray the frames of one
    batch come from several envs at once, so a run is not reproduced by another number of
    collectors."""
    collector_process: bool = False
    """Collect in a worker process (TorchRL's ``MultiAsyncCollector``, one worker on the
    single env or the ``num_envs`` batched ones), so the env steps while the learner
    updates: with a second core free, 59-63 frames/s against 42-53 in process, paired
    (``experiments/td3/collector_process_vs.py``; ``fa-marl bench --only td3`` has both).
    The policy then lags one batch: batch k+1 is collected with the weights sent when
    batch k arrived (after the updates on batch k-1). The weights travel only between two
    batches (``SharedMemWeightSyncScheme(atomic=True)``, acknowledged) and the worker's RNG
    is seeded per segment, so a run is reproduced (tested). Off (default): the in-process
    ``Collector``, best when other jobs share the cores."""
    adversary_envs: int = 0
    """Of the ``num_envs`` training envs, how many have the adversarial person walking
    (``fa_marl.algos.adversary``; the others the scripted person): ``fa-marl train
    robust-robot`` trains against both."""
    adversary_fraction: float = 0.0
    """With one training env (``num_envs`` 1): the share of its training episodes that the
    adversarial person walks (drawn per episode, ``EpisodeMixedPeople``), the scripted person
    the others; ``adversary_envs`` does the same for batched envs."""
    adversary_checkpoint: str | None = None
    """The adversary's checkpoint (None: the shipped ``adversary`` person)."""
    init_actor: str | None = None
    """A TD3 policy file (``.pt`` with its manifest, e.g. the shipped
    ``fa_marl/checkpoints/td3_goal_v2.pt``) whose actor starts this run's actor and target
    actor; None: a fresh actor. The critics always start fresh."""
    init_agent: str | None = None
    """A TD3 run folder (``fa-marl train td3 --out DIR``) whose last checkpoint starts this
    run: the actor, the twin critics, their targets and both Adam states, so that
    fine-tuning (``fa-marl train robust-robot``) starts from critics that already know the
    actor (``init_actor`` starts the actor alone, with fresh critics that pull a good actor
    off its level before they learn its values). The replay and the counters start fresh.
    Its mode, hidden sizes, goal box and action repeat must be this run's."""
    critic_sees_person: bool = False
    """An asymmetric actor-critic (Pinto et al., "Asymmetric Actor Critic for Image-Based
    Robot Learning", RSS 2018): the twin critics read human_0's observation (its lidar,
    route guidance, the robot's pose in its frame and its velocity: 80 values at the
    defaults, what the person policy acts on) beside robot_0's; the actor, so the policy
    and its shipped file, reads robot_0's observation only. The person's route and what it
    reacts to are hidden from the robot; a critic that sees them values a state with less
    of the person's unseen intent as noise. Training-time information only (the critics
    are not part of a policy file). One env only (not the batched envs)."""
    actor_sees_person: bool = False
    """A diagnostic, not a robot a real robot could run: the actor, too, reads human_0's
    observation (with ``critic_sees_person``). Its policy file loads only as the privileged
    ``TD3PrivilegedPolicy`` (it reads human_0's view from the live env): how far TD3 gets
    against a person when it knows what the person knows."""
    actor_warmup_frames: int = 0
    """Frames, once learning has started, in which only the critics learn, so that a
    started actor (``init_actor``) is not moved by critics that do not yet know it."""
    threads: int = 1
    """torch intra-op threads. One: the env runs in the same process, and on two shared cores
    two threads gained little on these sizes (``fa-marl bench --only td3``)."""

    def __post_init__(self) -> None:
        if self.mode not in ROBOT_ACTION_MODES:
            raise ConfigError(f"mode must be one of {ROBOT_ACTION_MODES}, got {self.mode!r}")
        for name in (
            "frames",
            "frames_per_batch",
            "batch_size",
            "policy_delay",
            "eval_interval",
            "num_envs",
            "buffer_size",
            "threads",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.init_random_frames < 0:
            raise ConfigError(f"init_random_frames must be >= 0, got {self.init_random_frames}")
        require_positive(self, "utd_ratio", "actor_lr", "critic_lr")
        if self.init_actor is not None and self.init_agent is not None:
            raise ConfigError("init_actor and init_agent are exclusive: start from one of them")
        if self.actor_warmup_frames < 0:
            raise ConfigError(f"actor_warmup_frames must be >= 0, got {self.actor_warmup_frames}")
        goal_box_bounds(self.goal_box, self.mode, self.env_config().goal_range)
        require_non_negative(self, "policy_noise", "noise_clip", "exploration_std")
        for name in ("termination_reward", "obstacle_collision_reward"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"{name} must be finite, got {getattr(self, name)}")
        if not (math.isfinite(self.obstacle_proximity_cost) and self.obstacle_proximity_cost >= 0):
            raise ConfigError(
                "obstacle_proximity_cost must be finite and >= 0, "
                f"got {self.obstacle_proximity_cost}"
            )
        if not (
            math.isfinite(self.obstacle_proximity_margin) and self.obstacle_proximity_margin > 0
        ):
            raise ConfigError(
                "obstacle_proximity_margin must be finite and > 0 m, "
                f"got {self.obstacle_proximity_margin}"
            )
        if self.matmul_dtype not in MATMUL_DTYPES:
            raise ConfigError(
                f"matmul_dtype must be one of {sorted(MATMUL_DTYPES)}, got {self.matmul_dtype!r}"
            )
        if self.ray_collectors < 0:
            raise ConfigError(f"ray_collectors must be >= 0, got {self.ray_collectors}")
        if self.ray_collectors and self.collector_process:
            raise ConfigError("collector_process and ray_collectors are exclusive")
        check_training_suite(self.eval_suite, self.eval_episodes)
        if self.action_repeat < 1:
            raise ConfigError(f"action_repeat must be >= 1, got {self.action_repeat}")
        if self.action_repeat > 1 and self.num_envs > 1:
            raise ConfigError("action_repeat > 1 needs num_envs == 1 (the single env holds it)")
        if self.eval_interval % (self.frames_per_batch * self.action_repeat):
            raise ConfigError(
                f"eval_interval ({self.eval_interval}) must be a multiple of frames_per_batch "
                f"x action_repeat ({self.frames_per_batch} x {self.action_repeat}): "
                "checkpoints fall between collector batches"
            )
        if not 0 <= self.adversary_envs <= self.num_envs:
            raise ConfigError(
                f"adversary_envs must lie in [0, num_envs={self.num_envs}], "
                f"got {self.adversary_envs}"
            )
        if not 0.0 <= self.adversary_fraction <= 1.0:
            raise ConfigError(
                f"adversary_fraction must lie in [0, 1], got {self.adversary_fraction}"
            )
        if self.adversary_fraction and self.num_envs > 1:
            raise ConfigError("adversary_fraction is for one env; batched envs use adversary_envs")
        if self.adversary_envs and self.num_envs == 1:
            raise ConfigError("adversary_envs needs num_envs > 1 (batched envs mix the people)")
        if self.actor_sees_person and self.init_actor is not None:
            raise ConfigError("actor_sees_person and init_actor are exclusive (another input)")
        if self.actor_sees_person and not self.critic_sees_person:
            raise ConfigError("actor_sees_person needs critic_sees_person (the critics read it)")
        if self.critic_sees_person and self.num_envs > 1:
            raise ConfigError("critic_sees_person needs num_envs == 1 (the single env's face)")
        if self.frames_per_batch % self.num_envs:
            raise ConfigError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs "
                f"({self.num_envs}): every env steps once per collected frame group"
            )
        unknown = [p for p in self.eval_people if p not in ("scripted", "adversary")]
        if unknown or not self.eval_people:
            raise ConfigError(
                f"eval_people must name scripted and/or adversary, got {list(self.eval_people)}"
            )
        if not all(h >= 1 for h in self.hidden_sizes):
            raise ConfigError(f"hidden_sizes must be positive, got {self.hidden_sizes}")
        if not 0 < self.tau <= 1 or not 0 <= self.gamma <= 1:
            raise ConfigError(
                f"tau must lie in (0, 1] and gamma in [0, 1], got tau={self.tau}, "
                f"gamma={self.gamma}"
            )
        self.env_config()  # bad overrides fail here, before any work

    def env_config(self) -> EnvConfig:
        """The training env: ``EnvConfig(robot_action=mode)`` with ``train_overrides``."""
        return EnvConfig(robot_action=self.mode).with_overrides(dict(self.train_overrides))

    def eval_config(self) -> EnvConfig:
        """The env config of the evaluation episodes (the suite pins each scenario)."""
        config = EnvConfig(robot_action=self.mode)
        return config.with_overrides(dict(self.eval_overrides)) if self.eval_overrides else config

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["hidden_sizes"] = list(self.hidden_sizes)
        data["eval_people"] = list(self.eval_people)
        if self.goal_box is not None:
            data["goal_box"] = list(self.goal_box)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TD3Config:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown TD3Config fields: {sorted(unknown)}")
        data = dict(data)
        for name in ("hidden_sizes", "eval_people", "goal_box"):
            if data.get(name) is not None:
                data[name] = tuple(data[name])
        return cls(**data)

    def replace(self, **changes: Any) -> TD3Config:
        return dataclasses.replace(self, **changes)
