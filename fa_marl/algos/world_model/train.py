"""The World Model's training: rounds of (collect real data, train V, train M, train C),
resumable per phase, in one run folder.

The phases of a round, in order: ``data``, ``vae`` (round 0 only), ``mdn``, ``controller``
(checkpointed every ``CHECKPOINT_EVERY`` generations), ``evaluate``. A NaN or infinite loss
of V or M stops the run (``NonFiniteLossError``) before anything is saved.

Round 0 collects episodes with random goals and with the heuristic's goal plus noise;
every later round collects with the current C plus noise (Ha and Schmidhuber's iterative
procedure). V is trained once, on round 0's scans (C's weights on z would lose their
meaning if V moved). M is trained on every round's episodes so far, warm-started from the
previous round's M. C is searched by CMA-ES, in the dream (``controller_in="dream"``) or in
the real env; each round's search starts from the previous round's mean.

Real env steps are counted by use:

- ``data``: the episodes V and M learn from (every round);
- ``controller``: episodes C's fitness was measured on (only ``controller_in="real"``);
- ``diagnostic``: the real runs of dream candidates for the dream/real correlation and the
  real CMA-ES curve, and none of the learner's decisions read them; like TD3's evaluation
  episodes, they are reported apart and not in ``env_steps``.

Run folder (``TrainingRun``'s layout plus)::

    data/round_NN.npz        the episodes collected in round NN (``data.Episodes``)
    vae_epochs.csv           V's training and validation loss per epoch
    mdn_epochs.csv           M's per round and epoch (the study's Fig. 3, done right)
    cmaes.csv                per round and generation: dream mean / best fitness, sigma;
                             where candidates ran in the real env, their real mean / best,
                             the dream/real Spearman and the real returns' own ceiling
                             (``cmaes.real_ceiling``)
    candidates.csv           real runs of dream candidates: dream and real mean returns
    candidate_episodes.csv   the same real runs per scenario (``correlation_seeds``)
    rounds.csv               per round: env steps by use, V's held-out reconstruction beside
                             the PCA's, M's report, the Spearman correlation, the smoke
                             evaluation of C's mean
    evaluations.csv          every smoke evaluation of C's mean (after each round and, with
                             ``eval_every``, inside it): round, generation, real env steps
                             so far (data + controller), the metrics: the smoke curve
    checkpoints/best.pt      V + M + C with the best smoke return among the evaluations (what
                             ``world-model`` loads with ``checkpoint=PATH``)

Every table is rewritten (atomically) from the checkpointed state at each save, so a
resumed run's tables equal an uninterrupted run's.
"""

from __future__ import annotations

import csv
import io
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fa_marl.algos.world_model import cmaes
from fa_marl.algos.world_model.agent import to_payload
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.data import (
    Episodes,
    Job,
    concatenate,
    episode_seed,
    run_jobs,
    to_episodes,
)
from fa_marl.algos.world_model.kinematics import dream_kinematics
from fa_marl.algos.world_model.latent_reward import LatentReward
from fa_marl.algos.world_model.mdn_rnn import (
    MDNRNN,
    open_loop_report,
    pad_episodes,
    train_mdn_rnn,
    train_outcome_head,
)
from fa_marl.algos.world_model.vae import (
    VAE,
    latent,
    lidar_slice,
    pca_reconstruction_error,
    reconstruction_error,
    train_vae,
    vae_latents,
)
from fa_marl.common.files import atomic_write_text
from fa_marl.envs.observation import robot_layout
from fa_marl.training import TrainingRun, evaluate_policy, progress_bar

CHECKPOINT_EVERY = 5  #: CMA-ES generations between two checkpoints inside the C phase
REAL_CURVE_EVERY = 10  #: generations between two real runs of dream candidates (and the last)
TABLES = (
    "vae_epochs",
    "mdn_epochs",
    "cmaes",
    "candidates",
    "candidate_episodes",
    "rounds",
    "evaluations",
)
EVAL_FIELDS = ("return", "front_zone_frac", "obstacle_collision", "person_collision", "lost")


