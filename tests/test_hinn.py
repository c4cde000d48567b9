"""HINN: features, dataset (schema, resume, corruption), model, checkpoints, policy, CLI."""

from __future__ import annotations

import argparse
import json
import math
import warnings

import numpy as np
import pytest
import torch

from fa_marl.common.files import atomic_torch_save
from fa_marl.config import ROUTE_TYPES, EnvConfig
from fa_marl.envs import FollowAheadEnv, ScriptedHuman
from fa_marl.hinn.dataset import (
    FIELDS,
    CollectSettings,
    DatasetError,
    collect,
    load_dataset,
)
from fa_marl.hinn.features import (
    FEATURE_NAMES,
    FeatureSpec,
    person_features,
    reduce_lidar,
    target_array,
)
from fa_marl.hinn.model import (
    CheckpointError,
    HinnNet,
    HinnPredictor,
    ModelConfig,
    checkpoint_dict,
    ctrv_targets_torch,
    load_checkpoint,
)

TINY = CollectSettings(seed=3, shard_episodes=1, max_steps=80)  # 61 samples per episode
TINY_SAMPLES = 300  # -> 5 episodes, one of each route type


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny nets: threads only add contention on a shared machine
    yield
    torch.set_num_threads(threads)


@pytest.fixture(autouse=True)
def _quiet_planner():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=RuntimeWarning, module="fa_marl.envs.planner")
        yield


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("hinn") / "data"
    summary = collect(out, TINY_SAMPLES, workers=1, settings=TINY, progress=False)
    assert summary["complete"]
    return out


@pytest.fixture(scope="module")
def tiny_checkpoint(tiny_dataset, tmp_path_factory):
    from fa_marl.hinn.train import TrainConfig, train

    out = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    summary = train(
        tiny_dataset,
        out,
        model_config=ModelConfig(hidden=(16, 16)),
        train_config=TrainConfig(epochs=3, batch_size=64),
        command="test",
        progress=False,
    )
    return out, summary


def _env(config=None):
    config = config or EnvConfig(robot_action="goal")
    env = FollowAheadEnv(config)
    env.reset(seed=1)
    return env


# -- features -----------------------------------------------------------------------------
def test_reduce_lidar_bins_min_and_range():
    ranges = np.full(64, 6.0)
    ranges[0] = 3.0  # first bin
    ranges[63] = 1.5  # last bin
    out = reduce_lidar(ranges, 6.0, 20)
    assert out.shape == (20,)
    assert out[0] == pytest.approx(0.5) and out[-1] == pytest.approx(0.25)
    np.testing.assert_array_equal(out[1:-1], 1.0)
    assert np.all((out > 0) & (out <= 1))


def test_person_features_layout():
    env = _env()
    human = ScriptedHuman(env.config)
    obs = env._observations(env.world.poses())
    for _ in range(12):
        obs, *_ = env.step({"robot_0": np.array([0.3, 0.0]), "human_0": human(obs["human_0"])})
    f = person_features(env)
    assert f.shape == (len(FEATURE_NAMES),) == (45,) and f.dtype == np.float32
    named = dict(zip(FEATURE_NAMES, f))
    v, w = env.world.velocity[1]
    assert named["v"] == pytest.approx(v, abs=1e-6) and named["w"] == pytest.approx(w, abs=1e-6)
    theta = env.world.poses()[1, 2]
    assert named["sin_heading"] == pytest.approx(math.sin(theta), abs=1e-6)
    # the newest history position is 1 step behind the person: along -x, about v*dt away
    assert named["hist_x4"] < 0 and abs(named["hist_x4"] + v * env.config.dt) < 0.02
    lidar = f[-20:]
    assert np.all((lidar > 0) & (lidar <= 1))
    robot = env.world.poses()[0]
    dist = math.hypot(named["robot_x"], named["robot_y"])
    assert dist == pytest.approx(np.linalg.norm(robot[:2] - env.world.poses()[1, :2]), abs=1e-5)


