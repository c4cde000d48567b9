"""TD3's training loop: collect, store, update, evaluate, checkpoint; resumable.

Reads top to bottom like TorchRL's ``sota-implementations/td3/td3.py``; the pieces come from
``fa_marl.algos.td3.factories``. The loop does not know about the command line.

The run is cut into *segments* of ``eval_interval`` real environment steps. Each segment
re-seeds the training env's scenario stream (``seed``, segment index) and starts a fresh
``Collector`` on it (the episode in progress at a segment's end is cut off, as a time limit
would: its last transition is stored as not terminated, so the critic still bootstraps
from it). At a segment's end the deterministic policy is evaluated on ``eval_suite`` and the
run folder gets an atomic checkpoint. So a resumed run restarts exactly where a checkpoint
left it, and equals an uninterrupted one (tested).

Run folder (``out``)::

    config.json            TD3Config, the training env config, the command, code version
    checkpoint.pt          the last checkpoint (written atomically): networks, targets,
                           optimisers, counters, RNG states, the replay folder's name
    replay_NNNN/           the replay buffer at that checkpoint (``ReplayBuffer.dumps``)
    policy.pt + .json      the current actor with its manifest (loadable by ``td3`` /
                           ``td3-velocity`` with ``checkpoint=PATH``)
    policies/frames_N.pt   the actor at every evaluation (with manifests)
    eval.csv               per evaluation: frames, wall time, mean return, front zone, ...
    eval_episodes.csv      per evaluated episode: frames, episode, return, front zone, ...
    train_episodes.csv     per training episode: frames at its end, its own return, length
    logs/                  TorchRL ``CSVLogger`` scalars (losses, returns, eval figures)

A NaN or infinite loss stops the run (``TrainingDiverged``) before anything is written, so
the last good checkpoint stays as it was.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import random
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.config import TD3Config
from fa_marl.common.files import atomic_torch_save, atomic_write_json
from fa_marl.common.provenance import code_version

CHECKPOINT = "checkpoint.pt"
POLICY = "policy.pt"
EVAL_FIELDS = (
    "return",
    "front_zone_frac",
    "obstacle_collision",
    "person_collision",
    "lost",
    "success",
    "length",
)


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the message names where and the checkpoint kept."""


class RunFolderError(RuntimeError):
    """A run folder that cannot be resumed with this config."""


# -- one TD3 update -----------------------------------------------------------------------
def make_update(loss, optimizer_actor, optimizer_critic, target_updater) -> Callable:
    """``update(batch, update_actor) -> (critic loss, actor loss or None)``: one critic step
    on the twin critics and, every ``policy_delay``-th call (the caller decides), one actor
    step followed by the Polyak update of all target networks (Fujimoto et al., Alg. 1)."""

    def update(batch, update_actor: bool):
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
            target_updater.step()
        return q_loss.detach(), None if actor_loss is None else actor_loss.detach()

    return update


def learn_from_batch(batch, replay_buffer, update, state: dict, cfg: TD3Config):
    """Store one collector batch (only ``STORED_KEYS``) and, once ``init_random_frames``
    steps are in, run ``utd_ratio`` updates per stored step, the actor every
    ``policy_delay``-th. Returns the mean (critic, actor) losses, or None before learning."""
    replay_buffer.extend(batch.select(*F.STORED_KEYS))
    if state["frames"] < cfg.init_random_frames or len(replay_buffer) < cfg.batch_size:
        return None
    q_losses, actor_losses = [], []
    for _ in range(int(batch.numel() * cfg.utd_ratio)):
        state["updates"] += 1
        q_loss, actor_loss = update(
            replay_buffer.sample(), state["updates"] % cfg.policy_delay == 0
        )
        q_losses.append(q_loss)
        if actor_loss is not None:
            actor_losses.append(actor_loss)
    q_mean = torch.stack(q_losses).mean().item()
    a_mean = torch.stack(actor_losses).mean().item() if actor_losses else 0.0
    return q_mean, a_mean


