"""TD3's training loop: collect, store, update, evaluate, checkpoint; resumable.

Reads top to bottom like TorchRL's ``sota-implementations/td3/td3.py``; the pieces come from
``fa_marl.algos.td3.factories``, the run folder from ``fa_marl.training.TrainingRun``. The
loop does not know about the command line.

The run is cut into *segments* of ``eval_interval`` real environment steps. Each segment
re-seeds the training env's scenario stream (``seed``, segment index) and starts a fresh
``Collector`` on it (the episode in progress at a segment's end is cut off, as a time limit
would: its last transition is stored as not terminated, so the critic still bootstraps
from it). At a segment's end the deterministic policy is evaluated on ``eval_suite`` and the
run folder gets an atomic checkpoint. So a resumed run restarts exactly where a checkpoint
left it, and equals an uninterrupted one (tested). With ``ray_collectors`` each segment's
frames come from a ``RayCollector`` instead (remote envs, the same segments and
checkpoints; not reproduced by another number of collectors); with ``collector_process``
from a ``MultiAsyncCollector`` whose one worker process steps the env while the loop
updates (reproduced: the weights travel between batches, the worker is seeded per segment).

Run folder (``out``; ``TrainingRun``'s layout plus TD3's own files)::

    config.json, sessions.json      the run's config (compared on resume) and its starts
    checkpoints/last.pt + .json     the resume state: networks, targets, optimisers,
                                    counters, RNG states, the replay folder's name
    checkpoints/best.pt + .json     the actor that scored best on ``eval_suite`` (mean
                                    return), with its manifest: what ``td3`` /
                                    ``td3-velocity`` load with ``checkpoint=PATH``
    csv/scalars/..., tensorboard/   curves (TorchRL's CSVLogger / TensorboardLogger)
    replay_NNNN/                    the replay buffer at the last checkpoint
                                    (``ReplayBuffer.dumps``)
    eval.csv                        per evaluation: frames, mean return, front zone, ...
    eval_episodes.csv               per evaluated episode: frames, person, episode, its own
                                    return, front zone, collisions (never running sums)
    train_episodes.csv              per training episode: frames at its end, return, length

A NaN or infinite loss stops the run (``NonFiniteLossError``) before anything is written,
so the last good checkpoint stays as it was.
"""

from __future__ import annotations

import copy
import os
import random
import shutil
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.config import TD3Config
from fa_marl.training import NonFiniteLossError, TrainingRun, evaluate_policy, progress_bar
from fa_marl.training.records import append_rows, rng_state, set_rng_state, truncate_rows

EVAL_FIELDS = (
    "return",
    "front_zone_frac",
    "obstacle_collision",
    "person_collision",
    "lost",
    "success",
    "length",
)


#: the NaN guard's error (``fa_marl.training``), re-exported under the loop's name
TrainingDiverged = NonFiniteLossError


# -- one TD3 update -----------------------------------------------------------------------
def make_update(loss, optimizer_actor, optimizer_critic, target_updater) -> Callable:
    """``update(batch, update_actor, update_targets=None) -> (critic loss, actor loss or
    None)``: one critic step on the twin critics and, every ``policy_delay``-th call (the
    caller decides), one actor step followed by the Polyak update of all target networks
    (Fujimoto et al., Alg. 1). ``update_targets`` (default: ``update_actor``) runs the Polyak
    update without an actor step: while the actor is held (``actor_warmup_frames``) the
    target critics must still follow the critics, or the critics would learn against their
    random initial targets."""

    def update(batch, update_actor: bool, update_targets: bool | None = None):
        if update_targets is None:
            update_targets = update_actor
        q_loss, _ = loss.value_loss(batch)
        q_loss.backward()
        optimizer_critic.step()
        optimizer_critic.zero_grad(set_to_none=True)
        actor_loss = None
        if update_actor:
            actor_loss, _ = loss.actor_loss(batch)
            actor_loss.backward()
            optimizer_actor.step()
            optimizer_actor.zero_grad(set_to_none=True)
        if update_targets:
            target_updater.step()
        return q_loss.detach(), None if actor_loss is None else actor_loss.detach()

    return update


