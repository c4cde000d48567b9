"""TD3 from TorchRL's parts: small factories that the training loop composes.

Read like TorchRL's ``sota-implementations/td3/utils.py``: ``make_env``, ``make_agent``,
``make_loss``, ``make_optimizers``, ``make_replay_buffer``, ``make_collector``. Everything
here is TorchRL's (``Collector``, ``TensorDictReplayBuffer`` on ``LazyTensorStorage``,
``TD3Loss``, ``SoftUpdate``, ``AdditiveGaussianModule``, ``MLP``, ``TanhModule``,
``ValueOperator``); what is ours is only the choice of pieces and sizes.

Keys: the robot's observation is the root key ``"observation"`` (111 values at the default
layout), its action ``"action"`` (2 values in [-1, 1], meaning set by ``EnvConfig.robot_action``);
with ``TD3Config.critic_sees_person`` the critics also read ``"human_observation"`` (human_0's,
80 values), the actor never.
"""

from __future__ import annotations

import warnings

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler
from torchrl.envs import Compose, EnvBase, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import ExplorationType
from torchrl.modules import MLP, AdditiveGaussianModule, TanhModule, ValueOperator
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators
from torchrl.objectives.utils import distance_loss

from fa_marl.algos.td3.config import TD3Config
from fa_marl.config import EnvConfig, goal_box_bounds
from fa_marl.envs.observation import human_layout, robot_layout

OBSERVATION = "observation"
ACTION = "action"
HUMAN_OBSERVATION = "human_observation"