# -- evaluation ---------------------------------------------------------------------------
def evaluate_actor(actor, cfg: TD3Config, workers: int = 1):
    """The deterministic actor (no exploration noise) on ``cfg.eval_suite``: a list of
    ``EpisodeResult`` (``.metrics`` per episode). The global RNG states are left as found,
    so evaluating does not change the training run."""
    from fa_marl.algos.td3.policy import policy_for_mode
    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    suite = get_suite(cfg.eval_suite)
    if cfg.eval_episodes is not None:
        import dataclasses

        suite = dataclasses.replace(suite, episodes=suite.episodes[: cfg.eval_episodes])
    policy = policy_for_mode(cfg.mode).from_actor(cfg.eval_config(), copy.deepcopy(actor))
    np_state = np.random.get_state()
    with torch.random.fork_rng():
        results = evaluate(
            policy,
            suite,
            workers=workers,
            progress=False,
            env_overrides=dict(cfg.eval_overrides),
        )
    np.random.set_state(np_state)
    return results


# -- run folder ---------------------------------------------------------------------------
def _append_rows(path: Path, fields: list[str], rows: list[dict[str, Any]]) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)


def _truncate_rows(path: Path, frames: int) -> None:
    """Drop rows logged after ``frames`` (written after the last checkpoint, before a crash):
    a resumed run writes them again."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    header, body = rows[0], rows[1:]
    col = header.index("frames") if "frames" in header else 0
    kept = [r for r in body if int(float(r[col])) <= frames]
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        csv.writer(f).writerows([header, *kept])
    os.replace(tmp, path)


def _truncate_logger(log_dir: Path, frames: int) -> None:
    scalars = log_dir / "scalars"
    if not scalars.is_dir():
        return
    for path in scalars.rglob("*.csv"):
        lines = [ln for ln in path.read_text().splitlines() if ln]
        kept = [ln for ln in lines if int(float(ln.split(",")[0])) <= frames]
        path.write_text("".join(f"{ln}\n" for ln in kept))


def _rng_state() -> dict[str, Any]:
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def segment_seed(seed: int, segment: int) -> int:
    """The scenario-stream seed of one segment (a pure function: resume needs it)."""
    return 1_000_003 * (seed + 1) + 7919 * segment


def policy_payload(cfg: TD3Config, actor) -> dict[str, Any]:
    """What a shipped or run-folder policy file holds (tensors and plain values only, so
    ``torch.load(weights_only=True)`` reads it)."""
    return {
        "format": "fa_marl.td3.actor/1",
        "mode": cfg.mode,
        "hidden_sizes": list(cfg.hidden_sizes),
        "actor": {k: v.detach().clone() for k, v in actor.state_dict().items()},
    }


def write_policy(
    path: Path,
    cfg: TD3Config,
    actor,
    *,
    command: str,
    env_steps: int,
    wall_time_s: float,
    evaluation: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The actor as a policy file with its manifest (``fa_marl.common.manifest``), carrying
    the observation layout and action mode that ``CheckpointedPolicy`` checks."""
    from fa_marl.algos.checkpointed import layout_record
    from fa_marl.common.manifest import write_manifest

    env_config = cfg.env_config()
    atomic_torch_save(policy_payload(cfg, actor), path)
    return write_manifest(
        path,
        method="td3",
        command=command,
        seed=cfg.seed,
        env_config=env_config.to_dict(),
        env_steps=env_steps,
        wall_time_s=wall_time_s,
        evaluation=evaluation,
        layout=layout_record(env_config),
        td3_config=cfg.to_dict(),
    )