def fitness_seeds(cfg: WorldModelConfig, round_index: int, generation: int) -> list[int]:
    """The real scenarios every candidate of one generation meets (``rollouts`` of them)."""
    return [
        episode_seed(cfg.seed, 50 + round_index, generation * cfg.rollouts + i)
        for i in range(cfg.rollouts)
    ]


def correlation_seeds(cfg: WorldModelConfig) -> list[int]:
    """The fixed training-distribution scenarios the diagnostic runs candidates on."""
    return [episode_seed(cfg.seed, 99, i) for i in range(cfg.correlation_episodes)]


def fresh_state(cfg: WorldModelConfig) -> dict[str, Any]:
    return {
        "round": 0,
        "phase": "data",
        "vae": None,
        "mdn": None,
        "es": None,
        "generation": 0,
        "mean": None,  # C's parameters: the CMA-ES mean of the last finished search
        "steps": {"data": 0, "controller": 0, "diagnostic": 0},
        "tables": {name: [] for name in TABLES},
        "done_phases": 0,
    }


def collect_round(cfg: WorldModelConfig, r: int, mean, vae, m, shape, progress) -> Episodes:
    """Round r's real episodes: random and noisy-heuristic in round 0, C plus noise later."""
    env_config = cfg.env_config()
    if r == 0:
        behaviours = ["random"] * cfg.random_episodes + [
            "noisy-heuristic"
        ] * cfg.noisy_heuristic_episodes
        payload = None
    else:
        behaviours = ["controller"] * cfg.controller_episodes
        payload = to_payload(cfg.mode, vae, m, shape, mean)
    box = cfg.controller_box() if cfg.random_in_box else None
    random_box = None if box is None else (tuple(box[0]), tuple(box[1]))
    jobs = [
        Job(episode_seed(cfg.seed, r, i), b, cfg.action_noise, cfg.random_hold_steps, random_box)
        for i, b in enumerate(behaviours)
    ]
    results = run_jobs(
        env_config, jobs, payload=payload, workers=cfg.real_rollout_workers, progress=progress
    )
    return to_episodes(results)


def load_rounds(out: Path, rounds: int, observation_size: int) -> list[Episodes]:
    return [
        Episodes.load(out / "data" / f"round_{r:02d}.npz", observation_size) for r in range(rounds)
    ]


def split_rounds(cfg: WorldModelConfig, rounds: list[Episodes]) -> tuple[Episodes, Episodes]:
    """Train / validation split by episode, drawn per round (adding a round never moves an
    earlier round's episodes between the two)."""
    train, val = [], []
    for r, eps in enumerate(rounds):
        if len(eps) < 2:
            train.append(eps)
            continue
        t, v = eps.split(cfg.validation_fraction, seed=cfg.seed * 1000 + r)
        train.append(t)
        val.append(v)
    return concatenate(train), concatenate(val)