#: what a transition in the replay buffer keeps: TD3Loss reads exactly these (the collector's
#: other keys, episode sums, step counts, trajectory ids, would only cost copies per sample)
STORED_KEYS = (
    OBSERVATION,
    ACTION,
    ("next", OBSERVATION),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


#: the key of a transition's real env steps when actions are held (``TD3Config.
#: action_repeat`` > 1): TorchRL's TD(0) estimator discounts its bootstrap by
#: ``gamma ** steps_to_next_obs``
STEPS_KEY = "steps_to_next_obs"


def stored_keys(cfg: TD3Config) -> tuple:
    """``STORED_KEYS``, plus ``STEPS_KEY`` when actions are held for more than one step and
    human_0's observation at both ends of a transition when the critics read it."""
    keys = STORED_KEYS + ((STEPS_KEY,) if cfg.action_repeat > 1 else ())
    if cfg.critic_sees_person:
        keys += (HUMAN_OBSERVATION, ("next", HUMAN_OBSERVATION))
    return keys


def critic_keys(cfg: TD3Config) -> list[str]:
    """What a critic reads beside the action, in its input's order."""
    return [OBSERVATION, HUMAN_OBSERVATION] if cfg.critic_sees_person else [OBSERVATION]


def real_steps(batch) -> torch.Tensor:
    """The real env steps each transition of a collector batch took (1 each without action
    repeat): the difference of the env's own step counter, ``("next", "info", "step")``, and
    its value at the transition's start (0 after a reset)."""
    return (batch["next", "info", "step"] - batch["info", "step"]).round().long()


def with_training_rewards(
    batch, stored, termination: float, obstacle: float, proximity: float, margin: float
):
    """``stored`` (a selection of the collector's ``batch``; neither is modified) with
    ``termination`` added to the reward of every transition whose next state is terminal
    (``("next", "terminated")``; truncations keep theirs), ``obstacle`` to every one
    whose last step touched an obstacle (``("next", "info", "robot_obstacle_collision")``),
    and ``-proximity * (1 - clearance / margin)`` to every one that ends closer than
    ``margin`` m to an obstacle or wall (``("next", "info", "robot_clearance")``; the full
    ``-proximity`` at contact or inside)."""
    reward = batch["next", "reward"]
    bonus = torch.zeros_like(reward)
    if termination:
        bonus = bonus + termination * batch["next", "terminated"].to(reward.dtype)
    if obstacle:
        hit = batch["next", "info", "robot_obstacle_collision"] > 0
        bonus = bonus + obstacle * hit.reshape(reward.shape).to(reward.dtype)
    if proximity:
        clearance = batch["next", "info", "robot_clearance"].reshape(reward.shape)
        closeness = (1.0 - clearance.to(reward.dtype) / margin).clamp(0.0, 1.0)
        bonus = bonus - proximity * closeness
    out = stored.clone(recurse=False)
    out.set(("next", "reward"), reward + bonus)
    return out


# -- environment --------------------------------------------------------------------------
def make_env(
    env_config: EnvConfig, action_repeat: int = 1, person=None, human_observation: bool = False
) -> EnvBase:
    """robot_0's env as a TorchRL env: ``make_torchrl_env(mode="robot")`` (root keys;
    ``person``, default the scripted one, walks inside; each action held for
    ``action_repeat`` steps; ``human_observation``: human_0's observation too), plus
    ``RewardSum`` (each episode's own return, reset at every episode start: never a running
    sum across episodes) and ``StepCounter`` (decisions)."""
    from fa_marl.envs.torchrl_face import make_torchrl_env

    base = make_torchrl_env(
        env_config,
        mode="robot",
        person=person,
        action_repeat=action_repeat,
        human_observation=human_observation,
    )
    return TransformedEnv(base, Compose(RewardSum(), StepCounter()))


def action_spec(env_config: EnvConfig, goal_box=None):
    """TD3's action spec in the env's action units: ``Bounded(-1, 1, (2,))``, the robot's
    whole action box, or with ``goal_box`` (``TD3Config.goal_box``: ahead and left ranges in
    m, goal mode) the part of it those goals fill, ``(ahead, left) / goal_range``."""
    from torchrl.data import Bounded

    if goal_box is None:
        return Bounded(-1.0, 1.0, shape=(2,), dtype=torch.float32)
    low, high = goal_box_bounds(goal_box, "goal", env_config.goal_range)
    return Bounded(
        torch.tensor(low, dtype=torch.float32),
        torch.tensor(high, dtype=torch.float32),
        shape=(2,),
        dtype=torch.float32,
    )


# -- networks -----------------------------------------------------------------------------
def make_actor(cfg: TD3Config, env_config: EnvConfig) -> TensorDictSequential:
    """The deterministic actor: observation -> MLP -> tanh squashed into the action bounds
    (``actor_sees_person``: the observation and human_0's, concatenated)."""
    obs_size = robot_layout(env_config).size
    keys = [OBSERVATION]
    if cfg.actor_sees_person:
        obs_size += human_layout(env_config).size
        keys.append(HUMAN_OBSERVATION)
    spec = action_spec(env_config, cfg.goal_box)
    net = MLP(
        in_features=obs_size,
        out_features=spec.shape[-1],
        num_cells=list(cfg.hidden_sizes),
        activation_class=torch.nn.ReLU,
    )
    return TensorDictSequential(
        TensorDictModule(net, in_keys=keys, out_keys=["param"]),
        TanhModule(in_keys=["param"], out_keys=[ACTION], spec=spec),
    )


def make_qvalue(cfg: TD3Config, env_config: EnvConfig) -> ValueOperator:
    """One critic Q(observation, action), with ``critic_sees_person`` Q(observation,
    human_observation, action) (TorchRL's ``MLP`` concatenates its inputs in ``in_keys``
    order); ``TD3Loss`` makes the twin from it (two parameter sets)."""
    obs_size = robot_layout(env_config).size
    if cfg.critic_sees_person:
        obs_size += human_layout(env_config).size
    net = MLP(
        in_features=obs_size + action_spec(env_config).shape[-1],
        out_features=1,
        num_cells=list(cfg.hidden_sizes),
        activation_class=torch.nn.ReLU,
    )
    return ValueOperator(net, in_keys=[*critic_keys(cfg), ACTION])


def make_agent(cfg: TD3Config, env_config: EnvConfig):
    """(actor, critic, exploration policy): the exploration policy is the actor followed by
    ``AdditiveGaussianModule`` (constant std ``exploration_std``; it adds noise only under
    ``ExplorationType.RANDOM``, which the collector uses, and clips to the action bounds)."""
    actor = make_actor(cfg, env_config)
    qvalue = make_qvalue(cfg, env_config)
    noise = AdditiveGaussianModule(
        spec=action_spec(env_config, cfg.goal_box),
        sigma_init=1.0,
        sigma_end=1.0,
        mean=0.0,
        std=cfg.exploration_std,
    )
    return actor, qvalue, TensorDictSequential(actor, noise)


# -- loss, target updates, optimisers -----------------------------------------------------
class LeanTD3Loss(TD3Loss):
    """``TD3Loss`` with leaner losses: the same losses and gradients (tested against
    ``TD3Loss``), one critic pass and most TensorDict round trips fewer.

    - The actor loss evaluates only the first critic, as Fujimoto et al.'s ``-Q1(s, pi(s))``.
      ``TD3Loss.actor_loss`` runs both critics on the actor's action and keeps the first
      (``state_action_value_actor[0]``): the loss and its gradients are Q1's either way, but
      the second critic's forward and backward cost about a fifth of an update on the CPU.
    - The critic loss runs the target and the twin critics one after another on the
      observation and action tensors (each with its parameters swapped in, as ``TD3Loss``
      does), where ``TD3Loss.value_loss`` expands the batch to [2, B] TensorDicts, maps the
      critics over them (``deactivate_vmap``'s loop) and stacks the outputs: 1.4-1.8x the
      time of the same forward passes in plain PyTorch (``python
      experiments/td3/update_parts.py``). The noise is drawn first, as there, so a seed gives
      the same target-policy smoothing; the TD(0) target is still ``TD3Loss``'s value
      estimator (``gamma ** steps_to_next_obs`` under ``action_repeat``).

    - ``bfloat16`` (``TD3Config.matmul_dtype``, set as ``half_precision``): the actor and
      the critics' hidden layers run under ``torch.autocast`` in bfloat16; the actions and
      the critics' output layer are float32 again, so the losses, the TD target and the
      gradients reaching the float32 weights are float32 (``critic_value``).

    The target networks, their ``SoftUpdate`` and the parameter handling are ``TD3Loss``'s.
    Uniform replay only (no priority weights); of the metadata only the critics' ``td_error``
    ([2, B], what ``TD3Loss.forward`` writes as the priority) is kept."""

    half_precision: bool = False
    """Matrix products in bfloat16 (``TD3Config.matmul_dtype``); False: float32 throughout,
    the same losses and gradients as ``TD3Loss``."""

    def autocast(self):
        """The bfloat16 autocast context of ``half_precision`` (a no-op context when off)."""
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.half_precision)

    def actor_action(self, tensordict, params) -> torch.Tensor:
        """The actor's (float32) action on ``tensordict`` with ``params`` swapped in."""
        td = tensordict.select(*self.actor_network.in_keys, strict=False)
        with params.to_module(self.actor_network, preserve_module_state=False), self.autocast():
            td = self.actor_network(td)
        return td.get(self.tensor_keys.action).float()

    def critic_inputs(self, tensordict) -> list[torch.Tensor]:
        """The tensors a critic reads beside the action, in its ``in_keys`` order (the
        robot's observation, and human_0's with ``critic_sees_person``)."""
        action = self.tensor_keys.action
        return [tensordict.get(k) for k in self.qvalue_network.in_keys if k != action]

    def critic_value(self, inputs, action) -> torch.Tensor:
        """Q(inputs, action), [B, 1], of the critic whose parameters are swapped in. In
        float32 the critic's own forward; in bfloat16 its layers but the last under
        autocast, the last (256 -> 1) on the float32 features: bfloat16 keeps 8 significant
        bits, so a Q of 50 rounded to it would be off by up to 0.125."""
        critic = self.qvalue_network.module  # TorchRL's MLP: concatenates its inputs
        if not self.half_precision:
            return critic(*inputs, action)
        *hidden, head = critic
        x = torch.cat([*inputs, action], -1)
        with self.autocast():
            for layer in hidden:
                x = layer(x)
        return head(x.float())

    def actor_loss(self, tensordict):
        action = self.actor_action(tensordict, self.actor_network_params)
        q1_params = self.qvalue_network_params[0].detach()
        with q1_params.to_module(self.qvalue_network, preserve_module_state=False):
            value = self.critic_value(self.critic_inputs(tensordict), action).squeeze(-1)
        return -value.mean(), {"state_action_value_actor": value.detach()}

    def value_loss(self, tensordict):
        keys = self.tensor_keys
        action = tensordict.get(keys.action)
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )
        with torch.no_grad():
            next_action = self.actor_action(
                tensordict.get("next"), self.target_actor_network_params
            )
            next_action = (next_action + noise).clamp(self.min_action, self.max_action)
            next_inputs = self.critic_inputs(tensordict.get("next"))
            next_q = None
            for params in self.target_qvalue_network_params.unbind(0):
                with params.to_module(self.qvalue_network, preserve_module_state=False):
                    q = self.critic_value(next_inputs, next_action)
                next_q = q if next_q is None else torch.minimum(next_q, q)
            target = self.value_estimator.value_estimate(tensordict, next_value=next_q)
        inputs = self.critic_inputs(tensordict)
        loss, td_errors = 0.0, []
        for params in self.qvalue_network_params.unbind(0):
            with params.to_module(self.qvalue_network, preserve_module_state=False):
                q = self.critic_value(inputs, action)
            loss = loss + distance_loss(q, target, loss_function=self.loss_function).mean()
            td_errors.append((q.detach() - target).squeeze(-1).pow(2))
        return loss, {"td_error": torch.stack(td_errors)}


