"""CheckpointedPolicy: loading, SHA-256 verification, env-fit checks, describe(), and the
``hinn`` policy on top of it (shipped checkpoint, a copy, a missing one)."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

from fa_marl.algos.checkpointed import (
    SHIPPED_DIR,
    CheckpointedPolicy,
    CheckpointError,
    CheckpointMismatchError,
    _plain,
    agent_layout,
    display_path,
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
from tests.helpers import exactly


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


def test_meaning_differences_are_recorded_and_warned_about_not_refused(tmp_path):
    import warnings

    path = write_toy(tmp_path / "toy.pt", GOAL)
    with pytest.warns(RuntimeWarning, match=r"lidar_range: trained 6\.0, now 8\.0"):
        policy = ToyPolicy(GOAL.replace(lidar_range=8.0), checkpoint=str(path))
    assert policy.describe()["env_differences"] == ["lidar_range"]
    with pytest.warns(RuntimeWarning, match=r"history_dt: trained 0\.1, now 0\.3"):
        ToyPolicy(GOAL.replace(history_dt=0.3), checkpoint=str(path))
    faster = GOAL.replace(robot=dataclasses.replace(GOAL.robot, max_speed=1.0))
    with pytest.warns(RuntimeWarning, match=r"robot\.max_speed: trained 0\.8, now 1\.0\)"):
        ToyPolicy(faster, checkpoint=str(path))  # the one limit that differs, by name
    person = write_toy(tmp_path / "person.pt", GOAL, agent="human_0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ToyPolicy(GOAL, checkpoint=str(path))  # the training env itself
        # human_0 has no pose history, goal or robot limits: nothing means something else
        ToyPerson(GOAL.replace(history_dt=0.3, goal_range=4.0), checkpoint=str(person))
    with pytest.warns(RuntimeWarning, match="guidance_spacing"):
        ToyPerson(GOAL.replace(guidance_spacing=2.0), checkpoint=str(person))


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


# -- the edges, messages in full ---------------------------------------------------------------


def edit_manifest(path, change):
    """Rewrite the checkpoint's manifest through ``change(dict)`` (the SHA-256 stays valid)."""
    mpath = manifest_path(path)
    data = json.loads(mpath.read_text())
    change(data)
    mpath.write_text(json.dumps(data))


def test_layout_records_by_hand():
    robot = layout_record(GOAL.replace(lidar_rays=32))
    assert robot["agent"] == "robot_0" and robot["action_mode"] == "goal"
    assert robot["lidar_rays"] == 32 and robot["history_len"] == 10
    assert robot["observation_size"] == 111 - 32  # 111 values with 64 rays (README)
    assert robot["observation_size"] == sum(size for _, size in robot["observation_fields"])
    assert set(robot) == {
        "agent", "observation_size", "observation_fields", "action_mode", "lidar_rays",
        "history_len",
    }  # fmt: skip
    person = layout_record(GOAL, "human_0")
    assert person["agent"] == "human_0" and person["action_mode"] == "velocity"
    assert person["guidance_waypoints"] == 5 and "history_len" not in person
    assert person["observation_size"] == 80  # README: human_0's 80 values
    with pytest.raises(
        ValueError, match=exactly("agent must be 'robot_0' or 'human_0', got 'dog'")
    ):
        agent_layout(GOAL, "dog")


def test_threads_limited_to_one_in_a_worker_in_process(monkeypatch):
    import fa_marl.algos.checkpointed as checkpointed

    before = torch.get_num_threads()
    monkeypatch.setattr(checkpointed, "in_worker_process", lambda: True)
    try:
        torch.set_num_threads(2)
        assert limit_worker_threads() is True and torch.get_num_threads() == 1
        assert limit_worker_threads() is True and torch.get_num_threads() == 1  # already one
    finally:
        torch.set_num_threads(before)


def test_display_path_is_relative_to_the_repository_when_inside_it(tmp_path):
    shipped = SHIPPED_DIR / "td3_goal_v2.pt"
    assert display_path(shipped) == "fa_marl/checkpoints/td3_goal_v2.pt"
    assert display_path(tmp_path / "x.pt") == str(tmp_path / "x.pt")


def test_an_unloaded_policy_has_no_checkpoint_and_no_manifest():
    policy = ToyPolicy.__new__(ToyPolicy)
    policy.init_unloaded(GOAL)
    assert policy.checkpoint is None and policy.checkpoint_sha256 is None
    assert policy.manifest is None and policy.threads_limited is False
    assert policy.env_differences() == []


def test_an_empty_checkpoint_argument_means_the_shipped_one(tmp_path, monkeypatch):
    monkeypatch.setattr(ToyPolicy, "default_checkpoint", tmp_path / "toy_v1.pt")
    write_toy(tmp_path / "toy_v1.pt", GOAL)
    assert ToyPolicy(GOAL, checkpoint="").checkpoint == tmp_path / "toy_v1.pt"
    monkeypatch.setattr(ToyPolicy, "default_checkpoint", None)
    message = (
        "ToyPolicy has no shipped checkpoint: pass checkpoint=PATH (--policy-arg checkpoint=PATH)"
    )
    with pytest.raises(CheckpointError, match=exactly(message)):
        ToyPolicy(GOAL, checkpoint="")