def test_target_array_straight_and_turn():
    dt, v = 0.1, 0.5
    t = np.arange(40) * dt
    traj = np.stack((3 + v * t * math.cos(0.7), 2 + v * t * math.sin(0.7), np.full(40, 0.7)), 1)
    target = target_array(traj, (0.5, 1.0, 2.0), dt)
    assert target.shape == (20, 3, 4)
    np.testing.assert_allclose(target[:, :, 0], np.tile([0.25, 0.5, 1.0], (20, 1)), atol=1e-6)
    np.testing.assert_allclose(target[:, :, 1], 0, atol=1e-6)
    np.testing.assert_allclose(target[:, :, 3], 1, atol=1e-6)
    # turning in place by 0.1 rad per step: heading change h/dt * 0.1
    spin = np.zeros((30, 3))
    spin[:, 2] = 0.1 * np.arange(30)
    target = target_array(spin, (0.5, 1.0, 2.0), dt)
    np.testing.assert_allclose(target[0, :, 2], np.sin([0.5, 1.0, 2.0]), atol=1e-6)


# -- dataset ------------------------------------------------------------------------------
def test_dataset_schema_and_split(tiny_dataset):
    ds = load_dataset(tiny_dataset)
    meta = ds.metadata
    assert meta["complete"] and meta["counts"]["total"] >= TINY_SAMPLES
    assert meta["feature_names"] == FEATURE_NAMES
    assert meta["horizons_s"] == [0.5, 1.0, 2.0]
    assert {"fa_marl", "git_commit", "sim_source_sha256"} <= set(meta["code_version"])
    assert meta["env_config"]["terminate_on_obstacle_collision"] is False
    assert meta["request"]["samples"] == TINY_SAMPLES
    episodes = {}
    for name in ("train", "val", "test"):
        td = ds.split(name)
        assert set(td.keys()) == set(FIELDS)
        n = td.batch_size[0]
        assert n == meta["counts"][name] > 0
        assert td["features"].shape == (n, 45) and td["features"].dtype == torch.float32
        assert td["target"].shape == (n, 3, 4)
        assert td["near_obstacle"].dtype == torch.bool
        lidar = td["features"][:, -20:]
        assert bool(((lidar > 0) & (lidar <= 1)).all())  # no sentinels
        assert bool(torch.isfinite(td["features"]).all() and torch.isfinite(td["target"]).all())
        episodes[name] = set(td["episode"].tolist())
        assert sorted(episodes[name]) == meta["split_episodes"][name]
    assert not (episodes["train"] & episodes["val"] or episodes["train"] & episodes["test"])
    assert not episodes["val"] & episodes["test"]
    routes = torch.cat([ds.split(s)["route_type"] for s in ("train", "val", "test")])
    assert set(routes.tolist()) == set(range(len(ROUTE_TYPES)))


def _all_arrays(path):
    ds = load_dataset(path)
    return {(s, k): ds.split(s)[k].numpy().copy() for s in ("train", "val", "test") for k in FIELDS}


def test_resume_after_interruption_equals_uninterrupted(tiny_dataset, tmp_path):
    out = tmp_path / "resumed"
    part = collect(out, TINY_SAMPLES, settings=TINY, max_new_shards=2, progress=False)
    assert not part["complete"] and part["new_shards"] == 2
    assert not (out / "metadata.json").exists()
    with pytest.raises(DatasetError, match="resume"):
        load_dataset(out)
    # a crash in the middle of writing a shard leaves only a temp file: it is never read
    (out / "shards" / ".shard_00002.npz.x.tmp").write_bytes(b"partial")
    # a damaged shard (not possible with atomic writes, but disks fail) is redone
    (out / "shards" / "shard_00001.npz").write_bytes(b"garbage")
    done = collect(out, TINY_SAMPLES, settings=TINY, workers=2, progress=False)
    assert done["complete"] and done["new_shards"] == 4
    assert not list((out / "shards").glob(".*.tmp"))
    a, b = _all_arrays(out), _all_arrays(tiny_dataset)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=str(key))
    assert (
        load_dataset(out).metadata["split_episodes"]
        == load_dataset(tiny_dataset).metadata["split_episodes"]
    )
    # a finished collection is not redone; other settings are refused
    again = collect(out, TINY_SAMPLES, settings=TINY, progress=False)
    assert again.get("already_complete")
    with pytest.raises(DatasetError, match="different settings"):
        collect(out, TINY_SAMPLES, settings=CollectSettings(seed=4), progress=False)


