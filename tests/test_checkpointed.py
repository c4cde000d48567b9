"""CheckpointedPolicy: loading, SHA-256 verification, env-fit checks, describe(), and the
``hinn`` policy on top of it (shipped checkpoint, a copy, a missing one)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from fa_marl.algos.checkpointed import (
    CheckpointedPolicy,
    CheckpointError,
    CheckpointMismatchError,
    layout_record,
    limit_worker_threads,
)
from fa_marl.algos.policies import make_policy
from fa_marl.common.files import atomic_torch_save, file_sha256
from fa_marl.common.manifest import ManifestError, manifest_path, write_manifest
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import FollowAheadEnv
from fa_marl.envs.observation import human_layout, robot_layout
from fa_marl.envs.scripted_human import ScriptedHuman


class ToyPolicy(CheckpointedPolicy):
    """A linear map from robot_0's observation to its action (goal mode)."""

    action_mode = "goal"
    method = "toy"

    def load_payload(self, payload):
        if not isinstance(payload, dict) or "net" not in payload:
            raise CheckpointError(f"checkpoint {self.checkpoint} is not a toy checkpoint")
        size = robot_layout(self.config).size
        self.net = torch.nn.Linear(size, 2)
        self.net.load_state_dict(payload["net"])

    def act(self, observation, env=None):
        with torch.no_grad():
            out = self.net(torch.as_tensor(observation, dtype=torch.float32))
        return np.clip(out.numpy(), -1.0, 1.0)


class ToyPerson(ToyPolicy):
    """The same on human_0's side (a learned person)."""

    agent = "human_0"

    def load_payload(self, payload):
        self.net = torch.nn.Linear(human_layout(self.config).size, 2)
        self.net.load_state_dict(payload["net"])


def write_toy(path, config, *, layout=True, agent="robot_0", method="toy"):
    """A toy checkpoint (a seeded Linear's state_dict) and its manifest."""
    torch.manual_seed(0)
    size = (robot_layout if agent == "robot_0" else human_layout)(config).size
    net = torch.nn.Linear(size, 2)
    atomic_torch_save({"net": net.state_dict()}, path)
    extra = {"layout": layout_record(config, agent)} if layout else {}
    write_manifest(
        path,
        method=method,
        command="pytest toy",
        seed=3,
        env_config=config.to_dict(),
        env_steps=1234,
        wall_time_s=1.5,
        **extra,
    )
    return path


GOAL = EnvConfig(robot_action="goal")


def test_loads_and_describes(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    policy = ToyPolicy(GOAL, checkpoint=str(path))
    env = FollowAheadEnv(GOAL)
    obs, _ = env.reset(seed=0)
    action = policy.act(obs["robot_0"])
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)
    info = policy.describe()
    assert info["checkpoint"] == str(path)
    assert info["checkpoint_sha256"] == file_sha256(path)
    manifest = info["manifest"]
    assert manifest["method"] == "toy" and manifest["seed"] == 3
    assert manifest["env_steps"] == 1234 and manifest["command"] == "pytest toy"
    assert "git_commit" in manifest["code_version"]
    assert "env_differences" not in info