def make_loss(
    cfg: TD3Config, actor, qvalue, env_config: EnvConfig, loss_class: type[TD3Loss] | None = None
):
    """``TD3Loss`` (twin critics, clipped double-Q target, target-policy smoothing) with a
    TD(0) target, and its ``SoftUpdate`` (Polyak ``tau``) for the target networks.
    ``loss_class``: ``LeanTD3Loss`` by default (the same losses, less overhead), or
    ``TD3Loss``, TorchRL's own, for the benchmark's naive variant.

    Loss function ``l2``: Fujimoto et al. regress the critics with the squared error
    (TorchRL's default is smooth L1)."""
    loss_class = loss_class or LeanTD3Loss
    if cfg.critic_sees_person and not issubclass(loss_class, LeanTD3Loss):
        raise ValueError(
            "critic_sees_person needs LeanTD3Loss: TD3Loss hands its critics only the actor's "
            "inputs and action, not human_0's observation"
        )
    loss = loss_class(
        actor_network=actor,
        qvalue_network=qvalue,
        action_spec=action_spec(env_config, cfg.goal_box),
        num_qvalue_nets=2,
        policy_noise=cfg.policy_noise,
        noise_clip=cfg.noise_clip,
        loss_function="l2",
        delay_actor=True,
        delay_qvalue=True,
        deactivate_vmap=not cfg.vmap_critics,
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
    if cfg.matmul_dtype == "bfloat16":
        if not isinstance(loss, LeanTD3Loss):
            raise ValueError("matmul_dtype='bfloat16' needs LeanTD3Loss (TD3Loss has no autocast)")
        loss.half_precision = True
        if not native_bfloat16():
            warnings.warn(
                "matmul_dtype='bfloat16' on a CPU without AVX512-BF16 or AMX: its bfloat16 "
                "products are emulated and slower than float32",
                stacklevel=2,
            )
    return loss, SoftUpdate(loss, tau=cfg.tau)


def native_bfloat16() -> bool:
    """Whether this CPU multiplies bfloat16 natively (AVX512-BF16 or AMX tiles), as
    PyTorch's CPU capability checks report it (private helpers: False where absent)."""
    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in checks)


