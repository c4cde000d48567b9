"""TrainingRun: a resumed run equals an uninterrupted one (parameters and CSV rows, also after
a killed process), config mismatches are refused by name, checkpoints are never half
written, a NaN loss stops the run with the last good checkpoint intact, manifests verify.

Run as a script (``python tests/test_training_run.py OUT STOP``) it trains the toy learner
into OUT and kills its own process (``os._exit``) after step STOP: a real interruption.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch

from fa_marl.common.files import file_sha256
from fa_marl.common.manifest import manifest_path, read_manifest, verify_checkpoint
from fa_marl.config import EnvConfig
from fa_marl.training import (
    NonFiniteLossError,
    RunConfigMismatch,
    RunFolderError,
    TrainingRun,
    check_finite,
    progress_bar,
    tensorboard_available,
)

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    steps: int = 20  #: updates in all
    lr: float = 0.05  #: Adam step size
    batch: int = 8  #: samples per update ("env steps" per update)
    save_every: int = 5  #: updates between checkpoints


def train_toy(out, cfg=ToyConfig(), stop_at=None, nan_at=None, kill=False, **run_kwargs):
    """A tiny seeded regression trained with Adam on minibatches drawn by its own generator;
    a 'buffer' of recent losses rides along in the state. Returns (model, run)."""
    run_kwargs.setdefault("tensorboard", False)
    run = TrainingRun(
        out, method="toy", config=cfg, env_config=EnvConfig(), seed=0, command="toy", **run_kwargs
    )
    data = torch.Generator().manual_seed(1)
    x = torch.randn(64, 3, generator=data)
    y = x @ torch.tensor([[1.0], [-2.0], [0.5]]) + 0.1 * torch.randn(64, 1, generator=data)
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 1)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(0)
    buffer: list[float] = []
    step = 0
    state = run.load_latest()
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        gen.set_state(state["rng"])
        buffer = list(state["buffer"])
        step = state["updates"]
    bar = progress_bar(cfg.steps, initial=run.step, desc="toy", disable=True)
    while step < cfg.steps:
        idx = torch.randint(0, len(x), (cfg.batch,), generator=gen)
        loss = torch.nn.functional.mse_loss(model(x[idx]), y[idx])
        if nan_at == step + 1:
            loss = loss * float("nan")
        run.check_finite({"loss": loss}, step + 1)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        bar.update(1)
        value = float(loss.detach())
        buffer = (buffer + [value])[-4:]
        run.log(step, loss=value, weight_norm=float(model.weight.detach().norm()))
        if step % cfg.save_every == 0:
            state = {
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "rng": gen.get_state(),
                "buffer": buffer,
                "updates": step,
            }
            run.save(
                state,
                step=step,
                env_steps=step * cfg.batch,
                score=-value,
                export={"model": model.state_dict()},
                evaluation={"loss": value},
            )
        if stop_at is not None and step == stop_at:
            if kill:
                os._exit(3)  # no clean-up: a crash
            break
    bar.close()
    run.close()
    return model, run


def csv_files(run_dir):
    scalars = Path(run_dir) / "csv" / "scalars"
    return {p.name: p.read_text() for p in sorted(scalars.glob("*.csv"))}


def assert_same_result(a, b, dir_a, dir_b):
    for (name, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(pa, pb), name
    logs_a, logs_b = csv_files(dir_a), csv_files(dir_b)
    assert set(logs_a) == {"loss.csv", "weight_norm.csv"}
    assert logs_a == logs_b
    assert len(logs_a["loss.csv"].splitlines()) == ToyConfig().steps


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "whole"
    model, _ = train_toy(out)
    return model, out


def test_resume_in_a_new_object_equals_uninterrupted(tmp_path, uninterrupted):
    whole, whole_dir = uninterrupted
    out = tmp_path / "run"
    _, first = train_toy(out, stop_at=12)  # saved at 10, logged 11 and 12 after it
    assert first.step == 10 and len(csv_files(out)["loss.csv"].splitlines()) == 12
    resumed, run = train_toy(out)
    assert run.resumed_from == 10
    assert_same_result(whole, resumed, whole_dir, out)
    sessions = __import__("json").loads((out / "sessions.json").read_text())
    assert [s["resumed_from_step"] for s in sessions] == [None, 10]


def test_resume_after_a_killed_process_equals_uninterrupted(tmp_path, uninterrupted):
    whole, whole_dir = uninterrupted
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, __file__, str(out), "13"], env=env, capture_output=True, timeout=300
    )
    assert proc.returncode == 3, proc.stderr.decode()[-2000:]
    assert len(csv_files(out)["loss.csv"].splitlines()) == 13
    resumed, _ = train_toy(out)
    assert_same_result(whole, resumed, whole_dir, out)


def test_a_finished_run_resumes_to_nothing_more(tmp_path, uninterrupted):
    whole, whole_dir = uninterrupted
    out = tmp_path / "run"
    train_toy(out)
    again, run = train_toy(out)
    assert run.step == 20
    assert_same_result(whole, again, whole_dir, out)


def test_config_mismatch_names_the_keys(tmp_path):
    out = tmp_path / "run"
    train_toy(out, stop_at=5)
    with pytest.raises(RunConfigMismatch) as err:
        train_toy(out, cfg=ToyConfig(lr=0.01))
    assert "train_config.lr: 0.05 in the run, 0.01 now" in str(err.value)
    assert err.value.differences == ["train_config.lr: 0.05 in the run, 0.01 now"]
    with pytest.raises(RunConfigMismatch, match=r"env_config\.lidar_rays: 64 in the run, 32 now"):
        TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(lidar_rays=32))
    with pytest.raises(RunConfigMismatch, match="seed: 0 in the run, 1 now"):
        TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=1)
    # restart: the old run's files go, the new config is the run's
    _, run = train_toy(out, cfg=ToyConfig(lr=0.01, steps=5), restart=True)
    assert run.resumed_from is None and run.step == 5
    assert len(csv_files(out)["loss.csv"].splitlines()) == 5


def test_a_run_made_before_a_config_field_existed_resumes_at_its_default(tmp_path):
    """A field added to the config class after a run was made (absent from its stored
    config) reads as its default: the same config resumes; another value is a mismatch."""
    import json

    out = tmp_path / "run"
    train_toy(out, stop_at=5)
    record = json.loads((out / "config.json").read_text())
    del record["train_config"]["save_every"]  # as written before the field existed
    (out / "config.json").write_text(json.dumps(record))
    _, run = train_toy(out)
    assert run.resumed_from == 5 and run.step == 20
    del record["train_config"]["lr"]
    (out / "config.json").write_text(json.dumps(record))
    with pytest.raises(RunConfigMismatch, match="train_config.save_every: 5 in the run, 4 now"):
        train_toy(out, cfg=ToyConfig(save_every=4))


def test_a_folder_that_is_not_a_run_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match="not a training run folder"):
        TrainingRun(tmp_path, method="toy", config=ToyConfig())


def test_save_or_log_before_load_latest_is_refused(tmp_path):
    out = tmp_path / "run"
    train_toy(out, stop_at=5)
    run = TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=0)
    with pytest.raises(RunFolderError, match="call load_latest"):
        run.save({}, step=1, env_steps=1)
    with pytest.raises(RunFolderError, match="call load_latest"):
        run.log(1, loss=0.0)


def test_checkpoint_is_never_half_written(tmp_path, monkeypatch):
    out = tmp_path / "run"
    train_toy(out, stop_at=10)
    last = out / "checkpoints" / "last.pt"
    before = last.read_bytes()
    import fa_marl.common.files as files

    def broken_fsync(fd):
        raise OSError("disk full (simulated)")

    run = TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=0)
    state = run.load_latest()
    monkeypatch.setattr(files.os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        run.save({**state, "updates": 999}, step=15, env_steps=120)
    monkeypatch.undo()
    assert last.read_bytes() == before  # the old checkpoint, whole
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "best.json",
        "best.pt",
        "last.json",
        "last.pt",
    ]  # no temporary file left behind
    verify_checkpoint(last, read_manifest(manifest_path(last)))
    again = TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=0)
    assert again.load_latest()["updates"] == 10


def test_stale_manifest_is_rewritten_from_the_checkpoint(tmp_path):
    out = tmp_path / "run"
    train_toy(out, stop_at=10)
    last = out / "checkpoints" / "last.pt"
    manifest_path(last).unlink()  # as if killed between the checkpoint and its manifest
    run = TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=0)
    assert run.load_latest()["updates"] == 10
    verify_checkpoint(last, read_manifest(manifest_path(last)))


def test_nan_loss_stops_and_keeps_the_last_checkpoint(tmp_path, uninterrupted):
    out = tmp_path / "run"
    with pytest.raises(NonFiniteLossError) as err:
        train_toy(out, nan_at=13)
    text = str(err.value)
    assert "non-finite loss at step 13: loss=" in text and "nan" in text
    assert "last good checkpoint" in text and "(step 10) is kept" in text
    last = out / "checkpoints" / "last.pt"
    verify_checkpoint(last, read_manifest(manifest_path(last)))
    state = torch.load(last, weights_only=True)
    assert state["step"] == 10 and state["state"]["updates"] == 10
    resumed, _ = train_toy(out)  # the cause gone, the run resumes and ends as it should
    assert_same_result(uninterrupted[0], resumed, uninterrupted[1], out)


def test_check_finite_on_numbers_and_tensors():
    check_finite({"a": 1.0, "b": torch.tensor([0.5, 2.0]), "skipped": None}, 3)
    with pytest.raises(NonFiniteLossError, match=r"step 4: b=inf"):
        check_finite({"a": 1.0, "b": float("inf")}, 4)
    with pytest.raises(NonFiniteLossError, match=r"q=\[1.0, nan\]"):
        check_finite({"q": torch.tensor([1.0, float("nan")])}, 5, kept="kept X")


def test_manifests_best_export_and_publish(tmp_path, uninterrupted):
    _, out = uninterrupted
    last, best = out / "checkpoints" / "last.pt", out / "checkpoints" / "best.pt"
    for path in (last, best):
        manifest = read_manifest(manifest_path(path))
        assert verify_checkpoint(path, manifest) == file_sha256(path)
        assert manifest["method"] == "toy" and manifest["seed"] == 0
        assert manifest["env_config"] == EnvConfig().to_dict() | {
            "scenario": manifest["env_config"]["scenario"]
        }
        assert manifest["train_config"] == dataclasses.asdict(ToyConfig())
        assert manifest["env_steps"] == manifest["step"] * ToyConfig().batch
    assert read_manifest(manifest_path(last))["step"] == 20
    best_manifest = read_manifest(manifest_path(best))
    assert best_manifest["score"] == -best_manifest["evaluation"]["loss"]
    assert set(torch.load(best, weights_only=True)) == {"model"}  # the small export
    config = __import__("json").loads((out / "config.json").read_text())
    assert config["method"] == "toy" and config["command"] == "toy"
    assert config["train_config"]["lr"] == 0.05 and "git_commit" in config["code_version"]
    run = TrainingRun(out, method="toy", config=ToyConfig(), env_config=EnvConfig(), seed=0)
    run.load_latest()
    dest = run.publish(tmp_path / "shipped" / "toy_v1.pt")
    published = read_manifest(manifest_path(dest))
    verify_checkpoint(dest, published)
    assert published["checkpoint"] == "toy_v1.pt"
    assert published["code_version"] == best_manifest["code_version"]
    assert published["step"] == best_manifest["step"]


def test_tensorboard_is_optional(tmp_path):
    if tensorboard_available():
        _, run = train_toy(tmp_path / "tb", cfg=ToyConfig(steps=5), tensorboard=True)
        assert any((tmp_path / "tb" / "tensorboard").rglob("events.out.tfevents.*"))
        return
    with pytest.raises(RunFolderError, match="pip install tensorboard"):
        train_toy(tmp_path / "tb", cfg=ToyConfig(steps=5), tensorboard=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train_toy(tmp_path / "auto", cfg=ToyConfig(steps=5), tensorboard=None)
    assert any("tensorboard package is not installed" in str(w.message) for w in caught)
    assert len(csv_files(tmp_path / "auto")["loss.csv"].splitlines()) == 5


def test_progress_bar_starts_at_the_resumed_step():
    bar = progress_bar(20, initial=10, disable=False)
    assert bar.n == 10 and bar.total == 20
    bar.close()


if __name__ == "__main__":
    train_toy(sys.argv[1], stop_at=int(sys.argv[2]), kill=True)
    sys.exit(0)  # not reached