def test_flipped_byte_is_refused(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ManifestError, match=r"toy\.pt does not match its manifest"):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_missing_manifest_is_refused(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    manifest_path(path).unlink()
    with pytest.raises(ManifestError, match=r"manifest .*toy\.json .*does not exist"):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_corrupt_manifest_and_missing_checkpoint(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    manifest_path(path).write_text("{not json")
    with pytest.raises(ManifestError, match="not valid JSON"):
        ToyPolicy(GOAL, checkpoint=str(path))
    with pytest.raises(CheckpointError, match=r"nothing\.pt not found"):
        ToyPolicy(GOAL, checkpoint=str(tmp_path / "nothing.pt"))


def test_unreadable_checkpoint_with_a_matching_manifest(tmp_path):
    path = tmp_path / "toy.pt"
    path.write_bytes(b"\x00 not a torch file" * 4)
    write_manifest(
        path, method="toy", command="x", seed=0, env_config=GOAL.to_dict(), env_steps=0,
        wall_time_s=0,
    )  # fmt: skip
    with pytest.raises(CheckpointError, match=r"toy\.pt is corrupt: it cannot be read"):
        ToyPolicy(GOAL, checkpoint=str(path))


@pytest.mark.parametrize("layout", [True, False])
def test_action_mode_mismatch_names_both(tmp_path, layout):
    path = write_toy(tmp_path / "toy.pt", EnvConfig(robot_action="velocity"), layout=layout)
    with pytest.raises(
        CheckpointMismatchError,
        match=r"toy\.pt was trained with robot_action='velocity' but the env has 'goal'",
    ):
        ToyPolicy(GOAL, checkpoint=str(path))


@pytest.mark.parametrize("layout", [True, False])
def test_lidar_mismatch_names_sizes_and_rays(tmp_path, layout):
    path = write_toy(tmp_path / "toy.pt", GOAL, layout=layout)  # 64 rays
    with pytest.raises(CheckpointMismatchError) as err:
        ToyPolicy(GOAL.replace(lidar_rays=128), checkpoint=str(path))
    text = str(err.value)
    assert "expects a 111-value robot_0 observation (lidar_rays=64" in text
    assert "the env gives 175 (lidar_rays=128" in text
    assert "lidar 64 vs lidar 128" in text


def test_method_mismatch(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL, method="td3")
    with pytest.raises(CheckpointMismatchError, match="trained by method 'td3'"):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_meaning_differences_are_recorded_not_refused(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    policy = ToyPolicy(GOAL.replace(lidar_range=8.0), checkpoint=str(path))
    assert policy.describe()["env_differences"] == ["lidar_range"]


def test_person_side(tmp_path):
    path = write_toy(tmp_path / "person.pt", GOAL, agent="human_0")
    person = ToyPerson(EnvConfig(robot_action="velocity"), checkpoint=str(path))  # any mode
    env = FollowAheadEnv(GOAL)
    obs, _ = env.reset(seed=0)
    assert person.act(obs["human_0"]).shape == (2,)
    robot_ckpt = write_toy(tmp_path / "robot.pt", GOAL)
    with pytest.raises(CheckpointMismatchError, match="policy for robot_0"):
        ToyPerson(GOAL, checkpoint=str(robot_ckpt))


def test_available_and_default_checkpoint(tmp_path, monkeypatch):
    assert ToyPolicy.available() == (False, "ToyPolicy ships no checkpoint (pass checkpoint=PATH)")
    with pytest.raises(CheckpointError, match="no shipped checkpoint"):
        ToyPolicy(GOAL)
    monkeypatch.setattr(ToyPolicy, "default_checkpoint", tmp_path / "toy_v1.pt")
    ok, why = ToyPolicy.available()
    assert not ok and why == f"no shipped checkpoint {tmp_path / 'toy_v1.pt'}"
    write_toy(tmp_path / "toy_v1.pt", GOAL)
    assert ToyPolicy.available() == (True, "")
    assert ToyPolicy(GOAL).checkpoint == tmp_path / "toy_v1.pt"


def test_threads_untouched_in_the_main_process():
    before = torch.get_num_threads()
    assert limit_worker_threads() is False
    assert torch.get_num_threads() == before


def _threads_in_worker(path):
    policy = ToyPolicy(GOAL, checkpoint=path)
    return policy.threads_limited, torch.get_num_threads()


def test_one_thread_in_a_worker(tmp_path):
    import concurrent.futures
    import multiprocessing

    path = str(write_toy(tmp_path / "toy.pt", GOAL))
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(_threads_in_worker, path).result(timeout=120) == (True, 1)


# -- hinn on the base class -----------------------------------------------------------
def _hinn_goals(policy, steps=8):
    config = policy.config
    env = FollowAheadEnv(config)
    human = ScriptedHuman(config)
    obs, _ = env.reset(seed=4)
    goals = []
    for _ in range(steps):
        action = policy.act(obs["robot_0"], env)
        goals.append(action)
        obs, *_ = env.step({"robot_0": action, "human_0": human(obs["human_0"])})
    return np.array(goals)


def test_hinn_shipped_and_copy(tmp_path):
    from fa_marl.hinn.model import DEFAULT_CHECKPOINT, HinnPredictor

    if not DEFAULT_CHECKPOINT.exists():
        pytest.skip("no shipped checkpoint in this checkout")
    shipped = make_policy("hinn", GOAL)
    info = shipped.describe()
    assert info["checkpoint_sha256"] == file_sha256(DEFAULT_CHECKPOINT)
    assert info["manifest"]["method"] == "hinn"
    assert type(shipped).available() == (True, "")
    copy = tmp_path / "mine.pt"
    shutil.copy(DEFAULT_CHECKPOINT, copy)
    shutil.copy(DEFAULT_CHECKPOINT.with_suffix(".json"), manifest_path(copy))
    mine = make_policy("hinn", GOAL, checkpoint=str(copy))
    assert mine.describe()["checkpoint"] == str(copy)
    goals = _hinn_goals(shipped)
    np.testing.assert_array_equal(goals, _hinn_goals(mine))
    # the same goals as the predictor loaded directly (the behaviour before the base class)
    direct = make_policy("hinn", GOAL, predictor=HinnPredictor.from_checkpoint(copy))
    np.testing.assert_array_equal(goals, _hinn_goals(direct))


def test_hinn_copy_with_a_flipped_byte(tmp_path):
    from fa_marl.hinn.model import DEFAULT_CHECKPOINT

    if not DEFAULT_CHECKPOINT.exists():
        pytest.skip("no shipped checkpoint in this checkout")
    copy = tmp_path / "mine.pt"
    data = bytearray(DEFAULT_CHECKPOINT.read_bytes())
    data[-100] ^= 0x01
    copy.write_bytes(bytes(data))
    shutil.copy(DEFAULT_CHECKPOINT.with_suffix(".json"), manifest_path(copy))
    with pytest.raises(ManifestError, match="does not match its manifest"):
        make_policy("hinn", GOAL, checkpoint=str(copy))


def test_hinn_missing_checkpoint_is_a_clear_error():
    from fa_marl.hinn.model import CheckpointError as HinnCheckpointError

    with pytest.raises(HinnCheckpointError, match=r"/nonexistent not found: train one"):
        make_policy("hinn", GOAL, checkpoint="/nonexistent")


def test_hinn_refuses_an_env_without_its_features():
    from fa_marl.hinn.model import DEFAULT_CHECKPOINT

    if not DEFAULT_CHECKPOINT.exists():
        pytest.skip("no shipped checkpoint in this checkout")
    with pytest.raises(CheckpointMismatchError, match=r"history_len >= 6 \(the env has 4\)"):
        make_policy("hinn", GOAL.replace(history_len=4))
