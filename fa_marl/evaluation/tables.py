"""Markdown tables of run summaries and of single episodes.

A mean is printed ``m ± h`` (95% half-width); a bounded quantity (front-zone fraction, rates)
whose interval would cross its bounds is printed with its bounded ends, ``m [lo, hi]``.
"""

from __future__ import annotations

import math
from typing import Any


def _fmt(value: float | None, digits: int = 2) -> str:
    return "nan" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pm(stats: dict[str, float], key: str, digits: int = 2) -> str:
    """``m ± h``; ``m [lo, hi]`` where the bounded interval is not ``m ± h``."""
    mean, half = stats[key], stats.get(f"{key}_ci95", math.nan)
    if half is None or not math.isfinite(half):
        return _fmt(mean, digits)
    low, high = stats.get(f"{key}_ci95_low"), stats.get(f"{key}_ci95_high")
    if low is not None and high is not None and (low > mean - half or high < mean + half):
        return f"{_fmt(mean, digits)} [{_fmt(low, digits)}, {_fmt(high, digits)}]"
    return f"{_fmt(mean, digits)} ± {_fmt(half, digits)}"


TABLE_COLUMNS = (
    ("n", lambda s: f"{int(s['episodes'])}"),
    ("return", lambda s: _pm(s, "return_mean", 1)),
    ("reward/step", lambda s: _fmt(s["reward_per_step"], 3)),
    ("front zone", lambda s: _pm(s, "front_zone_frac", 2)),
    ("dist err m", lambda s: _fmt(s["dist_err_mean"], 2)),
    ("bearing err °", lambda s: _fmt(s["bearing_err_mean_deg"], 1)),
    ("obstacle coll", lambda s: _fmt(s["obstacle_collision_rate"], 3)),
    ("person coll", lambda s: _fmt(s["person_collision_rate"], 3)),
    ("lost", lambda s: _fmt(s["lost_rate"], 3)),
    ("success", lambda s: _fmt(s["success_rate"], 3)),
    ("min clear m", lambda s: _fmt(s["min_clearance_mean"], 2)),
    ("steps", lambda s: _fmt(s["length_mean"], 0)),
)


def markdown_table(rows: list[tuple[str, dict[str, float]]], first: str = "group") -> str:
    """A GitHub-markdown table, one row per (label, aggregate)."""
    header = [first, *[name for name, _ in TABLE_COLUMNS]]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---", *["---:"] * len(TABLE_COLUMNS)]) + "|",
    ]
    for label, stats in rows:
        lines.append("| " + " | ".join([label, *[fn(stats) for _, fn in TABLE_COLUMNS]]) + " |")
    return "\n".join(lines)


def summary_table(summary: dict[str, Any]) -> str:
    """The results table of one run: overall, per route type, density and start placement."""
    rows = [("overall", summary["overall"])]
    rows += [(f"route {k}", v) for k, v in summary["by_route"].items()]
    rows += [(f"density {k}", v) for k, v in summary["by_density"].items()]
    rows += [(f"placement {k}", v) for k, v in summary.get("by_placement", {}).items()]
    title = (
        f"policy {summary['policy']} on suite {summary['suite']} ({summary['episodes']} "
        "episodes; mean ± 95% CI; rates are fractions of episodes)"
    )
    return title + "\n\n" + markdown_table(rows)


def run_label(summary: dict[str, Any], config: dict[str, Any] | None = None) -> str:
    """``policy`` plus its non-default arguments, e.g. ``oracle (lookahead=0.3)``."""
    kwargs = (config or {}).get("policy_kwargs") or {}
    if not kwargs:
        return str(summary["policy"])
    args = ", ".join(f"{key}={value}" for key, value in sorted(kwargs.items()))
    return f"{summary['policy']} ({args})"


def comparison_table(summaries: list[dict[str, Any]], labels: list[str] | None = None) -> str:
    """One overall row per run (markdown), for comparing policies on the same suite. Runs on
    different suites or conditions are labelled with them (``... on smoke [person=...]``)."""
    labels = labels or [s["policy"] for s in summaries]
    suites = list(dict.fromkeys(s["suite"] for s in summaries))
    if len(suites) > 1:
        labels = [f"{label} on {s['suite']}" for label, s in zip(labels, summaries)]
    rows = [(label, s["overall"]) for label, s in zip(labels, summaries)]
    title = f"suite {', '.join(suites)} (mean ± 95% CI; rates are fractions of episodes)"
    if len(suites) > 1:
        title += "; NOT comparable: the runs differ in suite or conditions"
    return title + "\n\n" + markdown_table(rows, first="policy")


def route_table(summaries: list[dict[str, Any]], labels: list[str], key: str) -> str:
    """One row per run, one column per route type: ``key`` (e.g. ``front_zone_frac``)."""
    routes = list(dict.fromkeys(r for s in summaries for r in s["by_route"]))
    lines = [
        "| policy | " + " | ".join(routes) + " |",
        "|---|" + "|".join(["---:"] * len(routes)) + "|",
    ]
    for label, s in zip(labels, summaries):
        cells = [_pm(s["by_route"][r], key) if r in s["by_route"] else "" for r in routes]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


_EPISODE_LABELS = (
    ("return", "return (sum of this episode's rewards)", 2),
    ("reward_per_step", "reward per step", 3),
    ("front_zone_frac", "front-zone fraction of steps", 3),
    ("dist_err_mean", "mean distance error (vs best distance), m", 3),
    ("bearing_err_mean_deg", "mean bearing error (vs 0), deg", 1),
    ("obstacle_collision", "robot-obstacle collision", 0),
    ("person_collision", "robot-person collision", 0),
    ("lost", "person lost (> lost distance)", 0),
    ("success", "success (none of the three)", 0),
    ("min_clearance", "minimum clearance, m", 3),
    ("length", "length, steps", 0),
)


def episode_table(metrics: dict[str, float], end_reason: str | None = None) -> str:
    """One episode's metrics, one per line (markdown table)."""
    lines = ["| metric | value |", "|---|---:|"]
    for key, label, digits in _EPISODE_LABELS:
        lines.append(f"| {label} | {_fmt(metrics[key], digits)} |")
    if end_reason is not None:
        lines.append(f"| ended by | {end_reason} |")
    return "\n".join(lines)