def learn_from_batch(batch, replay_buffer, update, state: dict, cfg: TD3Config):
    """Store one collector batch (only ``STORED_KEYS``) and, once ``init_random_frames``
    steps are in, run ``utd_ratio`` updates per stored step, the actor every
    ``policy_delay``-th once ``actor_warmup_frames`` more steps are in. Returns the mean
    (critic, actor) losses, or None before learning."""
    if cfg.action_repeat > 1:
        batch.set(F.STEPS_KEY, F.real_steps(batch))
    stored = batch.select(*F.stored_keys(cfg))
    if cfg.termination_reward or cfg.obstacle_collision_reward or cfg.obstacle_proximity_cost:
        stored = F.with_training_rewards(
            batch,
            stored,
            cfg.termination_reward,
            cfg.obstacle_collision_reward,
            cfg.obstacle_proximity_cost,
            cfg.obstacle_proximity_margin,
        )
    replay_buffer.extend(stored)
    if state["frames"] < cfg.init_random_frames or len(replay_buffer) < cfg.batch_size:
        return None
    q_losses, actor_losses = [], []
    actor_learns = state["frames"] >= cfg.init_random_frames + cfg.actor_warmup_frames
    for _ in range(int(batch.numel() * cfg.utd_ratio)):
        state["updates"] += 1
        delayed = state["updates"] % cfg.policy_delay == 0
        q_loss, actor_loss = update(replay_buffer.sample(), actor_learns and delayed, delayed)
        q_losses.append(q_loss)
        if actor_loss is not None:
            actor_losses.append(actor_loss)
    q_mean = torch.stack(q_losses).mean().item()
    a_mean = torch.stack(actor_losses).mean().item() if actor_losses else 0.0
    return q_mean, a_mean


# -- evaluation ---------------------------------------------------------------------------
def evaluate_actor(actor, cfg: TD3Config, workers: int = 1):
    """The deterministic actor (no exploration noise) on ``cfg.eval_suite``, once per person
    of ``cfg.eval_people``: a list of (person, ``EpisodeResult``) (``.metrics`` per episode).
    The global RNG states are left as found, so evaluating does not change the training run."""
    from fa_marl.algos.td3.policy import TD3PrivilegedPolicy, policy_for_mode

    kind = TD3PrivilegedPolicy if cfg.actor_sees_person else policy_for_mode(cfg.mode)
    policy = kind.from_actor(cfg.eval_config(), copy.deepcopy(actor), cfg.action_repeat)
    results = []
    for person in cfg.eval_people:
        walker = None
        if person == "adversary":
            from fa_marl.algos.adversary.policy import AdversaryPerson

            walker = AdversaryPerson(cfg.eval_config(), checkpoint=cfg.adversary_checkpoint)
        episodes = evaluate_policy(
            policy,
            cfg.eval_suite,
            episodes=cfg.eval_episodes,
            env_overrides=cfg.eval_overrides,
            workers=workers,
            person=walker,
        )
        results += [(person, r) for r in episodes]
    return results


def initial_actor(cfg: TD3Config, env_config):
    """The actor of ``cfg.init_actor``, loaded and checked (manifest hash, action mode,
    observation layout) as the policy loads it; its layer sizes must be ``cfg``'s."""
    from fa_marl.algos.checkpointed import CheckpointMismatchError
    from fa_marl.algos.td3.policy import policy_for_mode

    policy = policy_for_mode(cfg.mode)(env_config, checkpoint=cfg.init_actor)
    sizes = [m.out_features for m in policy.actor.modules() if isinstance(m, torch.nn.Linear)]
    if tuple(sizes[:-1]) != tuple(cfg.hidden_sizes):
        raise CheckpointMismatchError(
            f"init_actor {cfg.init_actor} has hidden layers {sizes[:-1]}, the run "
            f"{list(cfg.hidden_sizes)}"
        )
    return policy.actor


#: what a run started from another run's agent (``init_agent``) must share with it
AGENT_DEFINING = (
    "mode",
    "hidden_sizes",
    "goal_box",
    "action_repeat",
    "critic_sees_person",
    "actor_sees_person",
)


