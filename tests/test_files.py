"""Atomic writes, digests and strict JSON (``fa_marl.common.files``): digests against
``hashlib`` on the same bytes, what an interrupted writer leaves behind (the old file and no
temporary one), the permissions a published file gets, and JSON read back with ``json``."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from fa_marl.common.files import (
    atomic_folder,
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    atomic_write_with,
    file_sha256,
    nulls_to_nan,
    temp_path_beside,
    text_sha256,
    to_jsonable,
)


def test_file_digest_over_several_read_blocks_is_hashlibs(tmp_path):
    data = bytes(range(256)) * 9000  # 2.2 MiB: three 1 MiB blocks
    (tmp_path / "d.bin").write_bytes(data)
    assert file_sha256(tmp_path / "d.bin") == hashlib.sha256(data).hexdigest()


def test_text_digest_whole_and_cut():
    full = hashlib.sha256("föllow ahead".encode()).hexdigest()
    assert text_sha256("föllow ahead") == full
    assert text_sha256("föllow ahead", 12) == full[:12]


def test_a_temporary_name_sits_beside_the_destination_with_its_suffix(tmp_path):
    destination = tmp_path / "two" / "deep" / "clip.gif"  # missing folders are made
    tmp = Path(temp_path_beside(destination))
    assert tmp.parent == destination.parent and tmp.exists()
    assert tmp.suffix == ".gif" and tmp.name.startswith(".clip.") and tmp != destination


def test_atomic_write_publishes_the_bytes_with_the_umasks_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01payload")
    finally:
        os.umask(umask)
    path = tmp_path / "a.bin"
    assert path.read_bytes() == b"\x00\x01payload"
    assert path.stat().st_mode & 0o777 == 0o644  # 0o666 less the umask, not mkstemp's 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]


def test_an_interrupted_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "result.json"
    atomic_write_text(path, "old")

    def fail(tmp: str) -> None:
        Path(tmp).write_text("half")
        raise KeyboardInterrupt  # an interrupt too, not only an Exception

    with pytest.raises(KeyboardInterrupt):
        atomic_write_with(path, fail)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_a_writer_that_fails_after_removing_its_temporary_raises_its_own_error(tmp_path):
    def remove_then_fail(tmp: str) -> None:
        os.unlink(tmp)
        raise ValueError("the writer's own error")

    with pytest.raises(ValueError, match="^the writer's own error$"):
        atomic_write_with(tmp_path / "x.bin", remove_then_fail)
    assert list(tmp_path.iterdir()) == []


def test_strict_json_reads_back_with_json(tmp_path):
    obj = {
        1: (np.float32(0.5), np.int64(3), math.nan),
        "array": np.array([[1.0, np.inf], [-np.inf, 2.0]]),
        "path": Path("runs/x"),
        "nested": [{"k": np.bool_(True)}],
    }
    atomic_write_json(tmp_path / "o.json", obj)
    text = (tmp_path / "o.json").read_text()
    assert text.endswith("}\n") and '\n  "1": [' in text  # indented by 2, newline at the end
    assert json.loads(text) == {
        "1": [0.5, 3, None],
        "array": [[1.0, None], [None, 2.0]],
        "path": "runs/x",
        "nested": [{"k": True}],
    }
    assert type(to_jsonable(np.int64(3))) is int and to_jsonable(-math.inf) is None


def test_nulls_become_nan_again_one_level_down():
    back = nulls_to_nan({"a": None, "b": 1.5, "c": {"d": None}})
    assert math.isnan(back["a"]) and back["b"] == 1.5 and math.isnan(back["c"]["d"])
    assert math.isnan(nulls_to_nan(None)) and nulls_to_nan("x") == "x"


def test_a_checkpoint_saved_atomically_loads_back(tmp_path):
    state = {"w": torch.arange(6.0).reshape(2, 3), "step": 7}
    atomic_torch_save(state, tmp_path / "c.pt")
    loaded = torch.load(tmp_path / "c.pt", weights_only=True)
    assert loaded["step"] == 7 and torch.equal(loaded["w"], state["w"])


def test_a_folder_appears_only_when_its_block_ends_well(tmp_path):
    out = tmp_path / "run"
    with atomic_folder(out) as building:
        (building / "a.txt").write_text("x")
        assert not out.exists() and building.parent == tmp_path
    assert (out / "a.txt").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]

    failed = tmp_path / "failed"
    with pytest.raises(RuntimeError), atomic_folder(failed) as building:
        (building / "a.txt").write_text("x")
        raise RuntimeError("stop")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing left behind


def test_an_existing_folder_is_replaced_only_if_empty(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with atomic_folder(empty) as building:
        (building / "new.txt").write_text("y")
    assert (empty / "new.txt").read_text() == "y"
    message = f"folder {empty} already exists and is not empty"
    with pytest.raises(FileExistsError, match=f"^{re.escape(message)}$"), atomic_folder(empty):
        pass
    a_file = tmp_path / "file"
    a_file.write_text("z")
    with pytest.raises(FileExistsError, match="already exists"), atomic_folder(a_file):
        pass
    assert a_file.read_text() == "z"