def test_missing_and_corrupt_dataset_errors(tiny_dataset, tmp_path):
    import shutil

    with pytest.raises(DatasetError, match="fa-marl collect"):
        load_dataset(tmp_path / "nothing")
    bad = tmp_path / "copy"
    shutil.copytree(tiny_dataset, bad)
    meta = json.loads((bad / "metadata.json").read_text())
    memmap = bad / meta["dataset_dir"] / "train" / "features.memmap"
    memmap.write_bytes(memmap.read_bytes()[:100])  # truncated
    with pytest.raises(DatasetError, match="corrupt"):
        load_dataset(bad)
    (bad / "metadata.json").write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt"):
        load_dataset(bad)
    shutil.rmtree(bad / meta["dataset_dir"])
    (bad / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match="corrupt"):
        load_dataset(bad)


# -- model --------------------------------------------------------------------------------
def test_model_overfits_tiny_batch(tiny_dataset):
    from fa_marl.hinn.train import overfit_tiny_batch

    td = load_dataset(tiny_dataset).train[:64]
    first, last = overfit_tiny_batch(td["features"].clone(), td["target"].clone(), steps=300)
    assert last < first / 10, (first, last)


def test_ctrv_torch_matches_numpy():
    from fa_marl.algos.predictors import ctrv_predict

    v = np.array([0.5, 0.3, 0.0, 0.6])
    w = np.array([0.0, 0.4, 1.0, -0.8])
    h = np.array([0.5, 1.0, 2.0])
    ref = ctrv_predict(v, w, h)
    got = ctrv_targets_torch(torch.tensor(v), torch.tensor(w), torch.tensor(h)).numpy()
    np.testing.assert_allclose(got[..., :2], ref[..., :2], atol=1e-9)
    np.testing.assert_allclose(got[..., 2], np.sin(ref[..., 2]), atol=1e-9)


@pytest.mark.parametrize("residual", ["none", "ctrv"])
def test_checkpoint_roundtrip_and_numpy_inference(tmp_path, residual):
    net = HinnNet(ModelConfig(hidden=(8, 8), residual=residual))
    x = torch.randn(50, 45)
    x[:, 0] = x[:, 0].abs() * 0.3
    net.fit_normalisation(x, torch.randn(50, 3, 4))
    path = tmp_path / "m.pt"
    atomic_torch_save(checkpoint_dict(net), path)
    loaded, ckpt = load_checkpoint(path)
    with torch.no_grad():
        ref = net(x).numpy()
        np.testing.assert_allclose(loaded(x).numpy(), ref, atol=1e-6)
    np.testing.assert_allclose(HinnPredictor(loaded).predict(x.numpy()), ref, atol=1e-5)


