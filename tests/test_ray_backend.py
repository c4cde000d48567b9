"""The Ray backend (``--backend ray``) against the local one, on a local Ray with 2 CPUs:
the same episodes, a worker killed mid-evaluation retried to the same results, and clear
errors when Ray is missing."""

import json
import os
import sys

import numpy as np
import pytest

from fa_marl.algos.policies import HeuristicPolicy
from fa_marl.common.ray_backend import BackendError, ray_map
from fa_marl.evaluation.runner import evaluate
from fa_marl.evaluation.suite import get_suite

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray():
    """One embedded Ray for the module (ray_map uses it and leaves it running)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    # The test module's own factories travel to the workers by value (it is not installed).
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


def _same_results(a, b):
    assert [r.spec for r in a] == [r.spec for r in b]
    for x, y in zip(a, b):
        assert x.metrics == y.metrics
        np.testing.assert_array_equal(x.robot_poses, y.robot_poses)
        np.testing.assert_array_equal(x.person_poses, y.person_poses)


def test_ray_evaluation_equals_local_evaluation_on_smoke(local_ray):
    suite = get_suite("smoke")
    local = evaluate("heuristic", suite, workers=1, progress=False)
    on_ray = evaluate("heuristic", suite, workers=2, progress=False, backend="ray")
    _same_results(local, on_ray)


def dying_once(config, marker: str, driver_pid: int):
    """The heuristic, except that the first worker to build it dies on the spot (the driver,
    which builds it once to check the arguments, never dies)."""
    if os.getpid() == driver_pid:
        return HeuristicPolicy(config)
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        return HeuristicPolicy(config)
    os._exit(1)  # a crash, not an exception: Ray must retry the task elsewhere


dying_once.action_mode = "goal"


def test_a_worker_that_dies_mid_evaluation_is_retried_to_the_same_results(local_ray, tmp_path):
    suite = get_suite("smoke")
    marker = tmp_path / "died"
    local = evaluate("heuristic", suite, workers=1, progress=False)
    on_ray = evaluate(
        dying_once,
        suite,
        workers=2,
        progress=False,
        backend="ray",
        policy_kwargs={"marker": str(marker), "driver_pid": os.getpid()},
    )
    assert marker.exists()  # a worker really died
    _same_results(local, on_ray)


def failing(job):
    raise ValueError(f"job {job} is bad")


def test_an_error_raised_by_a_job_reaches_the_caller_unretried(local_ray):
    with pytest.raises(ValueError, match="job 3 is bad"):
        ray_map(failing, [3])


def test_the_ray_backend_without_ray_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(BackendError, match=r"pip install \"fa-marl\[ray\]\""):
        ray_map(failing, [1])


def test_an_unknown_backend_is_refused_before_any_work():
    with pytest.raises(ValueError, match="backend must be one of"):
        evaluate("heuristic", get_suite("smoke"), progress=False, backend="dask")


def test_hinn_collection_on_ray_writes_the_local_collections_shards(local_ray, tmp_path):
    from fa_marl.hinn.dataset import CollectSettings, collect

    settings = CollectSettings(seed=3, shard_episodes=1)
    collect(tmp_path / "local", 600, workers=2, settings=settings, progress=False)
    collect(tmp_path / "ray", 600, workers=2, settings=settings, progress=False, backend="ray")
    # Which extra shard is already running when the prefix is complete depends on timing;
    # the merged dataset is the shortest prefix of shards that holds the samples.
    metadata = {
        name: json.loads((tmp_path / name / "metadata.json").read_text())
        for name in ("local", "ray")
    }
    assert metadata["local"]["counts"] == metadata["ray"]["counts"]
    assert metadata["local"]["split_episodes"] == metadata["ray"]["split_episodes"]
    used = metadata["local"]["counts"]["shards"]
    assert used >= 2
    for index in range(used):
        name = f"shard_{index:05d}.npz"
        a = np.load(tmp_path / "local" / "shards" / name)
        b = np.load(tmp_path / "ray" / "shards" / name)
        assert a.files == b.files
        for key in a.files:
            if key != "_cpu_s":  # the one field that is a timing, not data
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")


def test_world_model_candidates_on_ray_get_the_local_returns(local_ray):
    from fa_marl.algos.world_model import cmaes
    from fa_marl.algos.world_model.agent import to_payload
    from fa_marl.algos.world_model.controller import ControllerShape
    from fa_marl.algos.world_model.mdn_rnn import MDNRNN
    from fa_marl.algos.world_model.vae import VAE, lidar_slice
    from fa_marl.config import EnvConfig

    torch = pytest.importorskip("torch")
    config = EnvConfig(robot_action="goal", max_steps=30)
    lidar = lidar_slice(config)
    torch.manual_seed(0)
    vae = VAE(lidar.stop - lidar.start, 4, 16)
    m = MDNRNN(4 + lidar.start, 2, 8, 2)
    shape = ControllerShape(m.latent, 8)
    payload = to_payload("goal", vae, m, shape, torch.zeros(shape.size))
    solutions = np.random.default_rng(0).normal(0, 0.5, (3, shape.size))
    local = cmaes.real_fitness(config, payload, solutions, [4, 5], workers=1)
    on_ray = cmaes.real_fitness(config, payload, solutions, [4, 5], workers=2, backend="ray")
    np.testing.assert_array_equal(local[0], on_ray[0])
    assert local[1:] == on_ray[1:]
    assert np.unique(local[0]).size > 1  # the candidates really differ


def test_td3s_ray_collector_gathers_batched_frames_and_receives_new_weights(local_ray):
    """TorchRL's RayCollector on 2 remote collectors of 2 batched envs each: every batch
    holds frames_per_batch frames, and weights shipped after an update act remotely."""
    torch = pytest.importorskip("torch")
    from fa_marl.algos.td3 import factories as F
    from fa_marl.algos.td3.config import TD3Config
    from fa_marl.config import EnvConfig

    cfg = TD3Config(frames_per_batch=40, eval_interval=40)
    env_config = EnvConfig(robot_action="velocity", max_steps=15)
    actor, _, _ = F.make_agent(cfg, env_config)
    collector = F.make_ray_collector(
        cfg, env_config, actor, frames=160, num_collectors=2, envs_per_collector=2
    )
    try:
        collector.update_policy_weights_()  # the initial weights, as TorchRL asks
        batches = []
        for i, batch in enumerate(collector):
            batches.append(batch)
            if i == 0:
                with torch.no_grad():
                    for p in actor.parameters():
                        p.zero_()  # tanh(0) = 0: the actor now always says (0, 0)
                collector.update_policy_weights_()
    finally:
        collector.shutdown()
    assert sum(b.numel() for b in batches) == 160
    assert all(b.numel() == 40 for b in batches)
    assert batches[0]["action"].abs().sum() > 0  # the initial actor moved
    assert batches[-1]["action"].abs().sum() == 0  # the shipped zero weights acted remotely
    # episodes end (15 steps) and restart inside the collectors
    assert sum(int(b["next", "done"].sum()) for b in batches) >= 4


def test_td3_trains_on_ray_collectors_with_held_actions(local_ray, tmp_path):
    """``ray_collectors=2``: a short TD3 run (actions held 2 steps) collects on two remote
    collectors, counts their real env steps and learns from them."""
    torch = pytest.importorskip("torch")
    from fa_marl.algos.td3 import factories as F
    from fa_marl.algos.td3 import train as T
    from fa_marl.algos.td3.config import TD3Config

    cfg = TD3Config(
        hidden_sizes=(16, 16),
        buffer_size=1000,
        batch_size=16,
        frames=160,
        init_random_frames=40,
        eval_interval=160,
        frames_per_batch=20,
        eval_episodes=1,
        eval_overrides={"max_steps": 10},
        action_repeat=2,
        ray_collectors=2,
    )
    counters = T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert 160 - 4 <= counters["frames"] <= 160  # 80 decisions, a few cut by episode ends
    last = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["state"]
    buffer = F.make_replay_buffer(cfg)
    buffer.loads(tmp_path / last["replay"])
    assert len(buffer) == 80  # every decision stored
    assert int(buffer[:80][F.STEPS_KEY].sum()) == counters["frames"]
    assert counters["updates"] > 0  # it learned from the remote frames