def make_optimizers(cfg: TD3Config, loss: TD3Loss):
    """Adam for the actor and for both critics (one optimiser over the twin parameters)."""
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    kind = {"fused": True} if cfg.fused_adam else {}
    return (
        torch.optim.Adam(actor_params, lr=cfg.actor_lr, **kind),
        torch.optim.Adam(critic_params, lr=cfg.critic_lr, **kind),
    )


# -- data ---------------------------------------------------------------------------------
def make_replay_buffer(cfg: TD3Config) -> TensorDictReplayBuffer:
    """Uniform replay in memory (``LazyTensorStorage``: allocated at the first write, from the
    first transition's shapes); no prefetch thread (two cores are busy already). The run
    folder saves it with ``dumps`` (memory-mapped files) and resume ``loads`` it."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.buffer_size),
        sampler=RandomSampler(),
        batch_size=cfg.batch_size,
    )


def make_collector(
    cfg: TD3Config, env: EnvBase, policy, frames: int, init_random_frames: int = 0
) -> Collector:
    """An in-process ``Collector`` of ``frames`` steps in batches of ``frames_per_batch``;
    the first ``init_random_frames`` steps take uniformly random actions. Exploration noise
    is on (``ExplorationType.RANDOM``). In-process by default: the training runs here share
    two cores, and a collector process (``make_process_collector``) pays only when a core is
    free (``experiments/td3/collector_process_vs.py``)."""
    return Collector(
        env,
        policy,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=frames,
        init_random_frames=init_random_frames,
        exploration_type=ExplorationType.RANDOM,
        auto_register_policy_transforms=False,  # an MLP actor needs no InitTracker
    )


# -- scale ----------------------------------------------------------------------------------
def make_batched_env(env_config: EnvConfig, num_envs: int, person=None) -> EnvBase:
    """``num_envs`` robot envs stepped together in one process (``BatchedRobotTorchRLEnv``,
    ``batch_size=[num_envs]``), with ``make_env``'s transforms; ``person`` (default: the
    scripted person) walks human_0 in all of them."""
    from fa_marl.envs.batched_faces import BatchedRobotTorchRLEnv

    base = BatchedRobotTorchRLEnv(env_config, num_envs, person=person)
    return TransformedEnv(base, Compose(RewardSum(), StepCounter()))


def env_factory(
    env_config: EnvConfig,
    num_envs: int,
    action_repeat: int,
    person=None,
    human_observation: bool = False,
):
    """A picklable function building the training env in another process: ``make_env``'s
    single env (holding each action ``action_repeat`` steps; ``human_observation`` for an
    asymmetric critic) or, with ``num_envs`` > 1, ``make_batched_env``'s."""
    import functools

    if num_envs > 1:
        return functools.partial(make_batched_env, env_config, num_envs, person)
    return functools.partial(make_env, env_config, action_repeat, person, human_observation)