def test_missing_and_corrupt_checkpoint_errors(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match="HINN checkpoint .*garbage.pt is corrupt"):
        load_checkpoint(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weight": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="corrupt or not a HINN checkpoint"):
        load_checkpoint(foreign)
    net = HinnNet(ModelConfig(hidden=(8,)))
    ckpt = checkpoint_dict(net)
    ckpt["state_dict"]["mlp.0.weight"] = torch.zeros(3, 3)
    wrong = tmp_path / "wrong.pt"
    torch.save(ckpt, wrong)
    with pytest.raises(CheckpointError, match="shape"):
        load_checkpoint(wrong)
    good = tmp_path / "good.pt"
    atomic_torch_save(checkpoint_dict(net), good)
    good.write_bytes(good.read_bytes()[:-200])  # truncated
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(good)


def test_train_writes_checkpoint_curve_and_metrics(tiny_checkpoint):
    out, summary = tiny_checkpoint
    net, ckpt = load_checkpoint(out)
    assert ckpt["extra"]["final"] and ckpt["extra"]["command"] == "test"
    assert summary["epochs_run"] == 3 and 0 <= summary["best_epoch"] < 3
    log_dir = out.with_name(out.stem + "_train")
    assert (log_dir / "loss_curve.png").stat().st_size > 1000
    history = json.loads((log_dir / "history.json").read_text())["history"]
    assert len(history) == 3 and all(h["val_loss"] > 0 for h in history)
    overall = summary["test_metrics"]["overall"]
    assert set(overall) == {"hinn", "cv", "ctrv"} and set(overall["cv"]) == {
        "n",
        "0.5",
        "1.0",
        "2.0",
    }
    assert torch.all(net.in_std > 0) and not torch.all(net.in_mean == 0)  # fitted on train


def test_prediction_report(tiny_dataset, tiny_checkpoint, tmp_path):
    from fa_marl.hinn.evaluate import format_table, prediction_report, write_report

    ds = load_dataset(tiny_dataset)
    report = prediction_report(ds, HinnPredictor.from_checkpoint(tiny_checkpoint[0]), "test")
    groups = {"overall", *ROUTE_TYPES, "curve", "near_obstacle", "open"}
    for name in ("hinn", "cv", "ctrv"):
        assert set(report["predictors"][name]) == groups
        overall = report["predictors"][name]["overall"]
        assert overall["0.5"]["ade"] == pytest.approx(overall["0.5"]["fde"])
    assert "ratio_at_most_0.8" in report["criteria"]
    json_path, png_path = write_report(report, tmp_path)
    assert json.loads(json_path.read_text())["split"] == "test" and png_path.exists()
    assert "| overall | ctrv |" in format_table(report)


# -- policy -------------------------------------------------------------------------------
class FixedPredictor:
    """Predicts the same poses (x, y, theta) at every horizon step, whatever the features."""

    horizons = np.array([0.5, 1.0, 2.0])

    def __init__(self, poses):
        self.poses = np.asarray(poses, float)
        self.calls = 0

    def predict(self, features):
        self.calls += 1
        assert features.shape == (1, 45)
        p = self.poses
        return np.stack((p[:, 0], p[:, 1], np.sin(p[:, 2]), np.cos(p[:, 2])), -1)[None]


def test_hinn_policy_goal_follows_the_prediction():
    from fa_marl.algos.policies import make_policy, policy_names

    assert "hinn" in policy_names()
    config = EnvConfig(robot_action="goal")
    env = _env(config)
    poses = [[0.2, 0.0, 0.0], [0.5, 0.4, 0.6], [1.0, 1.0, 1.2]]
    policy = make_policy("hinn", config, predictor=FixedPredictor(poses), lookahead=1.0, ahead=1.5)
    assert policy.privileged and policy.action_mode == "goal"
    action = policy.act(np.zeros(1), env)
    expected = np.array([0.5 + 1.5 * math.cos(0.6), 0.4 + 1.5 * math.sin(0.6)]) / 5.0
    np.testing.assert_allclose(action, expected, atol=1e-9)
    heuristic = make_policy("heuristic", config).act(np.zeros(1))
    assert np.abs(action - heuristic).max() > 0.05  # the prediction moves the goal
    # interpolation between horizons; lookahead 0 is the heuristic
    default = make_policy("hinn", config, predictor=FixedPredictor(poses))  # 1 s, 1 m ahead
    expected = np.array([0.5 + math.cos(0.6), 0.4 + math.sin(0.6)]) / 5.0
    np.testing.assert_allclose(default.act(np.zeros(1), env), expected, atol=1e-9)
    half = make_policy("hinn", config, predictor=FixedPredictor(poses), lookahead=1.5)
    pose = half.predicted_pose(env)
    np.testing.assert_allclose(pose, [0.75, 0.7, 0.9], atol=1e-9)
    zero = make_policy("hinn", config, predictor=FixedPredictor(poses), lookahead=0.0, ahead=None)
    np.testing.assert_allclose(zero.act(np.zeros(1), env), heuristic, atol=1e-9)
    # the kinematic controls: CTRV's goal from the person's measured (v, w)
    ctrv = make_policy("hinn", config, predictor="ctrv", lookahead=1.0)
    ctrv.act(np.zeros(1), env)
    from fa_marl.algos.predictors import ctrv_predict

    v, w = env.world.velocity[1]
    np.testing.assert_allclose(
        ctrv.last_prediction, ctrv_predict(np.array([v]), np.array([w]), [1.0])[0, 0], atol=1e-6
    )
    with pytest.raises(ValueError, match="privileged"):
        policy.act(np.zeros(1), None)
    with pytest.raises(ValueError, match="lookahead"):
        make_policy("hinn", config, predictor=FixedPredictor(poses), lookahead=3.0)


def test_hinn_policy_with_a_checkpoint_runs(tiny_checkpoint):
    from fa_marl.algos.policies import make_policy

    config = EnvConfig(robot_action="goal")
    env = FollowAheadEnv(config)
    human = ScriptedHuman(config)
    obs, _ = env.reset(seed=2)
    policy = make_policy("hinn", config, checkpoint=str(tiny_checkpoint[0]))
    for _ in range(5):
        action = policy.act(obs["robot_0"], env)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1)
        obs, *_ = env.step({"robot_0": action, "human_0": human(obs["human_0"])})
    with pytest.raises(CheckpointError, match="not found"):
        make_policy("hinn", config, checkpoint="/nonexistent/hinn.pt")


