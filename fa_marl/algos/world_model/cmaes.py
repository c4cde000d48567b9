"""C's training: CMA-ES (the ``cma`` package) over C's parameters, with its fitness in the
dream (one batched tensor rollout of the whole population) or in the real env (whole
episodes in worker processes).

Fitness (cma minimises): ``-(mean return over the candidate's rollouts) + weight_decay *
mean(params ** 2)`` (Ha and Schmidhuber's ``compute_weight_decay``). All candidates of a
generation meet the same scenarios in the real env and the same start latents in the dream
(common random numbers: the ranking then reflects the candidates, not the draws).

CMA-ES writes no ``outcmaes/`` files (``verb_log=0``) and prints nothing (``verbose=-9``).
"""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import torch

from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.data import Job, run_jobs
from fa_marl.algos.world_model.dream import DreamEnv, population_returns
from fa_marl.algos.world_model.kinematics import LatentKinematics
from fa_marl.algos.world_model.latent_reward import LatentReward


def make_es(x0: np.ndarray, sigma0: float, popsize: int, seed: int):
    """A quiet CMA-ES (no files, no output) seeded by ``seed`` (cma's seed 0 means "random":
    the seed used is ``seed + 1``)."""
    import cma

    options = {"popsize": popsize, "seed": seed + 1, "verbose": -9, "verb_log": 0, "verb_disp": 0}
    return cma.CMAEvolutionStrategy(np.asarray(x0, dtype=float), sigma0, options)


def weight_penalty(solutions: np.ndarray, weight_decay: float) -> np.ndarray:
    """``weight_decay * mean(x ** 2)`` per candidate."""
    return weight_decay * np.mean(np.asarray(solutions) ** 2, axis=1)


def dream_fitness(
    m,
    starts: torch.Tensor,
    shape: ControllerShape,
    solutions,
    rollouts: int,
    steps: int,
    temperature: float,
    done_threshold: float,
    seed: int,
    reward_model: LatentReward | None = None,
    kinematics: LatentKinematics | None = None,
) -> np.ndarray:
    """[P, R] dream returns of the candidates ``solutions`` (R rollouts each, one batched
    rollout of P * R dreams, seeded by ``seed``: the same start latents for every
    candidate); ``reward_model``, ``kinematics``: ``DreamEnv``'s."""
    params = torch.as_tensor(np.asarray(solutions), dtype=torch.float32)
    p = params.shape[0]
    g = torch.Generator().manual_seed(seed)
    chosen = starts[torch.randint(len(starts), (rollouts,), generator=g)]
    env = DreamEnv(
        m,
        chosen.repeat(p, 1),
        p * rollouts,
        temperature,
        done_threshold,
        seed,
        paired=True,
        reward_model=reward_model,
        kinematics=kinematics,
    )
    return population_returns(env, shape, params, rollouts, steps).numpy()


def real_fitness(
    env_config,
    payload: dict[str, Any],
    solutions,
    seeds: list[int],
    workers: int,
    progress=None,
    backend: str = "local",
    ray_address: str | None = None,
) -> tuple[np.ndarray, int, list[int]]:
    """([P, R] real returns, real env steps used, resets per candidate) of the candidates
    on the scenarios ``seeds`` (the same for every candidate), each a whole episode, in
    ``workers`` processes or as Ray tasks (``backend``, ``ray_address``: ``run_jobs``)."""
    jobs, params = [], []
    for x in solutions:
        for s in seeds:
            jobs.append(Job(seed=s, behaviour="controller"))
            params.append(np.asarray(x, dtype=np.float32))
    results = run_jobs(
        env_config,
        jobs,
        payload=payload,
        params=params,
        workers=workers,
        progress=progress,
        backend=backend,
        ray_address=ray_address,
    )
    returns = np.array([float(r["rewards"].sum()) for r in results]).reshape(len(solutions), -1)
    steps = int(sum(len(r["actions"]) for r in results))
    resets = [
        sum(r["resets"] for r in results[i * len(seeds) : (i + 1) * len(seeds)])
        for i in range(len(solutions))
    ]
    return returns, steps, resets


def spearman(a, b) -> float:
    """Spearman's rank correlation (average ranks for ties): Pearson's r of the ranks."""
    ra, rb = _ranks(np.asarray(a, float)), _ranks(np.asarray(b, float))
    ra, rb = ra - ra.mean(), rb - rb.mean()
    denom = np.sqrt((ra**2).sum() * (rb**2).sum())
    return float((ra * rb).sum() / denom) if denom > 0 else float("nan")


def split_half_spearman(real: np.ndarray, draws: int = 500, seed: int = 0) -> tuple[float, float]:
    """How well the real returns rank the candidates against themselves: the mean Spearman
    correlation between the candidates' mean returns over two random halves of the
    scenarios (``real`` [candidates, scenarios]), and that figure stepped up to all the
    scenarios (Spearman-Brown, ``2r / (1 + r)``): about the correlation of these real means
    with a second set of as many scenarios. A dream that knew each candidate's true mean
    would correlate with these real means at about its square root."""
    rng = np.random.default_rng(seed)
    n = real.shape[1]
    if n < 2:
        return float("nan"), float("nan")
    rhos = []
    for _ in range(draws):
        order = rng.permutation(n)
        a, b = order[: n // 2], order[n // 2 :]
        rhos.append(spearman(real[:, a].mean(1), real[:, b].mean(1)))
    r = float(np.mean(rhos))
    if r <= -1.0:  # the halves rank in opposite orders every time (2r / (1 + r) at its pole)
        return r, -1.0
    return r, 2 * r / (1 + r)


def real_ceiling(real: np.ndarray) -> float:
    """The highest Spearman correlation a dream could be expected to reach with the real
    mean returns of ``real`` [candidates, scenarios]: the square root of their split-half
    reliability stepped up to all the scenarios (0 where the halves disagree; NaN with one
    scenario)."""
    _, whole = split_half_spearman(np.asarray(real, float))
    return float(np.sqrt(max(whole, 0.0))) if np.isfinite(whole) else float("nan")


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x), dtype=float)
    for value in np.unique(x):  # ties share their mean rank
        tied = x == value
        if tied.sum() > 1:
            ranks[tied] = ranks[tied].mean()
    return ranks


def es_to_bytes(es) -> bytes:
    return pickle.dumps(es)


def es_from_bytes(data: bytes):
    return pickle.loads(data)  # noqa: S301 - the run folder's own file
