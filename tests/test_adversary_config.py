"""``AdversaryConfig`` bound by bound, messages in full; the robot it trains against built from
its name and checkpoint; dicts."""

from __future__ import annotations

import shutil

from fa_marl.algos.adversary.config import AdversaryConfig
from fa_marl.algos.checkpointed import SHIPPED_DIR
from tests.helpers import refused

SMALL = {"num_envs": 1, "frames_per_batch": 1, "minibatch_size": 1}


def test_the_evaluation_interval_is_a_positive_multiple_of_the_batch():
    assert AdversaryConfig(**SMALL, eval_interval=1).eval_interval == 1
    for bad in (0, -1):
        with refused(f"eval_interval ({bad}) must be a positive multiple of frames_per_batch (1)"):
            AdversaryConfig(**SMALL, eval_interval=bad)
    with refused("eval_interval (1000) must be a positive multiple of frames_per_batch (1600)"):
        AdversaryConfig(eval_interval=1000)


def test_discount_and_gae_lambda_on_their_edges():
    for gamma, lmbda in ((0.0, 0.0), (1.0, 1.0)):
        config = AdversaryConfig(gamma=gamma, lmbda=lmbda)
        assert (config.gamma, config.lmbda) == (gamma, lmbda)
    with refused("gamma and lmbda must lie in [0, 1], got gamma=-0.01, lmbda=0.95"):
        AdversaryConfig(gamma=-0.01)
    with refused("gamma and lmbda must lie in [0, 1], got gamma=0.99, lmbda=1.01"):
        AdversaryConfig(lmbda=1.01)


def test_layer_sizes_of_at_least_one():
    assert AdversaryConfig(hidden_sizes=(1, 1)).hidden_sizes == (1, 1)
    with refused("hidden_sizes must be positive, got (64, 0)"):
        AdversaryConfig(hidden_sizes=(64, 0))


def test_a_robot_checkpoint_needs_a_learned_robot():
    with refused("robot_checkpoint needs a learned robot (robot='heuristic')"):
        AdversaryConfig(robot_checkpoint="td3.pt")


def test_the_robot_is_built_from_its_name_and_checkpoint(tmp_path):
    copy = tmp_path / "mine.pt"
    shutil.copy(SHIPPED_DIR / "td3_goal_v2.pt", copy)
    shutil.copy(SHIPPED_DIR / "td3_goal_v2.json", tmp_path / "mine.json")
    robot = AdversaryConfig(robot="td3", robot_checkpoint=str(copy)).robot_policy()
    assert robot.checkpoint == copy
    shipped = AdversaryConfig(robot="td3").robot_policy()
    assert shipped.checkpoint == SHIPPED_DIR / "td3_goal_v2.pt"


def test_a_robot_that_cannot_act_for_many_envs_is_refused():
    with refused(
        "robot policy 'oracle' cannot act for N envs at once (no act_batch): use heuristic, td3 "
        "or td3-robust"
    ):
        AdversaryConfig(robot="oracle").robot_policy()


def test_dicts_back_and_forth():
    config = AdversaryConfig(hidden_sizes=(32, 16), seed=3)
    data = config.to_dict()
    assert data["hidden_sizes"] == [32, 16] and data["seed"] == 3
    assert data["train_overrides"] == config.train_overrides
    assert set(data) == set(AdversaryConfig.__dataclass_fields__)