def make_process_collector(
    cfg: TD3Config,
    env_config: EnvConfig,
    policy,
    frames: int,
    seed: int,
    init_random_frames: int = 0,
    person=None,
):
    """``cfg.collector_process``: TorchRL's ``MultiAsyncCollector`` with one worker process
    stepping the training env (``env_factory``) while the learner updates; ``frames`` in
    batches of ``cfg.frames_per_batch``, the first ``init_random_frames`` random.

    Reproducible: the worker's env and torch RNG are seeded with ``seed``
    (``set_seed``); the weights reach the worker only when a batch arrives, before the
    next one is started (``update_at_each_batch``), into the worker's own copy
    (``SharedMemWeightSyncScheme(atomic=True)``, acknowledged). So batch k+1 is collected
    with the weights of the moment batch k arrived: a lag of one batch, always the same."""
    from torchrl.collectors import MultiAsyncCollector
    from torchrl.weight_update import SharedMemWeightSyncScheme

    collector = MultiAsyncCollector(
        [env_factory(env_config, cfg.num_envs, cfg.action_repeat, person, cfg.critic_sees_person)],
        policy,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=frames,
        init_random_frames=init_random_frames,
        exploration_type=ExplorationType.RANDOM,
        update_at_each_batch=True,
        weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
        auto_register_policy_transforms=False,
    )
    collector.set_seed(seed)
    return collector


def make_ray_collector(
    cfg: TD3Config,
    env_config: EnvConfig,
    policy,
    frames: int,
    num_collectors: int = 2,
    envs_per_collector: int = 1,
    ray_address: str | None = None,
    init_random_frames: int = 0,
    person=None,
):
    """TorchRL's ``RayCollector``: ``num_collectors`` remote ``Collector``s (one CPU each),
    each on ``envs_per_collector`` batched envs (1: ``make_env``'s single env, holding each
    action ``cfg.action_repeat`` steps), yielding ``cfg.frames_per_batch`` frames per batch
    (synchronised: one batch from every collector), ``frames`` in all, the first
    ``init_random_frames`` random; ``person`` (default the scripted one) walks human_0
    remotely. Call ``update_policy_weights_()`` before iterating and after each update to
    ship the learner's weights. Ray: the cluster at ``ray_address`` (or ``RAY_ADDRESS``),
    else a local Ray started with ``num_collectors`` CPUs (one already running is used)."""
    import os

    from fa_marl.common.ray_backend import import_ray

    import_ray()  # a clear error when the ray extra is missing
    from torchrl.collectors.distributed import RayCollector

    make = env_factory(
        env_config, envs_per_collector, cfg.action_repeat, person, cfg.critic_sees_person
    )
    address = ray_address or os.environ.get("RAY_ADDRESS")
    init = {"address": address} if address else {"num_cpus": num_collectors}
    return RayCollector(
        [make] * num_collectors,
        policy,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=frames,
        init_random_frames=init_random_frames,
        sync=True,
        exploration_type=ExplorationType.RANDOM,
        collector_kwargs={"auto_register_policy_transforms": False},
        ray_init_config={**init, "include_dashboard": False, "log_to_driver": False},
        remote_configs={"num_cpus": 1, "num_gpus": 0, "memory": 1024**3},
    )


def make_people(cfg: TD3Config, env_config: EnvConfig):
    """The training envs' people (None: the scripted person): in batched envs the first
    ``adversary_envs`` adversarial (``MixedPeople``); in one env the adversary in a share
    ``adversary_fraction`` of the episodes (``EpisodeMixedPeople``)."""
    if not (cfg.adversary_envs or cfg.adversary_fraction):
        return None
    from fa_marl.algos.adversary.policy import AdversaryPerson, EpisodeMixedPeople, MixedPeople

    adversary = AdversaryPerson(env_config, checkpoint=cfg.adversary_checkpoint)
    if cfg.adversary_fraction:
        return EpisodeMixedPeople(env_config, adversary, cfg.adversary_fraction)
    return MixedPeople(env_config, adversary, cfg.adversary_envs)