def sequences(vae: VAE, eps: Episodes, lidar: slice, seed: int, sample: bool) -> dict:
    """M's padded batch of ``eps``: z from V (sampled from q(z | scan) for training, as Ha's;
    V's mean for validation), actions, rewards, terminal flags."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        zs = []
        for obs in eps.observations:
            o = torch.as_tensor(obs)
            zs.append(
                (vae_latents(vae, o, lidar, gen) if sample else latent(vae, o, lidar)).numpy()
            )
    return pad_episodes(zs, eps.actions, eps.rewards, eps.terminated)


def build_parts(cfg: WorldModelConfig) -> tuple[VAE, MDNRNN, ControllerShape]:
    """Untrained V and M and C's shape, sized by ``cfg`` and its env's observation."""
    lidar = lidar_slice(cfg.env_config())
    d = cfg.latent_size + lidar.start  # z = [V's latent of the scan, the relative state]
    vae = VAE(lidar.stop - lidar.start, cfg.latent_size, cfg.vae_hidden)
    m = MDNRNN(d, 2, cfg.rnn_hidden, cfg.mixtures, cfg.rnn_head_width)
    if cfg.rnn_wrap_heading:
        heading = robot_layout(cfg.env_config()).slices["relative_heading"]
        m.angle_mask[cfg.latent_size + heading.start : cfg.latent_size + heading.stop] = True
    shape = ControllerShape(d, cfg.rnn_hidden, 2, cfg.controller_hidden, cfg.controller_box())
    return vae, m, shape


def load_run_models(run_dir: str | os.PathLike) -> tuple[WorldModelConfig, VAE, MDNRNN, dict]:
    """(config, V, M, the checkpointed state) of a run's LAST checkpoint, V and M in eval
    mode: for scripts that study a run before it has a ``best.pt`` (its state also holds
    CMA-ES's ``mean``, None before the first search). A run without M yet is an error."""
    run_dir = Path(run_dir)
    cfg = WorldModelConfig.from_run(run_dir)
    path = run_dir / "checkpoints" / "last.pt"  # the run's own file: CMA-ES is pickled
    state = torch.load(path, map_location="cpu", weights_only=False)["state"]
    if state["round"] == 0 and state["phase"] in ("data", "vae", "mdn"):  # M not yet trained
        raise ValueError(f"{run_dir}'s last checkpoint has no V and M yet: train it further")
    vae, m, _ = build_parts(cfg)
    vae.load_state_dict(state["vae"])
    m.load_state_dict(state["mdn"])
    return cfg, vae.eval(), m.eval(), state


def defining(cfg: WorldModelConfig) -> dict[str, Any]:
    """What defines a run: every setting but ``rounds``, the budget (a finished run is
    extended by resuming it with more rounds)."""
    return {k: v for k, v in cfg.to_dict().items() if k != "rounds"}


def fit_m(
    cfg: WorldModelConfig, m, vae: VAE, rounds: list[Episodes], lidar: slice, r: int, progress=None
):
    """Round ``r``'s training of M (then its outcome heads) on all data so far, split by
    episode: V's sampled latents for training, its means for validation. Returns the epoch
    rows and the validation batch."""
    train_eps, val_eps = split_rounds(cfg, rounds)
    train_b = sequences(vae, train_eps, lidar, seed=cfg.seed * 7 + r, sample=True)
    val_b = sequences(vae, val_eps, lidar, seed=0, sample=False)
    if cfg.rnn_scale_changes and r == 0:  # later rounds warm-start M: the scale stays
        m.set_delta_scale(train_b)
    rows = train_mdn_rnn(
        m,
        train_b,
        val_b,
        epochs=cfg.rnn_epochs,
        patience=cfg.patience,
        batch_size=cfg.rnn_batch_chunks,
        chunk_steps=cfg.rnn_chunk_steps,
        learning_rate=cfg.learning_rate,
        seed=cfg.seed + r,
        open_loop_weight=cfg.rnn_open_loop_weight,
        open_loop_steps=cfg.rnn_open_loop_steps,
        progress=progress,
    )
    train_outcome_head(m, train_b, val_b, seed=cfg.seed + r)
    return rows, val_b


def start_latents(vae: VAE, eps: Episodes, lidar: slice, every: int = 0) -> torch.Tensor:
    """V's latents of where dreams start: the real episodes' first observations (``every``
    0), or every ``every``-th observation of each episode, its first included."""
    with torch.no_grad():
        if every:
            chosen = np.concatenate([o[::every] for o in eps.observations])
        else:
            chosen = np.stack([o[0] for o in eps.observations])
        return latent(vae, torch.as_tensor(chosen), lidar)


def evaluate_controller(cfg: WorldModelConfig, vae, m, shape, params, workers: int) -> dict:
    """C (with V and M) on ``cfg.eval_suite``: the mean of each ``EVAL_FIELDS`` metric."""
    from fa_marl.algos.world_model.policy import policy_for_mode

    policy = policy_for_mode(cfg.mode).from_parts(cfg.eval_config(), vae, m, shape, params)
    results = evaluate_policy(
        policy,
        cfg.eval_suite,
        episodes=cfg.eval_episodes,
        env_overrides=cfg.eval_overrides,
        workers=workers,
    )
    return {k: float(np.mean([r.metrics[k] for r in results])) for k in EVAL_FIELDS}


def search_generation(state: dict[str, Any]) -> int:
    """The generation the round's CMA-ES search is at (0 before it starts)."""
    return 0 if state["es"] is None else state["generation"]


def search_mean(state: dict[str, Any], shape: ControllerShape) -> np.ndarray:
    """C's parameters where the round's search stands: CMA-ES's current mean, or before the
    search its start (the previous round's mean; all zeros in round 0)."""
    if state["es"] is not None:
        return np.asarray(cmaes.es_from_bytes(state["es"]).result.xfavorite, dtype=np.float32)
    if state["mean"] is None:
        return np.zeros(shape.size, dtype=np.float32)
    return np.asarray(state["mean"], dtype=np.float32)


def evaluation_due(cfg: WorldModelConfig, state: dict[str, Any]) -> bool:
    """Whether C's mean is to be evaluated (``eval_every``) before the next generation."""
    g = search_generation(state)
    return (
        cfg.eval_every > 0
        and g % cfg.eval_every == 0
        and g < cfg.generations  # the round's end has its own evaluation
        and state.get("evaluated") != [state["round"], g]
    )


def write_tables(out: Path, tables: dict[str, list[dict]]) -> None:
    for name, rows in tables.items():
        if not rows:
            (out / f"{name}.csv").unlink(missing_ok=True)
            continue
        fields = list(dict.fromkeys(k for row in rows for k in row))
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(out / f"{name}.csv", buf.getvalue())


def train(
    cfg: WorldModelConfig,
    out: str | os.PathLike,
    *,
    command: str | None = None,
    progress: bool | None = None,
    restart: bool = False,
    max_phases: int | None = None,
    log: Callable[[str], None] = print,
    backend: str = "local",
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Train (or resume) a World Model run in ``out``; return its state's counters.

    ``max_phases`` stops after that many phases (a CMA-ES checkpoint inside the C phase
    counts as one) in this call: calling again resumes. ``backend="ray"`` runs the CMA-ES
    candidates' real rollouts as Ray tasks (``fa_marl.common.ray_backend``; the same
    returns); where work runs is not part of the run's config, so a run may resume on
    another backend.
    """
    where = {"backend": backend, "ray_address": ray_address}
    from fa_marl.algos.checkpointed import layout_record

    torch.set_num_threads(cfg.threads)
    env_config = cfg.env_config()
    run = TrainingRun(
        out,
        method="world-model",
        config=defining(cfg),  # everything but ``rounds`` must match on resume
        # a run made before a field existed resumes with the field at its default
        config_defaults=defining(WorldModelConfig()),
        env_config=env_config,
        seed=cfg.seed,
        command=command,
        restart=restart,
        manifest_extra={"layout": layout_record(env_config)},
    )
    out = run.dir
    (out / "data").mkdir(exist_ok=True)
    lidar = lidar_slice(env_config)
    obs_size = robot_layout(env_config).size
    torch.manual_seed(cfg.seed)  # V's and M's initial weights come from the seed
    vae, m, shape = build_parts(cfg)

    state = run.load_latest(weights_only=False)  # our own file: CMA-ES is pickled
    if state is None:
        state = fresh_state(cfg)
    else:
        log(f"resuming {out}: round {state['round']}, phase {state['phase']}")
        torch.set_rng_state(state["torch_rng"])
    if state["vae"] is not None:
        vae.load_state_dict(state["vae"])
    if state["mdn"] is not None:
        m.load_state_dict(state["mdn"])
    vae.eval()
    m.eval()
    tables = state["tables"]
    show = None if progress is None else not progress

    def save(score: float | None = None, evaluation: dict | None = None, params=None) -> None:
        state["vae"] = {k: v.clone() for k, v in vae.state_dict().items()}
        state["mdn"] = {k: v.clone() for k, v in m.state_dict().items()}
        state["torch_rng"] = torch.get_rng_state()
        state["done_phases"] += 1
        write_tables(out, tables)
        export = None
        if score is not None:
            export = to_payload(
                cfg.mode, vae, m, shape, state["mean"] if params is None else params
            )
            export["real_env_steps"] = dict(state["steps"])
        run.save(
            state,
            step=state["done_phases"],
            env_steps=state["steps"]["data"] + state["steps"]["controller"],
            score=score,
            export=export,
            evaluation={"real_env_steps": dict(state["steps"]), **(evaluation or {})},
        )

    def record_evaluation(summary: dict, generation: int) -> None:
        """Add one smoke evaluation of C's mean to ``evaluations.csv`` and log it."""
        steps = state["steps"]["data"] + state["steps"]["controller"]
        tables["evaluations"].append(
            {"round": state["round"], "generation": generation, "env_steps": steps, **summary}
        )
        log(
            f"round {state['round']} gen {generation}: {cfg.eval_suite} return "
            f"{summary['return']:.1f}, front zone {summary['front_zone_frac']:.3f}, obstacle "
            f"coll {summary['obstacle_collision']:.2f} after {steps} real steps"
        )

    phases_done = 0
    try:
        while state["round"] < cfg.rounds:
            if max_phases is not None and phases_done >= max_phases:
                break
            r, phase = state["round"], state["phase"]
            t0 = time.perf_counter()
            if phase == "data":
                n = (
                    cfg.random_episodes + cfg.noisy_heuristic_episodes
                    if r == 0
                    else cfg.controller_episodes
                )
                bar = progress_bar(n, desc=f"round {r}: collect", unit="episode", disable=show)
                eps = collect_round(cfg, r, state["mean"], vae, m, shape, bar.update)
                bar.close()
                eps.save(out / "data" / f"round_{r:02d}.npz")
                state["steps"]["data"] += eps.steps
                state["round_data"] = {
                    "episodes": len(eps),
                    "steps": eps.steps,
                    "return_mean": float(eps.returns().mean()),
                }
                log(
                    f"round {r}: {len(eps)} episodes, {eps.steps} steps, mean return "
                    f"{eps.returns().mean():.1f} ({time.perf_counter() - t0:.0f} s)"
                )
                state["phase"] = "vae" if r == 0 else "mdn"
            elif phase == "vae":
                train_eps, val_eps = split_rounds(cfg, load_rounds(out, 1, obs_size))
                scans = np.concatenate([o[:, lidar] for o in train_eps.observations])
                val_scans = np.concatenate([o[:, lidar] for o in val_eps.observations])
                rows = train_vae(
                    vae,
                    scans,
                    val_scans,
                    epochs=cfg.vae_epochs,
                    batch_size=cfg.batch_size,
                    learning_rate=cfg.vae_learning_rate,
                    kl_weight=cfg.vae_kl_weight,
                    seed=cfg.seed,
                )
                run.check_finite({"vae_train_loss": rows[-1]["train_loss"]}, state["done_phases"])
                tables["vae_epochs"] = rows
                state["vae_report"] = {
                    "val_reconstruction": reconstruction_error(vae, val_scans),
                    "pca_val_reconstruction": pca_reconstruction_error(
                        scans, val_scans, cfg.latent_size
                    ),
                    "val_scans": int(len(val_scans)),
                }
                log(
                    f"V: held-out reconstruction {state['vae_report']['val_reconstruction']:.3f} "
                    f"(PCA-{cfg.latent_size}: {state['vae_report']['pca_val_reconstruction']:.3f}; "
                    f"{time.perf_counter() - t0:.0f} s)"
                )
                state["phase"] = "mdn"
            elif phase == "mdn":
                rounds = load_rounds(out, r + 1, obs_size)
                rows, val_b = fit_m(cfg, m, vae, rounds, lidar, r)
                run.check_finite({"m_train_loss": rows[-1]["train_loss"]}, state["done_phases"])
                tables["mdn_epochs"] += [{"round": r, **row} for row in rows]
                report = open_loop_report(m, val_b)
                state["mdn_report"] = report
                log(
                    f"M round {r}: {len(rows)} epochs, val NLL/step {report['nll_per_step']:.1f}, "
                    f"k20 MSE {report.get('k20_mse', float('nan')):.4f} (copy "
                    f"{report.get('k20_copy_mse', float('nan')):.4f}), reward RMSE "
                    f"{report['reward_rmse']:.3f} (mean {report['reward_rmse_mean']:.3f}; "
                    f"{time.perf_counter() - t0:.0f} s)"
                )
                state["phase"] = "controller"
            elif phase == "controller" and evaluation_due(cfg, state):
                g, params = search_generation(state), search_mean(state, shape)
                summary = evaluate_controller(cfg, vae, m, shape, params, cfg.real_rollout_workers)
                record_evaluation(summary, g)
                state["evaluated"] = [r, g]
                evaluation = {"suite": cfg.eval_suite, "generation": g, **summary}
                save(score=summary["return"], evaluation=evaluation, params=params)
                phases_done += 1
                continue
            elif phase == "controller":
                done = controller_phase(
                    cfg, state, vae, m, shape, out, obs_size, lidar, show, log, where
                )
                if done:
                    state["phase"] = "evaluate"
            elif phase == "evaluate":
                summary = evaluate_controller(
                    cfg, vae, m, shape, state["mean"], cfg.real_rollout_workers
                )
                row = {"round": r, **{f"steps_{k}": v for k, v in state["steps"].items()}}
                row.update({f"data_{k}": v for k, v in state.get("round_data", {}).items()})
                row.update({f"v_{k}": v for k, v in state.get("vae_report", {}).items()})
                row.update({f"m_{k}": v for k, v in state.get("mdn_report", {}).items()})
                row["spearman"] = state.get("last_spearman")
                row.update({f"{cfg.eval_suite}_{k}": v for k, v in summary.items()})
                tables["rounds"].append(row)
                record_evaluation(summary, cfg.generations)
                state["round"], state["phase"] = r + 1, "data"
                save(score=summary["return"], evaluation={"suite": cfg.eval_suite, **summary})
                phases_done += 1
                continue
            save()
            phases_done += 1
    finally:
        run.close()
    return {
        "round": state["round"],
        "phase": state["phase"],
        "steps": dict(state["steps"]),
        "wall_time_s": run.wall_time_s(),
        "best_score": run.best_score,
    }


def controller_phase(cfg, state, vae, m, shape, out, obs_size, lidar, show, log, where) -> bool:
    """Run CMA-ES generations until the next checkpoint; True when the round's search ended.

    ``where``: the ``backend`` and ``ray_address`` keywords of the candidates' real rollouts.
    """
    r = state["round"]
    if state["es"] is None:
        x0 = np.zeros(shape.size) if state["mean"] is None else np.asarray(state["mean"])
        es = cmaes.make_es(x0, cfg.sigma0, cfg.popsize, seed=cfg.seed * 100 + r)
        state["generation"] = 0
    else:
        es = cmaes.es_from_bytes(state["es"])
    rounds = load_rounds(out, r + 1, obs_size)
    starts = start_latents(vae, concatenate(rounds), lidar, cfg.dream_start_every)
    env_config = cfg.env_config()
    reward_model = LatentReward(env_config, vae.latent) if cfg.dream_reward == "state" else None
    kinematics = dream_kinematics(cfg.dream_kinematics, env_config, vae.latent)
    payload = to_payload(cfg.mode, vae, m, shape, np.zeros(shape.size))
    stop_at = min(cfg.generations, state["generation"] + CHECKPOINT_EVERY)
    if cfg.eval_every:  # stop where the next evaluation of C's mean is due
        stop_at = min(stop_at, (state["generation"] // cfg.eval_every + 1) * cfg.eval_every)
    bar = progress_bar(
        cfg.generations,
        initial=state["generation"],
        desc=f"round {r}: CMA-ES",
        unit="gen",
        disable=show,
    )
    while state["generation"] < stop_at:
        g = state["generation"]
        t0 = time.perf_counter()
        solutions = np.asarray(es.ask())
        if cfg.controller_in == "dream":
            returns = cmaes.dream_fitness(
                m,
                starts,
                shape,
                solutions,
                cfg.rollouts,
                cfg.dream_steps,
                cfg.temperature,
                cfg.done_threshold,
                seed=cfg.seed * 1_000_003 + r * 10_007 + g,
                reward_model=reward_model,
                kinematics=kinematics,
            )
        else:
            returns, steps, _ = cmaes.real_fitness(
                env_config,
                payload,
                solutions,
                fitness_seeds(cfg, r, g),
                cfg.real_rollout_workers,
                **where,
            )
            state["steps"]["controller"] += steps
        mean_returns = returns.mean(1)
        fitness = -mean_returns + cmaes.weight_penalty(solutions, cfg.weight_decay)
        es.tell(list(solutions), list(fitness))
        row = {
            "round": r,
            "generation": g,
            "where": cfg.controller_in,
            "mean_return": float(mean_returns.mean()),
            "best_return": float(mean_returns.max()),
            "sigma": float(es.sigma),
            "seconds": round(time.perf_counter() - t0, 2),
        }
        last = g + 1 == cfg.generations
        if cfg.controller_in == "dream" and (g % REAL_CURVE_EVERY == 0 or last):
            k = cfg.correlation_candidates
            real, steps, _ = cmaes.real_fitness(
                env_config,
                payload,
                solutions[:k],
                correlation_seeds(cfg),
                cfg.real_rollout_workers,
                **where,
            )
            state["steps"]["diagnostic"] += steps
            if "heuristic_return" not in state:  # the figure's reference line, once
                jobs = [Job(s, "noisy-heuristic", 0.0) for s in correlation_seeds(cfg)]
                ref = run_jobs(env_config, jobs, workers=cfg.real_rollout_workers, **where)
                state["heuristic_return"] = float(np.mean([x["rewards"].sum() for x in ref]))
                state["steps"]["diagnostic"] += sum(len(x["actions"]) for x in ref)
            real_mean = real.mean(1)
            rho = cmaes.spearman(mean_returns[:k], real_mean)
            state["last_spearman"] = rho
            row.update(
                {
                    "real_mean_return": float(real_mean.mean()),
                    "real_best_return": float(real_mean.max()),
                    "spearman": rho,
                    "real_ceiling": cmaes.real_ceiling(real),
                    "heuristic_return": state["heuristic_return"],
                }
            )
            state["tables"]["candidates"] += [
                {
                    "round": r,
                    "generation": g,
                    "candidate": i,
                    "dream_return": float(mean_returns[i]),
                    "real_return": float(real_mean[i]),
                }
                for i in range(k)
            ]
            seeds = correlation_seeds(cfg)
            state["tables"].setdefault("candidate_episodes", []).extend(
                {
                    "round": r,
                    "generation": g,
                    "candidate": i,
                    "scenario_seed": seeds[j],
                    "real_return": float(real[i, j]),
                }
                for i in range(k)
                for j in range(len(seeds))
            )  # (a run made before this table existed starts it here)
            log(
                f"round {r} gen {g}: dream mean {row['mean_return']:.1f} "
                f"best {row['best_return']:.1f}; "
                f"real mean {row['real_mean_return']:.1f} best {row['real_best_return']:.1f}; "
                f"Spearman {rho:.2f} (the real returns' ceiling {row['real_ceiling']:.2f})"
            )
        state["tables"]["cmaes"].append(row)
        state["generation"] = g + 1
        bar.update(1)
    bar.close()
    state["mean"] = np.asarray(es.result.xfavorite, dtype=np.float32).tolist()
    finished = state["generation"] >= cfg.generations
    state["es"] = None if finished else cmaes.es_to_bytes(es)
    return finished
