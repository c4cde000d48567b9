"""Run folders written out by hand: episodes.csv's exact columns and values from the
results, the shared config's per-episode nulls, the JSON files' strict, indented format,
and each loading error's exact message. Fast on purpose: part of the module's mutation
selection (plots off; two short episodes)."""

from __future__ import annotations

import csv
import datetime
import json
import os
import platform

import numpy as np
import pytest

from fa_marl.evaluation.metrics import EPISODE_KEYS
from fa_marl.evaluation.run_folder import (
    RunFolderError,
    _write_json,
    load_run,
    shared_env_config,
    write_run,
)
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import Suite, get_suite

SUITE = Suite("two", 1, get_suite("smoke").episodes[1:3], "", 900_000)
SETUP = Setup("idle", env_overrides={"max_steps": 15})


@pytest.fixture(scope="module")
def results():
    return evaluate(SETUP, SUITE, workers=1, progress=False)


@pytest.fixture
def run(results, tmp_path):
    out = tmp_path / "run"
    write_run(out, results, SETUP, SUITE, plots=False)
    return out


def test_episodes_csv_holds_each_results_spec_metrics_and_end(run, results):
    with open(run / "episodes.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        header, rows = reader.fieldnames, list(reader)
    assert header == [
        "index",
        "route",
        "placement",
        "density",
        "n_obstacles",
        "seed",
        *EPISODE_KEYS,
        "end_reason",
        "scenario_digest",
    ]
    for row, r in zip(rows, results, strict=True):
        assert row["index"] == str(r.spec.index) and row["seed"] == str(r.spec.seed)
        assert (row["route"], row["placement"], row["density"]) == (
            r.spec.route_type,
            r.spec.start_placement,
            r.spec.density,
        )
        assert row["n_obstacles"] == str(r.n_obstacles)
        assert row["end_reason"] == r.end_reason == "time_limit"
        assert row["scenario_digest"] == r.scenario_digest
        for key in EPISODE_KEYS:
            assert float(row[key]) == pytest.approx(r.metrics[key], nan_ok=True), key


def test_the_shared_config_nulls_only_what_each_episode_sets():
    plain = shared_env_config(SETUP)["scenario"]
    assert plain["route_type"] is plain["start_placement"] is plain["n_obstacles"] is None
    fixed = Setup("idle", env_overrides={"scenario.route_type": "zigzag"})
    scenario = shared_env_config(fixed)["scenario"]
    assert scenario["route_type"] == "zigzag"  # the override ran in every episode
    assert scenario["start_placement"] is None and scenario["n_obstacles"] is None


def test_json_files_are_strict_and_indented(tmp_path, run):
    path = tmp_path / "x.json"
    _write_json(path, {"a": [1, 2], "b": {"c": 0.5}})
    assert path.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": {\n    "c": 0.5\n  }\n}\n'
    _write_json(path, {"nan": float("nan")})  # NaN becomes null, never a NaN literal
    assert json.loads(path.read_text()) == {"nan": None}
    for name in ("summary.json", "config.json"):
        text = (run / name).read_text()
        assert text.startswith('{\n  "') and text.endswith("}\n")


def _edit_summary(run, edit):
    summary = json.loads((run / "summary.json").read_text())
    edit(summary)
    (run / "summary.json").write_text(json.dumps(summary))


def test_nulls_in_every_summary_group_come_back_as_nan(run):
    def null_out(summary):
        summary["overall"]["front_zone_frac"] = None
        for kind in ("by_route", "by_density", "by_placement"):
            first = next(iter(summary[kind]))
            summary[kind][first]["front_zone_frac"] = None

    _edit_summary(run, null_out)
    summary = load_run(run)["summary"]
    assert summary["overall"]["front_zone_frac"] != summary["overall"]["front_zone_frac"]
    for kind in ("by_route", "by_density", "by_placement"):
        stats = next(iter(summary[kind].values()))
        assert stats["front_zone_frac"] != stats["front_zone_frac"], kind  # NaN


def test_each_loading_error_names_the_folder_the_file_and_the_problem(run):
    name = str(run)
    (run / "config.json").unlink()
    (run / "episodes.csv").unlink()
    with pytest.raises(
        RunFolderError, match=rf"^run folder {name}: missing config.json, episodes.csv$"
    ):
        load_run(run)
    (run / "config.json").write_text("[1, 2]")
    (run / "episodes.csv").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(
        RunFolderError, match=rf"^run folder {name}: config.json must hold a JSON object$"
    ):
        load_run(run)
    (run / "config.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(
        RunFolderError, match=rf"^run folder {name}: config.json is not UTF-8 text$"
    ):
        load_run(run)
    (run / "config.json").write_text("{}")
    with pytest.raises(RunFolderError, match=rf"^run folder {name}: episodes.csv is unreadable \("):
        load_run(run)
    _edit_summary(run, lambda s: s.update(by_route=[1]))
    with pytest.raises(
        RunFolderError, match=rf"^run folder {name}: summary.json by_route is not an object$"
    ):
        load_run(run)

    def bad_group(summary):
        summary["by_route"] = {"straight": 3}

    _edit_summary(run, bad_group)
    with pytest.raises(
        RunFolderError,
        match=rf"^run folder {name}: summary.json by_route/straight is not an object$",
    ):
        load_run(run)


def test_config_json_is_the_runs_manifest(run):
    config = json.loads((run / "config.json").read_text())
    expected = {
        "suite": "two",
        "suite_label": "two [max_steps=15]",  # the overrides it ran under
        "suite_version": 1,
        "suite_fingerprint": SUITE.fingerprint(),
        "suite_base_seed": 900_000,
        "seed": 900_000,
        "episode_seeds": "base_seed + index (scenario seed and policy reset seed)",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpu_count": os.cpu_count(),
    }
    assert {key: config[key] for key in expected} == expected
    per_episode = "episodes.csv (route, placement, n_obstacles)"
    assert config["per_episode_fields"] == {
        "scenario.route_type": per_episode,
        "scenario.start_placement": per_episode,
        "scenario.n_obstacles": per_episode,
    }
    created = datetime.datetime.fromisoformat(config["created"])
    assert created.tzinfo is not None
    assert abs((datetime.datetime.now(created.tzinfo) - created).total_seconds()) < 600


def test_a_run_of_one_episode(results, tmp_path):
    write_run(tmp_path / "one", results[:1], SETUP, SUITE, plots=False)
    assert len(load_run(tmp_path / "one")["episodes"]) == 1