def initial_agent(cfg: TD3Config) -> dict[str, Any]:
    """The loss (actor, twin critics, targets) and Adam states of the last checkpoint of the
    TD3 run folder ``cfg.init_agent``, after checking its manifest and that the run
    shares ``AGENT_DEFINING`` with ``cfg``."""
    import json
    from pathlib import Path

    from fa_marl.algos.checkpointed import CheckpointMismatchError
    from fa_marl.common.manifest import (
        CheckpointError,
        manifest_path,
        read_manifest,
        verify_checkpoint,
    )
    from fa_marl.training.run import CHECKPOINT_FORMAT

    folder = Path(cfg.init_agent)
    config_file, last = folder / "config.json", folder / "checkpoints" / "last.pt"
    if not (config_file.is_file() and last.is_file()):
        raise CheckpointError(
            f"init_agent {folder} is not a TD3 run folder (needs config.json and "
            "checkpoints/last.pt)"
        )
    record = json.loads(config_file.read_text())
    theirs = record.get("train_config", {})
    if record.get("method") != "td3":
        raise CheckpointMismatchError(f"init_agent {folder} is a {record.get('method')} run")
    ours, defaults = cfg.to_dict(), TD3Config().to_dict()
    theirs = {k: theirs.get(k, defaults[k]) for k in AGENT_DEFINING}  # a field added since
    differ = [f"{k}: {theirs[k]} vs {ours[k]}" for k in AGENT_DEFINING if theirs[k] != ours[k]]
    if differ:
        raise CheckpointMismatchError(
            f"init_agent {folder} differs from this run in " + "; ".join(differ)
        )
    verify_checkpoint(last, read_manifest(manifest_path(last)))
    saved = torch.load(last, map_location="cpu", weights_only=False)  # our own file
    if not isinstance(saved, dict) or saved.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{last} is not a {CHECKPOINT_FORMAT} file")
    state = saved["state"]
    return {k: state[k] for k in ("loss", "optimizer_actor", "optimizer_critic")}


def segment_seed(seed: int, segment: int) -> int:
    """The scenario-stream seed of one segment (a pure function: resume needs it)."""
    return 1_000_003 * (seed + 1) + 7919 * segment


def policy_payload(cfg: TD3Config, actor) -> dict[str, Any]:
    """What a shipped or run-folder policy file holds (tensors and plain values only, so
    ``torch.load(weights_only=True)`` reads it)."""
    from fa_marl.algos.td3.policy import PAYLOAD_FORMAT

    return {
        "format": PAYLOAD_FORMAT,
        "mode": cfg.mode,
        "hidden_sizes": list(cfg.hidden_sizes),
        "action_repeat": cfg.action_repeat,
        "goal_box": None if cfg.goal_box is None else list(cfg.goal_box),
        "actor_sees_person": cfg.actor_sees_person,
        "actor": {k: v.detach().clone() for k, v in actor.state_dict().items()},
    }


