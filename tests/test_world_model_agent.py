"""The World Model's agent and payload on small hand-built parts: the agent's own payload, C's
box and float32 parameters through a payload, every misfit of the parts named in one
message, a corrupt run checkpoint named as the World Model's."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from fa_marl.algos.world_model.agent import (
    WorldModelAgent,
    WorldModelMismatchError,
    load_run_parts,
    parts_from_payload,
    to_payload,
)
from fa_marl.algos.world_model.controller import ControllerShape
from fa_marl.algos.world_model.mdn_rnn import MDNRNN
from fa_marl.algos.world_model.vae import VAE, lidar_slice
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import EnvConfig

CONFIG = EnvConfig(robot_action="goal")
LIDAR = lidar_slice(CONFIG)
RAYS, RELATIVE = LIDAR.stop - LIDAR.start, LIDAR.start
BOX = ([-0.2, -0.5], [0.8, 0.5])


def parts(box=None, seed=0):
    torch.manual_seed(seed)
    vae = VAE(RAYS, 4, 16)
    m = MDNRNN(4 + RELATIVE, 2, 8, 2)
    shape = ControllerShape(m.latent, 8, box=box)
    params = torch.randn(shape.size)
    return vae, m, shape, params


def observation(seed=0):
    return np.random.default_rng(seed).uniform(0, 1, LIDAR.stop).astype(np.float32)


def test_the_agents_own_payload_holds_its_mode_and_parts():
    vae, m, shape, params = parts(box=BOX)
    agent = WorldModelAgent(CONFIG, vae, m, shape, params)
    assert agent.config is CONFIG
    payload = agent.to_payload("velocity")
    assert payload["mode"] == "velocity" and payload["format"] == "fa_marl.world_model/1"
    assert payload["controller"]["box"] == [BOX[0], BOX[1]]
    rebuilt = WorldModelAgent(CONFIG, *parts_from_payload(payload))
    obs = observation()
    np.testing.assert_array_equal(
        rebuilt.act(obs), WorldModelAgent(CONFIG, vae, m, shape, params).act(obs)
    )


def test_c_keeps_its_box_through_a_payload_and_files_without_one_have_none():
    vae, m, shape, params = parts(box=BOX)
    _, _, loaded, _ = parts_from_payload(to_payload("goal", vae, m, shape, params))
    assert loaded.box == BOX
    old = to_payload("goal", *parts())
    del old["controller"]["box"]  # written before C had a box
    assert parts_from_payload(old)[2].box is None


def test_parameters_are_float32_whatever_they_are_given_as():
    vae, m, shape, params = parts()
    as_double = params.double().numpy()
    payload = to_payload("goal", vae, m, shape, as_double)
    assert payload["controller"]["params"].dtype == torch.float32
    payload["controller"]["params"] = torch.as_tensor(as_double)  # a float64 file
    assert parts_from_payload(payload)[3].dtype == torch.float32
    agent = WorldModelAgent(CONFIG, vae, m, shape, as_double)
    assert agent.params.dtype == torch.float32
    reference = WorldModelAgent(CONFIG, vae, m, shape, params)
    np.testing.assert_array_equal(agent.act(observation()), reference.act(observation()))


def test_every_misfit_of_the_parts_is_named_in_one_message():
    other = EnvConfig(robot_action="goal", lidar_rays=32)
    vae = VAE(RAYS, 4, 16)  # reads 64 rays; the env has 32
    m = MDNRNN(7 + RELATIVE, 3, 8, 2)  # models 7 + relative values, reads 3 actions
    shape = ControllerShape(5, 16, actions=2)  # reads a 5-value z and a 16-unit h
    relative = lidar_slice(other).start
    message = (
        "World Model parts do not belong together: V reads 64 lidar rays, the env has 32; "
        f"V's latent (4) plus the relative state ({relative}) is {4 + relative} values, M "
        f"models {7 + RELATIVE}; C reads a 5-value z, M models {7 + RELATIVE}; C reads a "
        f"16-unit h, M's LSTM has 8; C outputs 2 actions, M reads 3; C has 3 parameters, its "
        f"shape needs {shape.size}"
    )
    with pytest.raises(WorldModelMismatchError, match=f"^{re.escape(message)}$"):
        WorldModelAgent(other, vae, m, shape, torch.zeros(3))


def test_a_corrupt_run_checkpoint_is_named_as_the_world_models(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "best.pt").write_bytes(b"not a torch file")
    with pytest.raises(
        CheckpointError, match=r"^World Model checkpoint .*best\.pt is corrupt: it cannot be read"
    ):
        load_run_parts(tmp_path)