def test_not_found_messages_with_and_without_a_hint(tmp_path, monkeypatch):
    path = tmp_path / "none.pt"
    with pytest.raises(CheckpointError, match=exactly(f"checkpoint {path} not found")):
        ToyPolicy(GOAL, checkpoint=str(path))
    monkeypatch.setattr(ToyPolicy, "train_hint", "train one with `toy train`")
    with pytest.raises(
        CheckpointError, match=exactly(f"checkpoint {path} not found: train one with `toy train`")
    ):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_refusals_in_full(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL, method="td3")
    with pytest.raises(
        CheckpointMismatchError,
        match=exactly(
            f"checkpoint {path} was trained by method 'td3'; ToyPolicy loads 'toy' checkpoints"
        ),
    ):
        ToyPolicy(GOAL, checkpoint=str(path))
    manifest_path(path).unlink()
    with pytest.raises(
        ManifestError,
        match=exactly(
            f"manifest {manifest_path(path)} of checkpoint {path} does not exist: a checkpoint is "
            "loaded only with its manifest (fa_marl.common.manifest.write_manifest writes one)"
        ),
    ):
        ToyPolicy(GOAL, checkpoint=str(path))
    robot = write_toy(tmp_path / "robot.pt", GOAL)
    with pytest.raises(
        CheckpointMismatchError,
        match=exactly(f"checkpoint {robot} is a policy for robot_0, ToyPerson acts for human_0"),
    ):
        ToyPerson(GOAL, checkpoint=str(robot))


def test_an_unreadable_env_config_without_a_layout_is_a_manifest_error(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL, layout=False)
    edit_manifest(path, lambda m: m["env_config"].update(warp_drive=True))
    message = (
        f"manifest {manifest_path(path)} has an env_config this version cannot read: "
        "unknown EnvConfig fields: ['warp_drive']"
    )
    with pytest.raises(ManifestError, match=exactly(message)):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_a_persons_layout_is_derived_from_its_env_config(tmp_path):
    path = write_toy(tmp_path / "person.pt", GOAL, agent="human_0", layout=False)
    assert ToyPerson(GOAL, checkpoint=str(path)).checkpoint == path
    with pytest.raises(CheckpointMismatchError, match="expects a 80-value human_0 observation"):
        ToyPerson(GOAL.replace(lidar_rays=32), checkpoint=str(path))


def test_a_layout_record_without_its_agent_is_the_policys(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    edit_manifest(path, lambda m: m["layout"].pop("agent"))
    assert ToyPolicy(GOAL, checkpoint=str(path)).checkpoint == path


def test_fields_that_differ_at_the_same_size_are_refused(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)

    def rename_first(m):
        m["layout"]["observation_fields"][0][0] = "sonar"

    edit_manifest(path, rename_first)
    first, size = robot_layout(GOAL).fields[0].name, robot_layout(GOAL).fields[0].size
    message = (
        f"checkpoint {path} expects a 111-value robot_0 observation (lidar_rays=64, "
        f"history_len=10) but the env gives 111 (lidar_rays=64, history_len=10); fields differ: "
        f"sonar {size} vs {first} {size}"
    )
    with pytest.raises(CheckpointMismatchError, match=exactly(message)):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_a_missing_field_is_counted_in_the_refusal(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    fields = [[f.name, f.size] for f in robot_layout(GOAL).fields]

    def add_field(m):
        m["layout"]["observation_fields"] = fields + [["sonar", 4]]
        m["layout"]["observation_size"] = 115

    edit_manifest(path, add_field)
    message = (
        f"checkpoint {path} expects a 115-value robot_0 observation (lidar_rays=64, "
        f"history_len=10) but the env gives 111 (lidar_rays=64, history_len=10); fields differ: "
        f"{len(fields) + 1} fields vs {len(fields)}"
    )
    with pytest.raises(CheckpointMismatchError, match=exactly(message)):
        ToyPolicy(GOAL, checkpoint=str(path))


def test_two_differing_fields_are_listed_apart(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)  # 64 rays, history 10
    with pytest.raises(CheckpointMismatchError) as err:
        ToyPolicy(GOAL.replace(lidar_rays=32, history_len=6), checkpoint=str(path))
    text = str(err.value)
    assert "(lidar_rays=64, history_len=10) but the env gives" in text
    assert "(lidar_rays=32, history_len=6); fields differ: " in text
    differing = text.split("fields differ: ")[1].split("; ")
    assert len(differing) >= 2 and "lidar 64 vs lidar 32" in differing


def test_a_checkpoint_without_a_manifest_when_none_is_required(tmp_path):
    class Loose(ToyPolicy):
        require_manifest = False

    path = write_toy(tmp_path / "toy.pt", GOAL)
    manifest_path(path).unlink()
    policy = Loose(GOAL, checkpoint=str(path))
    assert policy.checkpoint_sha256 == file_sha256(path) and policy.threads_limited is False
    assert policy.describe() == {
        "checkpoint": str(path),
        "checkpoint_sha256": file_sha256(path),
        "manifest": None,
    }


def test_env_differences_without_a_recorded_env_config_and_in_nested_fields(tmp_path):
    path = write_toy(tmp_path / "toy.pt", GOAL)
    faster = GOAL.replace(robot=dataclasses.replace(GOAL.robot, max_speed=1.0))
    assert ToyPolicy(faster, checkpoint=str(path)).describe()["env_differences"] == ["robot"]
    policy = ToyPolicy(faster, checkpoint=str(path))
    policy.manifest = {"method": "toy"}  # read_manifest refuses this; a hand-set one lists none
    assert policy.env_differences() == [] and "env_differences" not in policy.describe()


def test_plain_turns_tuples_into_lists_at_any_depth():
    assert _plain({"a": (1, (2, 3)), "b": {"c": (4,)}, "d": 5}) == {
        "a": [1, [2, 3]],
        "b": {"c": [4]},
        "d": 5,
    }