# -- the loop -----------------------------------------------------------------------------
def train(
    cfg: TD3Config,
    out: str | os.PathLike,
    *,
    command: str | None = None,
    progress: bool | None = None,
    restart: bool = False,
    max_segments: int | None = None,
    log: Callable[[str], None] = print,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Train (or resume) a TD3 run in the folder ``out``; return its counters.

    ``max_segments`` stops after that many segments in this call (tests, time-boxed jobs):
    calling again resumes. A folder holding another config is refused (``RunConfigMismatch``
    naming the differences) unless ``restart``. ``ray_address``: the Ray cluster of
    ``cfg.ray_collectors`` (default ``RAY_ADDRESS``, else a local Ray).
    """
    from fa_marl.algos.checkpointed import layout_record

    torch.set_num_threads(cfg.threads)
    env_config = cfg.env_config()
    # ``frames`` is the budget and ``keep_evaluated`` what is written, not part of what
    # defines the run: a finished run can be extended by resuming it with a larger
    # --frames (everything else must match); a field added since a run was made reads as
    # its default (the behaviour before the field existed).
    outside = ("frames", "keep_evaluated")
    defining = {k: v for k, v in cfg.to_dict().items() if k not in outside}
    run = TrainingRun(
        out,
        method="td3",
        config=defining,
        config_defaults={k: v for k, v in TD3Config().to_dict().items() if k not in outside},
        env_config=env_config,
        seed=cfg.seed,
        command=command,
        restart=restart,
        manifest_extra={"layout": layout_record(env_config)},
    )
    out = run.dir

    # The pieces, all TorchRL's.
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    people = F.make_people(cfg, env_config)
    if cfg.ray_collectors or cfg.collector_process:
        env = None  # the remote collectors or the worker process build their own
    elif cfg.num_envs == 1:
        env = F.make_env(env_config, cfg.action_repeat, people, cfg.critic_sees_person)
    else:
        env = F.make_batched_env(env_config, cfg.num_envs, people)
    actor, qvalue, explore = F.make_agent(cfg, env_config)
    if cfg.init_actor is not None:  # before the loss copies the actor into its target
        actor.load_state_dict(initial_actor(cfg, env_config).state_dict())
    loss, target_updater = F.make_loss(cfg, actor, qvalue, env_config)
    optimizer_actor, optimizer_critic = F.make_optimizers(cfg, loss)
    replay_buffer = F.make_replay_buffer(cfg)
    update = make_update(loss, optimizer_actor, optimizer_critic, target_updater)
    noise = explore[1]

    counters = {"frames": 0, "updates": 0, "segment": 0}
    saved = run.load_latest(weights_only=False)  # our own file: RNG states are not tensors
    if saved is not None:
        loss.load_state_dict(saved["loss"])
        optimizer_actor.load_state_dict(saved["optimizer_actor"])
        optimizer_critic.load_state_dict(saved["optimizer_critic"])
        target_updater.load_state_dict(saved["target_updater"])
        noise.load_state_dict(saved["noise"])
        if saved["replay"] is not None:
            replay_buffer.loads(out / saved["replay"])
        counters = dict(saved["counters"])
        set_rng_state(saved["rng"])
        for name in ("eval.csv", "eval_episodes.csv", "train_episodes.csv"):
            truncate_rows(out / name, counters["frames"])
        log(f"resuming {out} at {counters['frames']} frames (segment {counters['segment']})")
    else:
        for name in ("eval.csv", "eval_episodes.csv", "train_episodes.csv"):
            (out / name).unlink(missing_ok=True)  # rows of a run that never checkpointed
        if cfg.init_agent is not None:
            start = initial_agent(cfg)
            loss.load_state_dict(start["loss"])
            optimizer_actor.load_state_dict(start["optimizer_actor"])
            optimizer_critic.load_state_dict(start["optimizer_critic"])
            log(f"started from the agent of {cfg.init_agent}")

    def evaluate_now() -> dict[str, float]:
        start = time.perf_counter()
        walked = evaluate_actor(actor, cfg)
        frames = counters["frames"]
        rows = [
            {
                "frames": frames,
                "person": person,
                "episode": r.index,
                **{k: r.metrics[k] for k in EVAL_FIELDS},
            }
            for person, r in walked
        ]
        append_rows(out / "eval_episodes.csv", ["frames", "person", "episode", *EVAL_FIELDS], rows)
        results = [r for _, r in walked]
        summary = {k: float(np.mean([r.metrics[k] for r in results])) for k in EVAL_FIELDS}
        append_rows(
            out / "eval.csv",
            ["frames", "updates", "wall_time_s", "episodes", *EVAL_FIELDS],
            [
                {
                    "frames": frames,
                    "updates": counters["updates"],
                    "wall_time_s": round(run.wall_time_s(), 1),
                    "episodes": len(results),
                    **summary,
                }
            ],
        )
        run.log(frames, **{f"eval/{k}": v for k, v in summary.items()})
        by_person = ""
        if len(cfg.eval_people) > 1:
            zones = {
                p: np.mean([r.metrics["front_zone_frac"] for q, r in walked if q == p])
                for p in cfg.eval_people
            }
            by_person = " (" + ", ".join(f"{p} {z:.3f}" for p, z in zones.items()) + ")"
        log(
            f"frames {frames}: {cfg.eval_suite} front zone {summary['front_zone_frac']:.3f}"
            f"{by_person}, "
            f"return {summary['return']:.1f}, obstacle coll {summary['obstacle_collision']:.2f}"
            f", person coll {summary['person_collision']:.2f} "
            f"({time.perf_counter() - start:.1f} s)"
        )
        return summary

    def checkpoint(summary: dict[str, float]) -> None:
        """The replay folder first, then ``last.pt`` naming it (atomic), then the older
        replay folders go: an interruption anywhere leaves a loadable checkpoint."""
        name = f"replay_{counters['segment']:04d}" if len(replay_buffer) else None
        if name is not None:
            tmp = out / f".{name}.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            replay_buffer.dumps(tmp)
            shutil.rmtree(out / name, ignore_errors=True)
            os.replace(tmp, out / name)
        state = {
            "loss": loss.state_dict(),
            "optimizer_actor": optimizer_actor.state_dict(),
            "optimizer_critic": optimizer_critic.state_dict(),
            "target_updater": target_updater.state_dict(),
            "noise": noise.state_dict(),
            "replay": name,
            "counters": dict(counters),
            "rng": rng_state(),
        }
        run.save(
            state,
            step=counters["frames"],
            env_steps=counters["frames"],
            score=summary["return"],
            export=policy_payload(cfg, actor),
            evaluation={"suite": cfg.eval_suite, **summary},
            keep_export=cfg.keep_evaluated,
        )
        for old in out.glob("replay_*"):
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)

    if saved is None:
        checkpoint(evaluate_now())  # the initial policy: the curve's first point

    bar = progress_bar(
        cfg.frames,
        initial=counters["frames"],
        desc=f"td3 {cfg.mode} seed {cfg.seed}",
        unit="frame",
        disable=None if progress is None else not progress,
    )
    segments_done = 0
    try:
        # Segments are planned in decisions of action_repeat steps each: a segment takes
        # eval_interval / action_repeat decisions, the first init_random_frames /
        # action_repeat of the run random. counters["frames"] counts the real env steps
        # (fewer than planned where an episode ends inside a held action).
        repeat = cfg.action_repeat
        while (planned := counters["segment"] * cfg.eval_interval) < cfg.frames:
            if max_segments is not None and segments_done >= max_segments:
                break
            decisions = -(-min(cfg.eval_interval, cfg.frames - planned) // repeat)
            random_decisions = max(0, cfg.init_random_frames - planned) // repeat
            seed = segment_seed(cfg.seed, counters["segment"])
            if cfg.ray_collectors:
                collector = F.make_ray_collector(
                    cfg,
                    env_config,
                    explore,
                    decisions,
                    num_collectors=cfg.ray_collectors,
                    envs_per_collector=cfg.num_envs,
                    ray_address=ray_address,
                    init_random_frames=random_decisions,
                    person=people,
                )
                collector.set_seed(seed)
                collector.update_policy_weights_()
            elif cfg.collector_process:
                collector = F.make_process_collector(
                    cfg,
                    env_config,
                    explore,
                    decisions,
                    seed,
                    init_random_frames=random_decisions,
                    person=people,
                )
            else:
                env.set_seed(seed)
                collector = F.make_collector(
                    cfg, env, explore, decisions, init_random_frames=random_decisions
                )
            for batch in collector:
                if batch.ndim == 2:  # batched envs [N, T]: time-major, so frames count in order
                    batch = batch.transpose(0, 1)
                batch = batch.reshape(-1)
                steps = F.real_steps(batch)
                frames_at = counters["frames"] + steps.cumsum(0)
                counters["frames"] = int(frames_at[-1])
                done = batch["next", "done"].squeeze(-1)
                if done.any():
                    ends = done.nonzero().squeeze(-1).tolist()
                    rows = [
                        {
                            "frames": int(frames_at[i]),
                            "return": float(batch["next", "episode_reward"][i]),
                            "length": int(batch["next", "info", "step"][i]),
                        }
                        for i in ends
                    ]
                    append_rows(out / "train_episodes.csv", ["frames", "return", "length"], rows)
                    for row in rows:
                        run.log(row["frames"], **{"train/episode_return": row["return"]})
                losses = learn_from_batch(batch, replay_buffer, update, counters, cfg)
                if losses is not None:
                    run.check_finite({"critic": losses[0], "actor": losses[1]}, counters["frames"])
                    run.log(counters["frames"], **{"train/q_loss": losses[0]})
                    run.log(counters["frames"], **{"train/actor_loss": losses[1]})
                    if cfg.ray_collectors:
                        collector.update_policy_weights_()
                bar.update(int(steps.sum()))
            if env is None:
                collector.shutdown()
            else:
                collector.shutdown(close_env=False)
            counters["segment"] += 1
            checkpoint(evaluate_now())
            segments_done += 1
    finally:
        bar.close()
        run.close()
        if env is not None:
            env.close(raise_if_closed=False)
    return {**counters, "wall_time_s": run.wall_time_s(), "best_score": run.best_score}
