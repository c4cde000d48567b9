"""Checkpoint manifests (``fa_marl.common.manifest``): every written field against the file
itself (``hashlib``, its size) and the arguments, the refusals by name and in full, and a
checkpoint torch may not unpickle refused as corrupt."""

from __future__ import annotations

import datetime
import hashlib
import json
import re

import pytest
import torch

from fa_marl.common.manifest import (
    REQUIRED_KEYS,
    CheckpointError,
    ManifestError,
    read_manifest,
    read_torch_checkpoint,
    verify_checkpoint,
    write_manifest,
)


class NotAWeight:
    """A class ``torch.load(weights_only=True)`` refuses to unpickle."""


def written(tmp_path, **kwargs):
    checkpoint = tmp_path / "policy.pt"
    checkpoint.write_bytes(b"weights" * 100)
    arguments = {
        "method": "td3",
        "command": "fa-marl train td3 --seed 3",
        "seed": 3,
        "env_config": {"dt": 0.1},
        "env_steps": 1234,
        "wall_time_s": 12.3456,
    }
    return checkpoint, write_manifest(checkpoint, **(arguments | kwargs))


def test_a_written_manifest_records_the_file_and_the_arguments(tmp_path):
    checkpoint, manifest = written(tmp_path, evaluation={"front_zone": 0.7}, shards=4)
    data = checkpoint.read_bytes()
    assert json.loads((tmp_path / "policy.json").read_text()) == manifest
    assert manifest["checkpoint"] == "policy.pt"
    assert manifest["sha256"] == hashlib.sha256(data).hexdigest()
    assert manifest["size_bytes"] == len(data) == 700
    assert (manifest["method"], manifest["command"]) == ("td3", "fa-marl train td3 --seed 3")
    assert (manifest["seed"], manifest["env_steps"]) == (3, 1234)
    assert manifest["env_config"] == {"dt": 0.1}
    assert manifest["wall_time_s"] == 12.3  # rounded to 0.1 s
    assert manifest["evaluation"] == {"front_zone": 0.7} and manifest["shards"] == 4
    created = datetime.datetime.fromisoformat(manifest["created"])
    assert created.tzinfo is not None and created.microsecond == 0
    assert set(REQUIRED_KEYS) <= set(manifest)
    assert read_manifest(tmp_path / "policy.json") == manifest
    assert verify_checkpoint(checkpoint, manifest) == manifest["sha256"]


def test_a_manifest_without_an_evaluation_holds_an_empty_one(tmp_path):
    _, manifest = written(tmp_path)
    assert manifest["evaluation"] == {}


def test_a_manifest_elsewhere_is_written_where_asked(tmp_path):
    _, manifest = written(tmp_path, path=tmp_path / "other.json")
    assert json.loads((tmp_path / "other.json").read_text()) == manifest
    assert not (tmp_path / "policy.json").exists()


def test_bad_manifests_are_refused_by_name(tmp_path):
    path = tmp_path / "m.json"
    with pytest.raises(ManifestError, match=f"^manifest {re.escape(str(path))} does not exist$"):
        read_manifest(path)
    path.write_text("[1, 2]")
    with pytest.raises(
        ManifestError, match=f"^manifest {re.escape(str(path))} must hold a JSON object$"
    ):
        read_manifest(path)
    path.write_text('{"checkpoint": "x.pt", "method": "td3", "seed": 1}')
    lacking = "sha256, size_bytes, command, code_version, env_config, env_steps, wall_time_s"
    with pytest.raises(
        ManifestError, match=f"^manifest {re.escape(str(path))} lacks {lacking}, evaluation$"
    ):
        read_manifest(path)
    path.write_text("{not json")
    with pytest.raises(ManifestError, match=f"^manifest {re.escape(str(path))} is not valid JSON"):
        read_manifest(path)


def test_a_missing_or_changed_checkpoint_is_refused_by_name(tmp_path):
    checkpoint, manifest = written(tmp_path)
    missing = tmp_path / "gone.pt"
    with pytest.raises(
        ManifestError, match=f"^checkpoint {re.escape(str(missing))} does not exist$"
    ):
        verify_checkpoint(missing, manifest)
    checkpoint.write_bytes(b"replaced")
    now = hashlib.sha256(b"replaced").hexdigest()[:12]
    message = (
        f"checkpoint {checkpoint} does not match its manifest (sha256 {now}..., "
        f"manifest says {manifest['sha256'][:12]}...): a corrupt or replaced file"
    )
    with pytest.raises(ManifestError, match=f"^{re.escape(message)}$"):
        verify_checkpoint(checkpoint, manifest)


def test_a_checkpoint_that_is_not_plain_weights_is_refused_as_corrupt(tmp_path):
    path = tmp_path / "pickled.pt"
    torch.save({"w": torch.zeros(2), "object": NotAWeight()}, path)
    message = f"checkpoint {path} is corrupt: it cannot be read (UnpicklingError: "
    with pytest.raises(CheckpointError, match=f"^{re.escape(message)}"):
        read_torch_checkpoint(path)
    with pytest.raises(CheckpointError, match=f"^track model {re.escape(str(path))} is corrupt"):
        read_torch_checkpoint(path, "track model")
    torch.save({"w": torch.ones(3)}, tmp_path / "plain.pt")
    assert torch.equal(read_torch_checkpoint(tmp_path / "plain.pt")["w"], torch.ones(3))