def test_shipped_checkpoint_loads_and_matches_manifest():
    from fa_marl.common.files import file_sha256
    from fa_marl.common.manifest import read_manifest
    from fa_marl.hinn.model import DEFAULT_CHECKPOINT

    if not DEFAULT_CHECKPOINT.exists():
        pytest.skip("no shipped checkpoint in this checkout")
    net, ckpt = load_checkpoint()
    manifest = read_manifest(DEFAULT_CHECKPOINT.with_suffix(".json"))
    assert manifest["sha256"] == file_sha256(DEFAULT_CHECKPOINT)
    assert DEFAULT_CHECKPOINT.stat().st_size < 2_000_000
    assert manifest["commands"]["train"].startswith("fa-marl train-hinn")
    assert ckpt["feature_names"] == FeatureSpec().names


# -- CLI ----------------------------------------------------------------------------------
def _parser():
    from fa_marl.hinn.cli import register

    parser = argparse.ArgumentParser(prog="fa-marl")
    register(parser.add_subparsers(dest="command"))
    return parser


def test_cli_registers_subcommands_and_reports_errors(tmp_path, capsys):
    parser = _parser()
    for argv in (
        ["collect", "--out", "x"],
        ["train-hinn", "--data", "x"],
        ["predict-eval", "--data", "x"],
    ):
        assert callable(parser.parse_args(argv).func)
    args = parser.parse_args(["train-hinn", "--data", str(tmp_path / "missing")])
    assert args.func(args) == 1
    assert "no HINN dataset" in capsys.readouterr().err
    args = parser.parse_args(
        ["predict-eval", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]
    )
    assert args.func(args) == 1


def test_cli_predict_eval_writes_files(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    parser = _parser()
    out = tmp_path / "pred"
    args = parser.parse_args(
        [
            "predict-eval",
            "--data",
            str(tiny_dataset),
            "--checkpoint",
            str(tiny_checkpoint[0]),
            "--out",
            str(out),
        ]
    )
    assert args.func(args) == 0
    assert (out / "prediction.json").exists() and (out / "prediction.png").exists()
    assert "HINN/CTRV" in capsys.readouterr().out


def test_cli_collect_interrupted_then_resumed(tmp_path, capsys):
    parser = _parser()
    out = tmp_path / "d"
    argv = ["collect", "--out", str(out), "--samples", "100", "--workers", "1"]
    argv += ["--shard-episodes", "1", "--no-progress"]
    args = parser.parse_args([*argv, "--max-shards", "0"])
    assert args.func(args) == 1  # stopped before any shard: not a dataset yet
    assert "rerun without --max-shards" in capsys.readouterr().out
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    assert load_dataset(out).metadata["request"]["command"].startswith("fa-marl ")
