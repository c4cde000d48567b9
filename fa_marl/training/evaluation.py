"""Evaluating a learner's current policy during training, without disturbing the training.

``evaluate_policy`` runs the policy on (the first ``episodes`` of) a named suite with the
given env overrides and leaves the global torch and numpy random states as it found them,
so a run with evaluations draws the same training randomness as one without.
"""

from __future__ import annotations

import dataclasses
from typing import Any


def evaluate_policy(
    policy: Any,
    suite_name: str,
    *,
    episodes: int | None = None,
    env_overrides: dict[str, Any] | None = None,
    workers: int = 1,
    person: Any = None,
):
    """``policy`` on ``suite_name`` (its first ``episodes``; None: all): a list of
    ``EpisodeResult`` in suite order (``.metrics`` per episode). ``person``: the person
    policy (default: the scripted person)."""
    import numpy as np
    import torch

    from fa_marl.evaluation.runner import evaluate
    from fa_marl.evaluation.suite import get_suite

    suite = get_suite(suite_name)
    if episodes is not None:
        suite = dataclasses.replace(suite, episodes=suite.episodes[:episodes])
    np_state = np.random.get_state()
    with torch.random.fork_rng():
        results = evaluate(
            policy,
            suite,
            workers=workers,
            progress=False,
            env_overrides=dict(env_overrides or {}),
            **({} if person is None else {"person": person}),
        )
    np.random.set_state(np_state)
    return results