# -- the loop -----------------------------------------------------------------------------
def train(
    cfg: TD3Config,
    out: str | os.PathLike,
    *,
    command: str = "",
    progress: bool = True,
    max_segments: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train (or resume) a TD3 run in the folder ``out``; return its final state.

    ``max_segments`` stops after that many segments in this call (tests, time-boxed jobs):
    calling again resumes. A folder holding another config is refused (``RunFolderError``).
    """
    from torchrl.record import CSVLogger
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    env_config = cfg.env_config()

    # Run folder: a new one records its config; an existing one must hold the same config.
    config_path = out / "config.json"
    if config_path.exists():
        saved = json.loads(config_path.read_text())
        if saved["td3"] != json.loads(json.dumps(cfg.to_dict())):
            raise RunFolderError(
                f"{out} holds a run with another config; resume with the same options or "
                f"choose another --out (differs in: "
                f"{', '.join(k for k in cfg.to_dict() if saved['td3'].get(k) != cfg.to_dict()[k])})"
            )
    else:
        atomic_write_json(
            config_path,
            {
                "method": "td3",
                "td3": cfg.to_dict(),
                "env_config": env_config.to_dict(),
                "command": command,
                "code_version": code_version(),
            },
        )

    # The pieces, all TorchRL's.
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    env = F.make_env(env_config)
    actor, qvalue, explore = F.make_agent(cfg, env_config)
    loss, target_updater = F.make_loss(cfg, actor, qvalue, env_config)
    optimizer_actor, optimizer_critic = F.make_optimizers(cfg, loss)
    replay_buffer = F.make_replay_buffer(cfg)
    update = make_update(loss, optimizer_actor, optimizer_critic, target_updater)
    noise = explore[1]

    state = {"frames": 0, "updates": 0, "segment": 0, "wall_time_s": 0.0}
    if (out / CHECKPOINT).exists():
        ckpt = torch.load(out / CHECKPOINT, weights_only=False)
        loss.load_state_dict(ckpt["loss"])
        optimizer_actor.load_state_dict(ckpt["optimizer_actor"])
        optimizer_critic.load_state_dict(ckpt["optimizer_critic"])
        target_updater.load_state_dict(ckpt["target_updater"])
        noise.load_state_dict(ckpt["noise"])
        if ckpt["replay"] is not None:
            replay_buffer.loads(out / ckpt["replay"])
        state = dict(ckpt["state"])
        _set_rng_state(ckpt["rng"])
        for name in ("eval.csv", "eval_episodes.csv", "train_episodes.csv"):
            _truncate_rows(out / name, state["frames"])
        _truncate_logger(out / "logs", state["frames"])
        log(f"resuming {out} at {state['frames']} frames (segment {state['segment']})")
    logger = CSVLogger(exp_name="logs", log_dir=str(out))

    def evaluate_now() -> dict[str, float]:
        start = time.perf_counter()
        results = evaluate_actor(actor, cfg)
        rows = [
            {
                "frames": state["frames"],
                "episode": r.index,
                **{k: r.metrics[k] for k in EVAL_FIELDS},
            }
            for r in results
        ]
        _append_rows(out / "eval_episodes.csv", ["frames", "episode", *EVAL_FIELDS], rows)
        summary = {k: float(np.mean([r.metrics[k] for r in results])) for k in EVAL_FIELDS}
        _append_rows(
            out / "eval.csv",
            ["frames", "updates", "wall_time_s", "episodes", *EVAL_FIELDS],
            [
                {
                    "frames": state["frames"],
                    "updates": state["updates"],
                    "wall_time_s": round(state["wall_time_s"], 1),
                    "episodes": len(results),
                    **summary,
                }
            ],
        )
        for key, value in summary.items():
            logger.log_scalar(f"eval/{key}", value, step=state["frames"])
        log(
            f"frames {state['frames']}: {cfg.eval_suite} front zone "
            f"{summary['front_zone_frac']:.3f}, return {summary['return']:.1f}, obstacle coll "
            f"{summary['obstacle_collision']:.2f}, person coll {summary['person_collision']:.2f}"
            f" ({time.perf_counter() - start:.1f} s)"
        )
        return summary

    def checkpoint() -> None:
        """Replay folder first, then the checkpoint naming it (atomic), then the policy; an
        interruption anywhere leaves the previous checkpoint loadable."""
        name = f"replay_{state['segment']:04d}" if len(replay_buffer) else None
        if name is not None:
            tmp = out / f".{name}.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            replay_buffer.dumps(tmp)
            shutil.rmtree(out / name, ignore_errors=True)
            os.replace(tmp, out / name)
        atomic_torch_save(
            {
                "loss": loss.state_dict(),
                "optimizer_actor": optimizer_actor.state_dict(),
                "optimizer_critic": optimizer_critic.state_dict(),
                "target_updater": target_updater.state_dict(),
                "noise": noise.state_dict(),
                "replay": name,
                "state": dict(state),
                "rng": _rng_state(),
            },
            out / CHECKPOINT,
        )
        for old in out.glob("replay_*"):
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
        meta = {
            "command": command,
            "env_steps": state["frames"],
            "wall_time_s": state["wall_time_s"],
        }
        (out / "policies").mkdir(exist_ok=True)
        write_policy(out / "policies" / f"frames_{state['frames']}.pt", cfg, actor, **meta)
        write_policy(out / POLICY, cfg, actor, **meta)

    if state["frames"] == 0 and state["segment"] == 0 and not (out / CHECKPOINT).exists():
        evaluate_now()  # the initial policy: the curve's first point
        checkpoint()

    bar = tqdm(
        total=cfg.frames,
        initial=state["frames"],
        unit="frame",
        disable=not progress,
        dynamic_ncols=True,
        desc=f"td3 {cfg.mode} seed {cfg.seed}",
    )
    segments_done = 0
    checkpoint_frames = state["frames"]
    try:
        while state["frames"] < cfg.frames:
            if max_segments is not None and segments_done >= max_segments:
                break
            segment_start = time.perf_counter()
            frames_now = min(cfg.eval_interval, cfg.frames - state["frames"])
            env.set_seed(segment_seed(cfg.seed, state["segment"]))
            collector = F.make_collector(
                cfg,
                env,
                explore,
                frames_now,
                init_random_frames=max(0, cfg.init_random_frames - state["frames"]),
            )
            for batch in collector:
                batch = batch.reshape(-1)
                state["frames"] += batch.numel()
                done = batch["next", "done"].squeeze(-1)
                if done.any():
                    ends = done.nonzero().squeeze(-1)
                    rows = [
                        {
                            "frames": state["frames"] - len(batch) + int(i) + 1,
                            "return": float(batch["next", "episode_reward"][i]),
                            "length": int(batch["next", "step_count"][i]),
                        }
                        for i in ends
                    ]
                    _append_rows(out / "train_episodes.csv", ["frames", "return", "length"], rows)
                    for row in rows:
                        logger.log_scalar("train/episode_return", row["return"], step=row["frames"])
                losses = learn_from_batch(batch, replay_buffer, update, state, cfg)
                if losses is not None:
                    q_mean, a_mean = losses
                    if not (math.isfinite(q_mean) and math.isfinite(a_mean)):
                        raise TrainingDiverged(
                            f"TD3 loss is not finite (critic {q_mean}, actor {a_mean}) at frame "
                            f"{state['frames']}, update {state['updates']}: the run stops; the "
                            f"last good checkpoint ({checkpoint_frames} frames) is kept in "
                            f"{out / CHECKPOINT}"
                        )
                    logger.log_scalar("train/q_loss", q_mean, step=state["frames"])
                    logger.log_scalar("train/actor_loss", a_mean, step=state["frames"])
                bar.update(batch.numel())
            collector.shutdown(close_env=False)
            state["segment"] += 1
            state["wall_time_s"] += time.perf_counter() - segment_start
            evaluate_now()
            checkpoint()
            checkpoint_frames = state["frames"]
            segments_done += 1
    finally:
        bar.close()
        env.close(raise_if_closed=False)
    return dict(state)
