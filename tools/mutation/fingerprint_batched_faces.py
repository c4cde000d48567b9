"""A fingerprint (SHA-256) of the batched env faces' public behaviour: their specs, devices
and batch sizes, a 30-step TorchRL rollout's and a masked reset's keys, shapes, dtypes,
devices and value sums on both TorchRL faces, and the vector face's spaces, step outputs
and infos. A mutant whose fingerprint equals the original's changes nothing a user of the
faces can see (the triage of ``fa_marl/envs/batched_faces.py`` uses it):

    cd /tmp/fa-marl-mutation/envs.batched_faces/mutants
    PYTHONPATH=$PWD python /path/to/tools/mutation/fingerprint_batched_faces.py
    PYTHONPATH=$PWD MUTANT_UNDER_TEST=NAME python /path/to/tools/mutation/fingerprint_...py
"""

import hashlib

import numpy as np
import torch

from fa_marl.config import EnvConfig, ScenarioConfig
from fa_marl.envs.batched_faces import (
    BatchedMultiAgentTorchRLEnv,
    BatchedRobotTorchRLEnv,
    BatchedRobotVectorEnv,
)

SHORT = EnvConfig(max_steps=25, scenario=ScenarioConfig(n_moving_obstacles=1))
parts = []


def add(*xs):
    parts.append(repr(xs))


for face in (BatchedRobotTorchRLEnv, BatchedMultiAgentTorchRLEnv):
    env = face(SHORT, num_envs=2)
    add(face.__name__, env.device, env.batch_size)
    for spec_name in (
        "full_observation_spec",
        "full_action_spec",
        "full_reward_spec",
        "full_done_spec",
    ):
        add(spec_name, str(getattr(env, spec_name)))
    env.set_seed(1)
    torch.manual_seed(0)
    td = env.rollout(30, break_when_any_done=False)
    for key in sorted(td.keys(True, True), key=str):
        t = td[key]
        add(key, t.shape, t.dtype, t.device, t.float().sum().item())
    td2 = env.reset(td[..., -1]["next"].set("_reset", torch.tensor([[True], [False]])))
    for key in sorted(td2.keys(True, True), key=str):
        t = td2[key]
        add("reset", key, t.shape, t.dtype, t.device, t.float().sum().item())
    add("td device", td.device, td2.device)
venv = BatchedRobotVectorEnv(SHORT, num_envs=2)
obs, info = venv.reset(seed=2)
add(venv.single_action_space, venv.action_space, venv.observation_space)
rng = np.random.default_rng(0)
for _ in range(30):
    out = venv.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
    for x in out[:4]:
        add(np.asarray(x).dtype, np.asarray(x).shape, float(np.asarray(x, float).sum()))
    for k in sorted(out[4]):
        v = out[4][k]
        add(k, getattr(v, "dtype", None), str(v)[:200])
print(hashlib.sha256("\n".join(parts).encode()).hexdigest())
