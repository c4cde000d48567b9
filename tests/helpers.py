"""Episode runners, message matchers and small configs shared by several test modules."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import HUMAN_AGENT, ROBOT_AGENT, FollowAheadEnv, ScriptedHuman

#: a small, fast TD3 run: tiny nets, short evaluation episodes (the first smoke episode only)
TD3_TINY = dict(
    hidden_sizes=(32, 32),
    buffer_size=1000,
    batch_size=32,
    frames=400,
    init_random_frames=100,
    eval_interval=200,
    frames_per_batch=50,
    eval_episodes=1,
    eval_overrides={"max_steps": 20},
)


@pytest.fixture(autouse=True)
def one_thread():
    """torch on one intra-op thread for every test of a module that imports this fixture
    (``from tests.helpers import one_thread  # noqa: F401``; autouse only there)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def exactly(message: str) -> str:
    """A ``match=`` pattern for the whole of ``message``, taken literally."""
    return f"^{re.escape(message)}$"


def refused(message: str):
    """``pytest.raises`` for a ``ConfigError`` whose whole message is ``message``."""
    return pytest.raises(ConfigError, match=exactly(message))


def run_episode(config: EnvConfig, seed: int, robot_actions: np.ndarray, scripted: bool = True):
    """Poses (T, 2, 3), rewards (T,) and infos of one episode driven by fixed robot actions."""
    env = FollowAheadEnv(config)
    human = ScriptedHuman(config)
    observations, _ = env.reset(seed=seed)
    poses, rewards, infos = [], [], []
    for action in robot_actions:
        human_action = human(observations[HUMAN_AGENT]) if scripted else np.zeros(2)
        observations, reward, _, _, info = env.step(
            {ROBOT_AGENT: action, HUMAN_AGENT: human_action}
        )
        poses.append(env.world.poses())
        rewards.append(reward[ROBOT_AGENT])
        infos.append(info[ROBOT_AGENT])
        if not env.agents:
            break
    return np.array(poses), np.array(rewards), infos


#: a tiny adversary run (``AdversaryConfig(**ADVERSARY_TINY)``): two PPO iterations of 160
#: frames on 4 envs, short episodes, one short evaluation episode
ADVERSARY_TINY = dict(
    frames=320,
    num_envs=4,
    frames_per_batch=160,
    minibatch_size=80,
    eval_interval=160,
    eval_episodes=1,
    eval_overrides={"max_steps": 30, "terminate_on_lost": False},
    hidden_sizes=(16, 16),
    train_overrides={"max_steps": 40, "terminate_on_lost": False},
)
