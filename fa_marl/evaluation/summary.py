"""The ``summary.json`` of a run: aggregates overall and per route / density / placement.

A run under other conditions than the plain suite (env overrides, another person policy) is
labelled with them (``smoke [person=adversary, scenario.person_speed=0.6]``), so that tables
never present it as comparable with the plain suite.
"""

from __future__ import annotations

from typing import Any

from fa_marl.algos.people import DEFAULT_PERSON
from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS
from fa_marl.evaluation.episodes import END_REASONS, EpisodeResult
from fa_marl.evaluation.metrics import aggregate, aggregate_by
from fa_marl.evaluation.suite import DENSITIES, Suite

SUMMARY_KEYS = (
    "return_mean",
    "return_mean_ci95",
    "reward_per_step",
    "front_zone_frac",
    "dist_err_mean",
    "bearing_err_mean_deg",
    "obstacle_collision_rate",
    "person_collision_rate",
    "lost_rate",
    "success_rate",
    "min_clearance_mean",
    "length_mean",
)
"""Keys every aggregate in ``summary.json`` holds (with more, e.g. the other ``_ci95``)."""

GROUPINGS = (
    ("by_route", "route_type", ROUTE_TYPES),
    ("by_density", "density", DENSITIES),
    ("by_placement", "start_placement", START_PLACEMENTS),
)
"""(summary key, EpisodeSpec field, canonical order) of each per-group aggregate."""


def conditions_label(
    suite_name: str, person: str = DEFAULT_PERSON, overrides: dict[str, Any] | None = None
) -> str:
    """``suite_name``, plus ``[...]`` naming every condition that differs from the plain
    suite: a person other than ``scripted``, and each env override."""
    tags = [] if person == DEFAULT_PERSON else [f"person={person}"]
    tags += [f"{key}={value}" for key, value in sorted((overrides or {}).items())]
    return f"{suite_name} [{', '.join(tags)}]" if tags else suite_name


def summarize(
    results: list[EpisodeResult],
    policy_name: str,
    suite: Suite,
    person: str = DEFAULT_PERSON,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``summary.json`` dict. Groups keep the suite's canonical order (route types,
    densities, placements as in ``fa_marl.config`` and ``DENSITIES``)."""
    if not results:
        raise ValueError("summarize: no episode results")
    metrics = [r.metrics for r in results]
    summary: dict[str, Any] = {
        "policy": policy_name,
        "person": person,
        "env_overrides": dict(overrides or {}),
        "suite": conditions_label(suite.name, person, overrides),
        "suite_name": suite.name,
        "suite_version": suite.version,
        "suite_fingerprint": suite.fingerprint(),
        "episodes": len(results),
        "overall": aggregate(metrics),
    }
    for key, spec_field, order in GROUPINGS:
        labels = [getattr(r.spec, spec_field) for r in results]
        groups = aggregate_by(metrics, labels, spec_field)
        summary[key] = {label: groups[label] for label in order if label in groups}
    summary["end_reasons"] = {
        reason: sum(r.end_reason == reason for r in results) for reason in END_REASONS
    }
    return summary
