"""The adversary on TorchRL's multi-agent layout (``fa_marl.algos.adversary.marl``): the
reward transform scores each step as the single-group face does (itself checked against
single envs in ``test_adversary.py``), on the batched multi-agent env and on TorchRL's
``PettingZooWrapper``; MAPPO/IPPO iterations run end to end and move the person; the
checkpoint loads as the ``adversary`` person."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from fa_marl.algos.adversary.config import AdversaryConfig
from fa_marl.algos.adversary.env import AdversaryTorchRLEnv
from fa_marl.algos.adversary.marl import HUMAN, ROBOT, make_multi_agent_env, robot_module
from fa_marl.algos.adversary.policy import AdversaryPerson
from fa_marl.algos.adversary.reward import AdversaryReward
from fa_marl.algos.adversary.train import make_actor, train
from fa_marl.config import ConfigError, EnvConfig
from tests.helpers import ADVERSARY_TINY

CONFIG = EnvConfig(robot_action="goal", max_steps=25, terminate_on_lost=False)


def _scripted_rollout(env, actions, write):
    it = iter(actions)

    def policy(td):
        write(td, next(it))
        return td

    return env.rollout(len(actions), policy, break_when_any_done=False)


@pytest.mark.parametrize("face, n", [("multi", 3), ("pettingzoo", 1)])
def test_the_reward_transform_scores_each_step_as_the_single_group_face(face, n):
    """Same seeds, same person actions (episodes of 25 steps, restarted within the 40):
    the human group's reward equals the single face's adversarial reward, and the robot
    group's action is the heuristic's goal."""
    from fa_marl.algos.adversary.env import HeuristicRobot

    reward = AdversaryReward(progress_weight=0.5, turn_change_weight=0.3)
    steps = 40
    rng = np.random.default_rng(1)
    actions = torch.as_tensor(rng.uniform(-1, 1, (steps, n, 2)), dtype=torch.float32)
    single = AdversaryTorchRLEnv(CONFIG, num_envs=n, reward=reward)
    single.set_seed(7)

    def write_single(td, a):
        td["action"] = a

    expected = _scripted_rollout(single, actions, write_single)
    multi = make_multi_agent_env(CONFIG, n, reward, face)
    multi.set_seed(7)
    robot = robot_module(HeuristicRobot(CONFIG))

    def write_multi(td, a):
        td[HUMAN, "action"] = a.reshape(td[HUMAN, "observation"].shape[:-1] + (2,))
        robot(td)

    got = _scripted_rollout(multi, actions, write_multi)
    got_reward = got["next", HUMAN, "reward"].reshape(expected["next", "reward"].shape)
    assert expected["next", "done"].sum() >= n  # every env ended an episode and restarted
    torch.testing.assert_close(got_reward, expected["next", "reward"], atol=1e-5, rtol=0)
    goal = torch.as_tensor(HeuristicRobot(CONFIG).act_batch(np.zeros((1, 1))), dtype=torch.float32)
    assert torch.equal(got[ROBOT, "action"].reshape(-1, 2), goal.expand(steps * n, 2))
    unfinished = expected["next", "done"] & (expected["next", "info", "route_done"] == 0)[..., None]
    assert unfinished.any()  # the incomplete-route term was exercised


def test_the_multi_agent_env_passes_check_env_specs():
    from torchrl.envs.utils import check_env_specs

    check_env_specs(make_multi_agent_env(CONFIG, 2, AdversaryReward()), seed=0)


@pytest.mark.parametrize(
    "changes",
    [
        {"face": "multi"},
        {"face": "multi", "centralised_critic": False, "residual": False},
        {"face": "pettingzoo", "num_envs": 2},
    ],
    ids=["mappo-residual", "ippo", "pettingzoo"],
)
def test_multi_agent_ppo_iterations_move_the_person_and_its_checkpoint_loads(tmp_path, changes):
    cfg = AdversaryConfig(**{**ADVERSARY_TINY, **changes})
    counters = train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert counters["frames"] == 320 and counters["updates"] == 2 * 4 * 2
    rows = (tmp_path / "train.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert len(rows) == 3
    for row in rows[1:]:
        values = dict(zip(header, map(float, row.split(","))))
        assert np.isfinite(values["loss"]) and values["episodes_ended"] >= 0
        assert 0 <= values["robot_front_zone"] <= 1
    torch.manual_seed(cfg.seed)  # train draws the initial actor first after seeding
    initial = AdversaryPerson.from_actor(cfg.env_config(), make_actor(cfg, 80), cfg.residual)
    state = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["state"]
    trained = AdversaryPerson.from_payload(cfg.env_config(), state["actor"])
    observations = np.random.default_rng(0).uniform(-1, 1, (64, 80)).astype(np.float32)
    moved = np.abs(initial.act_batch(observations) - trained.act_batch(observations))
    assert moved.mean() > 1e-3  # 16 Adam steps move the person's mean action
    assert trained.describe()["residual"] == cfg.residual
    # the best checkpoint loads as the registered person policy
    best = AdversaryPerson(cfg.env_config(), checkpoint=tmp_path / "checkpoints" / "best.pt")
    assert best.act(observations[0]).shape == (2,)


def test_a_multi_agent_run_resumes_to_the_uninterrupted_result(tmp_path):
    cfg = AdversaryConfig(**{**ADVERSARY_TINY, "face": "multi"})
    train(cfg, tmp_path / "straight", progress=False, log=lambda _: None)
    train(cfg, tmp_path / "cut", progress=False, max_segments=1, log=lambda _: None)
    train(cfg, tmp_path / "cut", progress=False, log=lambda _: None)
    a, b = (
        torch.load(tmp_path / d / "checkpoints" / "last.pt", weights_only=False)["state"]["loss"]
        for d in ("straight", "cut")
    )
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_an_unknown_face_is_refused():
    with pytest.raises(ConfigError, match="face must be one of"):
        AdversaryConfig(face="vmas")


def test_the_robot_to_train_against_is_built_from_its_name_and_refused_when_unfit():
    from fa_marl.algos.adversary.env import HeuristicRobot
    from fa_marl.algos.td3.policy import TD3Policy

    assert isinstance(AdversaryConfig().robot_policy(), HeuristicRobot)
    td3 = AdversaryConfig(robot="td3").robot_policy()
    assert isinstance(td3, TD3Policy)
    observations = np.random.default_rng(2).uniform(-1, 1, (5, 111)).astype(np.float32)
    batch = td3.act_batch(observations, steps=np.zeros(5, int))  # 5 envs, all just reset
    for row, obs in zip(batch, observations):  # one call for N equals N calls
        td3.reset(seed=0)
        np.testing.assert_allclose(row, td3.act(obs), atol=1e-5)  # float32 batched matmul
    with pytest.raises(ConfigError, match="cannot act for N envs at once"):
        AdversaryConfig(robot="oracle").robot_policy()
    with pytest.raises(ConfigError, match="robot policy 'idle'.*'velocity'"):
        AdversaryConfig(robot="idle").robot_policy()
    with pytest.raises(ConfigError, match="unknown robot policy 'nobody'"):
        AdversaryConfig(robot="nobody").robot_policy()
    with pytest.raises(ConfigError, match="robot_checkpoint needs a learned robot"):
        AdversaryConfig(robot_checkpoint="x.pt")


def test_a_person_trains_against_a_learned_robot_on_the_multi_agent_face(tmp_path):
    """Round 2 of the alternation: the robot group acts as the TD3 policy does."""
    from fa_marl.algos.adversary.train import make_pieces

    cfg = AdversaryConfig(**{**ADVERSARY_TINY, "face": "multi", "robot": "td3", "frames": 160})
    pieces = make_pieces(cfg, cfg.env_config())
    pieces.env.set_seed(3)
    td = pieces.policy(pieces.env.reset())
    expected = cfg.robot_policy().act_batch(
        td[ROBOT, "observation"].reshape(4, -1).numpy(), steps=np.zeros(4, int)
    )
    np.testing.assert_allclose(td[ROBOT, "action"].reshape(4, 2).numpy(), expected, atol=1e-5)
    counters = train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert counters["frames"] == 160
    rows = (tmp_path / "eval.csv").read_text().splitlines()
    assert len(rows) == 3  # frames 0 and 160, against the td3 robot


@pytest.mark.parametrize(
    "name, robot, face",
    [
        ("adversary", "heuristic", None),
        ("adversary-r2", "td3", "multi"),
        ("adversary-r3", "td3-robust", "multi"),
    ],
)
def test_the_shipped_people_load_by_name_and_record_whom_they_were_trained_against(
    name, robot, face
):
    from fa_marl.algos.people import make_person

    person = make_person(name, EnvConfig(robot_action="goal"))
    manifest = person.describe()
    assert manifest["residual"] is True
    record = json.loads(Path(manifest["checkpoint"]).with_suffix(".json").read_text())
    assert record["method"] == "adversary"
    assert record["train_config"].get("robot", "heuristic") == robot
    assert record["train_config"].get("face", "single") == (face or "single")
    action = person.act(np.zeros(80, np.float32))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_the_cli_refuses_bad_reward_weights_and_faces(tmp_path, capsys):
    from fa_marl.cli import main

    out = str(tmp_path / "run")
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "adversary", "--out", out, "--reward", "progress_weight"])
    assert exit_info.value.code == 2
    assert "expected NAME=VALUE" in capsys.readouterr().err
    assert main(["train", "adversary", "--out", out, "--reward", "no_such_weight=1"]) == 2
    assert "no_such_weight" in capsys.readouterr().err
    assert main(["train", "adversary", "--out", out, "--reward", "progress_weight=-1"]) == 2
    assert "progress_weight" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "adversary", "--out", out, "--face", "vmas"])
    assert main(["train", "adversary", "--out", out, "--robot", "oracle"]) == 2
    assert "cannot act for N envs at once" in capsys.readouterr().err
    missing = str(tmp_path / "missing.pt")
    assert (
        main(["train", "adversary", "--out", out, "--robot", "td3", "--robot-checkpoint", missing])
        == 1
    )
    assert "missing.pt" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # refused before the run folder was made
