"""PPO for the adversarial person: collect, advantage, update, evaluate, checkpoint; resumable.

The pieces are TorchRL's: ``Collector`` on ``AdversaryTorchRLEnv`` (N batched envs, the
fixed robot ``cfg.robot`` inside), a ``ProbabilisticActor`` with a ``TanhNormal`` over human_0's
velocity actions, a ``ValueOperator`` critic, ``GAE``, ``ClipPPOLoss``, a
``TensorDictReplayBuffer`` sampling minibatches without replacement.

The run is cut into segments of ``eval_interval`` frames, as TD3's: each segment re-seeds
the training envs' scenario streams and starts a fresh collector (the episodes in progress
are cut off, their last step bootstrapped); at its end the deterministic person (the mean
action) walks the ``eval_suite`` against that robot and the run folder gets a
checkpoint. A resumed run restarts at the last checkpoint's segment and equals an
uninterrupted one.

Run folder (``TrainingRun``'s layout plus)::

    eval.csv           per evaluation: frames, the robot's front-zone fraction and
                       return against this person, the person's route completion, score
    train.csv          per PPO iteration: frames, mean adversarial reward per step, the
                       robot's mean front-zone fraction, episodes ended, routes completed
"""

from __future__ import annotations

import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import SamplerWithoutReplacement
from torchrl.envs import ExplorationType
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from fa_marl.algos.adversary.config import AdversaryConfig
from fa_marl.algos.adversary.env import AdversaryTorchRLEnv
from fa_marl.envs.observation import human_layout
from fa_marl.training import TrainingRun, evaluate_policy, progress_bar
from fa_marl.training.records import append_rows, rng_state, set_rng_state, truncate_rows

PAYLOAD_FORMAT = "fa_marl.adversary.actor/1"
EVAL_FIELDS = ("front_zone_frac", "return", "person_collision", "completion", "score")


