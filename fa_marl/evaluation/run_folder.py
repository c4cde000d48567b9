"""Write and read an evaluation run folder.

A run folder holds:

- ``config.json``: who played (robot and person policies, their arguments, code and
  ``describe()``, e.g. a checkpoint's SHA-256), under which conditions (the env config every
  episode shares, the user's ``env_overrides``, which fields the suite sets per episode), the
  suite and its fingerprint, seeds, code version, machine;
- ``episodes.csv``: one row per episode with what actually ran (route, placement, density
  label, obstacle count, seed, scenario digest), its metrics and end reason;
- ``summary.json``: ``fa_marl.evaluation.summary.summarize``;
- PNG plots (``fa_marl.evaluation.plots``).

It is built in a temporary sibling folder and renamed when complete, so an interrupted run
never leaves a half-written folder under the final name.
"""

from __future__ import annotations

import csv
import datetime
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.common.files import atomic_folder, nulls_to_nan, to_jsonable
from fa_marl.common.provenance import code_version
from fa_marl.evaluation.episodes import EpisodeResult
from fa_marl.evaluation.metrics import EPISODE_KEYS
from fa_marl.evaluation.runner import Setup
from fa_marl.evaluation.suite import PER_EPISODE_FIELDS, Suite
from fa_marl.evaluation.summary import SUMMARY_KEYS, summarize

RUN_FILES = ("config.json", "episodes.csv", "summary.json")


class RunFolderError(ValueError):
    """A run folder that is missing, incomplete or corrupt; the message names file and problem."""


def episode_rows(results: list[EpisodeResult]) -> list[dict[str, Any]]:
    """One flat dict per episode: what ran, the metrics, the end reason and the steps."""
    rows = []
    for r in results:
        row: dict[str, Any] = {
            "index": r.spec.index,
            "route": r.spec.route_type,
            "placement": r.spec.start_placement,
            "density": r.spec.density,
            "n_obstacles": r.n_obstacles,
            "seed": r.spec.seed,
        }
        row.update({key: r.metrics[key] for key in EPISODE_KEYS})
        row["end_reason"] = r.end_reason
        row["scenario_digest"] = r.scenario_digest
        rows.append(row)
    return rows


def shared_env_config(setup: Setup) -> dict[str, Any]:
    """The env config every episode shares: the per-episode fields the suite sets (and the
    overrides did not) are ``null`` there; episodes.csv holds their values."""
    data = setup.config().to_dict()
    for dotted in PER_EPISODE_FIELDS:
        if dotted in setup.env_overrides:
            continue
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node[key]
        node[leaf] = None
    return data


def write_run(
    out_dir: str | os.PathLike,
    results: list[EpisodeResult],
    setup: Setup,
    suite: Suite,
    extra_config: dict[str, Any] | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """Write a run folder atomically; returns the summary. An existing non-empty ``out_dir``
    is refused (``FileExistsError``)."""
    summary = summarize(results, setup.policy_label, suite, setup.person_label, setup.env_overrides)
    per_episode = {
        dotted: "episodes.csv (route, placement, n_obstacles)"
        for dotted in PER_EPISODE_FIELDS
        if dotted not in setup.env_overrides
    }
    run_config = {
        **setup.describe(),
        "suite": suite.name,
        "suite_label": summary["suite"],
        "suite_version": suite.version,
        "suite_fingerprint": suite.fingerprint(),
        "suite_base_seed": suite.base_seed,
        "seed": suite.base_seed,
        "episode_seeds": "base_seed + index (scenario seed and policy reset seed)",
        "env_config": shared_env_config(setup),
        "per_episode_fields": per_episode,
        "code_version": code_version(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpu_count": os.cpu_count(),
        "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        **(extra_config or {}),
    }
    with atomic_folder(out_dir) as tmp:
        _write_json(tmp / "config.json", run_config)
        rows = episode_rows(results)
        with open(tmp / "episodes.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        if plots:
            from fa_marl.evaluation.plots import write_plots

            write_plots(tmp, summary, results, setup.config())
        _write_json(tmp / "summary.json", summary)
    return summary


def _write_json(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def load_run(run_dir: str | os.PathLike) -> dict[str, Any]:
    """Read a run folder back: ``{"summary", "config", "episodes"}`` (episodes: list of dicts).

    Raises ``RunFolderError`` naming the folder, the file and what is wrong with it.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise RunFolderError(f"run folder {run}: not a directory")
    missing = [name for name in RUN_FILES if not (run / name).is_file()]
    if missing:
        raise RunFolderError(f"run folder {run}: missing {', '.join(missing)}")
    summary = _read_json(run, "summary.json")
    config = _read_json(run, "config.json")
    need = ("policy", "suite", "episodes", "overall", "by_route", "by_density")
    absent = [key for key in need if key not in summary]
    if absent:
        raise RunFolderError(f"run folder {run}: summary.json lacks keys {absent}")
    groups = [("overall", summary["overall"])]
    for kind in ("by_route", "by_density"):
        if not isinstance(summary[kind], dict):
            raise RunFolderError(f"run folder {run}: summary.json {kind} is not an object")
        groups += [(f"{kind}/{label}", stats) for label, stats in summary[kind].items()]
    for name, stats in groups:
        if not isinstance(stats, dict):
            raise RunFolderError(f"run folder {run}: summary.json {name} is not an object")
        lacking = [key for key in SUMMARY_KEYS if key not in stats]
        if lacking:
            raise RunFolderError(f"run folder {run}: summary.json {name} lacks keys {lacking}")
    for kind in ("overall", "by_route", "by_density", "by_placement"):
        if kind in summary:
            summary[kind] = nulls_to_nan(summary[kind])
    try:
        with open(run / "episodes.csv", newline="") as fh:
            episodes = list(csv.DictReader(fh))
    except (OSError, csv.Error, UnicodeDecodeError) as err:
        raise RunFolderError(f"run folder {run}: episodes.csv is unreadable ({err})") from None
    if len(episodes) != summary["episodes"]:
        raise RunFolderError(
            f"run folder {run}: episodes.csv has {len(episodes)} rows but summary.json "
            f"says {summary['episodes']} episodes"
        )
    return {"summary": summary, "config": config, "episodes": episodes}


def _read_json(run: Path, name: str) -> dict[str, Any]:
    try:
        data = json.loads((run / name).read_text())
    except UnicodeDecodeError:
        raise RunFolderError(f"run folder {run}: {name} is not UTF-8 text") from None
    except json.JSONDecodeError as err:
        raise RunFolderError(f"run folder {run}: {name} is not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"run folder {run}: {name} must hold a JSON object")
    return data