def make_actor(
    cfg: AdversaryConfig,
    obs_size: int,
    obs_key: NestedKey = "observation",
    action_key: NestedKey = "action",
) -> ProbabilisticActor:
    """observation -> MLP (tanh) -> (loc, scale) -> TanhNormal in [-1, 1]^2. The keys do not
    change the weights' names: one state dict fits both faces."""
    net = nn.Sequential(
        MLP(
            in_features=obs_size,
            out_features=4,
            num_cells=list(cfg.hidden_sizes),
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(),
    )
    key = (action_key,) if isinstance(action_key, str) else tuple(action_key)
    group = key[:-1]  # () for the single face, ("human",) for the multi-agent ones
    module = TensorDictModule(net, in_keys=[obs_key], out_keys=[(*group, "loc"), (*group, "scale")])
    return ProbabilisticActor(
        module,
        in_keys=[(*group, "loc"), (*group, "scale")],
        out_keys=[key],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=(*group, f"{key[-1]}_log_prob"),  # TorchRL's default name
        default_interaction_type=ExplorationType.RANDOM,
    )


def _value_mlp(cfg: AdversaryConfig, in_features: int) -> MLP:
    return MLP(
        in_features=in_features,
        out_features=1,
        num_cells=list(cfg.hidden_sizes),
        activation_class=nn.Tanh,
    )


def make_critic(cfg: AdversaryConfig, obs_size: int) -> ValueOperator:
    return ValueOperator(_value_mlp(cfg, obs_size), in_keys=["observation"])


@dataclass
class Pieces:
    """What one face of the adversary's task hands the PPO loop."""

    env: Any  #: a TorchRL env, batch [N]
    policy: Any  #: the collector's policy (writes every action the env reads)
    actor: ProbabilisticActor  #: the learned person (the loss's actor)
    critic: ValueOperator
    keys: dict[str, NestedKey]  #: ClipPPOLoss / GAE keys (empty: TorchRL's defaults)
    group: tuple[str, ...]  #: where the person's reward and infos sit: () or ("human",)


def make_pieces(cfg: AdversaryConfig, env_config, robot: Any = None) -> Pieces:
    """The env, policy, actor and critic of ``cfg.face`` (see ``AdversaryConfig.face``),
    with ``robot`` (default: ``cfg.robot_policy()``) driving robot_0."""
    obs_size = human_layout(env_config).size
    robot = robot if robot is not None else cfg.robot_policy()
    if cfg.face == "single":
        env = AdversaryTorchRLEnv(
            env_config,
            cfg.num_envs,
            robot=robot,
            reward=cfg.reward_terms(),
            residual=cfg.residual,
        )
        actor = make_actor(cfg, obs_size)
        return Pieces(env, actor, actor, make_critic(cfg, obs_size), {}, ())
    from tensordict.nn import TensorDictSequential

    from fa_marl.algos.adversary import marl
    from fa_marl.envs.observation import robot_layout

    H = marl.HUMAN
    env = marl.make_multi_agent_env(env_config, cfg.num_envs, cfg.reward_terms(), cfg.face)
    action = (H, "correction") if cfg.residual else (H, "action")
    actor = make_actor(cfg, obs_size, (H, "observation"), action)
    modules = [marl.robot_module(robot)]
    if cfg.residual:
        scripted, combine = marl.residual_modules(env_config)
        modules += [scripted, actor, combine]
    else:
        modules.append(actor)
    if cfg.centralised_critic:
        size = obs_size + robot_layout(env_config).size
        critic = ValueOperator(
            marl.CentralisedValue(_value_mlp(cfg, size)),
            in_keys=[(H, "observation"), (marl.ROBOT, "observation")],
            out_keys=[(H, "state_value")],
        )
    else:
        critic = ValueOperator(
            _value_mlp(cfg, obs_size),
            in_keys=[(H, "observation")],
            out_keys=[(H, "state_value")],
        )
    keys = {
        "action": action,
        "sample_log_prob": (H, f"{action[-1]}_log_prob"),
        "reward": (H, "reward"),
        "done": (H, "done"),
        "terminated": (H, "terminated"),
        "value": (H, "state_value"),
        "advantage": (H, "advantage"),
        "value_target": (H, "value_target"),
    }
    return Pieces(env, TensorDictSequential(*modules), actor, critic, keys, (H,))


def policy_payload(cfg: AdversaryConfig, actor) -> dict[str, Any]:
    """What the ``adversary`` person policy loads (tensors and plain values only)."""
    return {
        "format": PAYLOAD_FORMAT,
        "hidden_sizes": list(cfg.hidden_sizes),
        "residual": bool(cfg.residual),
        "actor": {k: v.detach().clone() for k, v in actor.state_dict().items()},
    }


def segment_seed(seed: int, segment: int) -> int:
    return 2_000_003 * (seed + 1) + 7927 * segment


def evaluate_person(cfg: AdversaryConfig, actor, robot: Any = None) -> dict[str, float]:
    """The robot (``robot``, default ``cfg.robot_policy()``) on ``eval_suite`` against the
    deterministic person (the training randomness is left as found)."""
    from fa_marl.algos.adversary.policy import AdversaryPerson

    person = AdversaryPerson.from_payload(cfg.env_config(), policy_payload(cfg, actor))
    if cfg.robot == "heuristic":  # the registered policy (HeuristicRobot only serves N envs)
        robot = "heuristic"
    elif robot is None:
        robot = cfg.robot_policy()
    results = evaluate_policy(
        robot,
        cfg.eval_suite,
        episodes=cfg.eval_episodes,
        env_overrides=cfg.eval_overrides,
        person=person,
    )
    metrics = {
        key: float(np.mean([r.metrics[key] for r in results]))
        for key in ("front_zone_frac", "return", "person_collision")
    }
    metrics["completion"] = float(np.mean([r.end_reason == "route_end" for r in results]))
    # a lower front zone is the adversary's aim; routes it fails to finish cost it
    metrics["score"] = -metrics["front_zone_frac"] - 2.0 * max(0.0, 0.9 - metrics["completion"])
    return metrics


def train(
    cfg: AdversaryConfig,
    out: str | os.PathLike,
    *,
    command: str | None = None,
    progress: bool | None = None,
    restart: bool = False,
    max_segments: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train (or resume) an adversary run in ``out``; return its counters."""
    from fa_marl.algos.checkpointed import layout_record
    from fa_marl.envs.follow_ahead import HUMAN_AGENT

    torch.set_num_threads(cfg.threads)
    env_config = cfg.env_config()
    robot = cfg.robot_policy()  # refused (ConfigError, CheckpointError) before any file
    # ``frames`` is the budget, not part of what defines the run: a finished run can be
    # extended by resuming it with a larger --frames (everything else must match).
    defining = {k: v for k, v in cfg.to_dict().items() if k != "frames"}
    run = TrainingRun(
        out,
        method="adversary",
        config=defining,
        env_config=env_config,
        seed=cfg.seed,
        command=command,
        restart=restart,
        manifest_extra={"layout": layout_record(env_config, HUMAN_AGENT)},
    )
    out = run.dir
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    pieces = make_pieces(cfg, env_config, robot)
    env, actor, critic = pieces.env, pieces.actor, pieces.critic
    advantage = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic, average_gae=True)
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=cfg.clip_epsilon,
        entropy_bonus=cfg.entropy_coeff > 0,
        entropy_coeff=cfg.entropy_coeff,
        critic_coeff=cfg.critic_coeff,
        loss_critic_type="smooth_l1",
    )
    if pieces.keys:
        loss.set_keys(**pieces.keys)
        advantage.set_keys(
            **{k: v for k, v in pieces.keys.items() if k not in ("action", "sample_log_prob")}
        )
    optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.learning_rate)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.frames_per_batch),
        sampler=SamplerWithoutReplacement(),
        batch_size=cfg.minibatch_size,
    )
    counters = {"frames": 0, "segment": 0, "updates": 0}
    saved = run.load_latest(weights_only=False)  # our own file: RNG states are not tensors
    if saved is not None:
        loss.load_state_dict(saved["loss"])
        optimizer.load_state_dict(saved["optimizer"])
        counters = dict(saved["counters"])
        set_rng_state(saved["rng"])
        for name in ("eval.csv", "train.csv"):
            truncate_rows(out / name, counters["frames"])
        log(f"resuming {out} at {counters['frames']} frames (segment {counters['segment']})")
    else:
        for name in ("eval.csv", "train.csv"):
            (out / name).unlink(missing_ok=True)

    def evaluate_now() -> dict[str, float]:
        start = time.perf_counter()
        metrics = evaluate_person(cfg, actor, robot)
        append_rows(
            out / "eval.csv", ["frames", *EVAL_FIELDS], [{"frames": counters["frames"], **metrics}]
        )
        run.log(counters["frames"], **{f"eval/{k}": v for k, v in metrics.items()})
        log(
            f"frames {counters['frames']}: {cfg.robot} front zone {metrics['front_zone_frac']:.3f} "
            f"against the person, completion {metrics['completion']:.2f} "
            f"({time.perf_counter() - start:.1f} s)"
        )
        return metrics

    def checkpoint(metrics: dict[str, float]) -> None:
        state = {
            "loss": loss.state_dict(),
            "actor": policy_payload(cfg, actor),  # the current person (best.pt: the best)
            "optimizer": optimizer.state_dict(),
            "counters": dict(counters),
            "rng": rng_state(),
        }
        run.save(
            state,
            step=counters["frames"],
            env_steps=counters["frames"],
            score=metrics["score"],
            export=policy_payload(cfg, actor),
            evaluation={"suite": cfg.eval_suite, **metrics},
        )

    if saved is None:
        checkpoint(evaluate_now())
    bar = progress_bar(
        cfg.frames,
        initial=counters["frames"],
        desc=f"adversary seed {cfg.seed}",
        unit="frame",
        disable=None if progress is None else not progress,
    )
    segments_done = 0
    try:
        while counters["frames"] < cfg.frames:
            if max_segments is not None and segments_done >= max_segments:
                break
            env.set_seed(segment_seed(cfg.seed, counters["segment"]))
            frames_now = min(cfg.eval_interval, cfg.frames - counters["frames"])
            collector = Collector(
                env,
                pieces.policy,
                frames_per_batch=cfg.frames_per_batch,
                total_frames=frames_now,
                exploration_type=ExplorationType.RANDOM,
                auto_register_policy_transforms=False,
            )
            for batch in collector:  # [N, T]
                counters["frames"] += batch.numel()
                stats = _batch_stats(batch, pieces.group)
                with torch.no_grad():
                    advantage(batch)
                buffer.empty()
                buffer.extend(batch.reshape(-1))
                totals = []
                for _ in range(cfg.epochs):
                    for _ in range(cfg.frames_per_batch // cfg.minibatch_size):
                        parts = loss(buffer.sample())
                        total = parts["loss_objective"] + parts["loss_critic"]
                        entropy = parts.get("loss_entropy", None)
                        if entropy is not None:
                            total = total + entropy
                        optimizer.zero_grad()
                        total.backward()
                        nn.utils.clip_grad_norm_(loss.parameters(), cfg.max_grad_norm)
                        optimizer.step()
                        counters["updates"] += 1
                        totals.append(total.detach())
                loss_value = torch.stack(totals).mean().item()
                run.check_finite({"ppo": loss_value}, counters["frames"])
                append_rows(
                    out / "train.csv",
                    ["frames", "loss", *stats],
                    [{"frames": counters["frames"], "loss": loss_value, **stats}],
                )
                run.log(counters["frames"], **{f"train/{k}": v for k, v in stats.items()})
                bar.update(batch.numel())
            collector.shutdown(close_env=False)
            counters["segment"] += 1
            checkpoint(evaluate_now())
            segments_done += 1
    finally:
        bar.close()
        run.close()
        env.close(raise_if_closed=False)
    return {**counters, "wall_time_s": run.wall_time_s(), "best_score": run.best_score}


def _batch_stats(batch, group: tuple[str, ...] = ()) -> dict[str, float]:
    """Per-iteration figures; the person's reward and infos under ``group``."""
    done = batch["next", "done"].reshape(-1)
    info = batch["next", (*group, "info")]
    return {
        "reward_per_step": float(batch["next", (*group, "reward")].mean()),
        "robot_front_zone": float(info["in_front_zone"].mean()),
        "episodes_ended": float(done.sum()),
        "routes_completed": float((info["route_done"].reshape(-1) * done).sum()),
    }
