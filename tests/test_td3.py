"""TD3 on TorchRL: the pieces are TorchRL's, a short run learns, resume equals an
uninterrupted run, bad checkpoints and NaN losses stop with clear messages."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from fa_marl.algos.checkpointed import CheckpointMismatchError
from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3 import train as T
from fa_marl.algos.td3.config import TD3Config
from fa_marl.algos.td3.policy import TD3Policy, TD3VelocityPolicy
from fa_marl.common.files import file_sha256
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import robot_env
from fa_marl.training import RunConfigMismatch
from tests.helpers import TD3_TINY, one_thread  # noqa: F401 (autouse fixture)

TINY = TD3_TINY


def test_pieces_are_torchrls():
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.modules import AdditiveGaussianModule, TanhModule, ValueOperator
    from torchrl.objectives import SoftUpdate, TD3Loss

    cfg = TD3Config(**TINY)
    env_config = cfg.env_config()
    # the training module builds its pieces through these very factories
    assert T.F is F
    actor, qvalue, explore = F.make_agent(cfg, env_config)
    assert isinstance(actor, TensorDictSequential)
    assert isinstance(actor[0], TensorDictModule) and isinstance(actor[1], TanhModule)
    assert isinstance(qvalue, ValueOperator)
    assert isinstance(explore[1], AdditiveGaussianModule)
    loss, updater = F.make_loss(cfg, actor, qvalue, env_config)
    assert isinstance(loss, TD3Loss) and isinstance(updater, SoftUpdate)
    assert loss.num_qvalue_nets == 2 and loss.delay_actor and loss.delay_qvalue
    assert (loss.policy_noise, loss.noise_clip) == (cfg.policy_noise, cfg.noise_clip)
    assert updater.eps == pytest.approx(1 - cfg.tau)
    buffer = F.make_replay_buffer(cfg)
    assert isinstance(buffer, TensorDictReplayBuffer)
    assert isinstance(buffer._storage, LazyTensorStorage)
    env = F.make_env(env_config)
    collector = F.make_collector(cfg, env, explore, 50)
    assert isinstance(collector, Collector)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["action"].shape == (50, 2) and batch["observation"].shape[-1] == 111
    assert set(batch.select(*F.STORED_KEYS).keys(True, True)) == set(F.STORED_KEYS)


def test_lean_actor_loss_is_td3losss_own():
    """The actor loss that skips the second critic gives TorchRL's ``TD3Loss.actor_loss``
    value and actor gradients exactly (it only drops a critic pass that loss ignores), and
    leaves the critics without gradients (they are detached in both)."""
    from torchrl.objectives import TD3Loss

    cfg = TD3Config(**TINY)
    env_config = cfg.env_config()
    torch.manual_seed(3)
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, _ = F.make_loss(cfg, actor, qvalue, env_config)
    # the two critics differ, so reading the wrong one would show
    q1, q2 = (loss.qvalue_network_params[i].flatten_keys() for i in (0, 1))
    assert not all(torch.equal(value, q2[key]) for key, value in q1.items())
    g = torch.Generator().manual_seed(0)
    batch = TensorDict({"observation": torch.randn(64, 111, generator=g)}, [64])
    params = _grad_params(loss, "actor")

    def loss_and_grads(actor_loss):
        for p in params:
            p.grad = None
        value, meta = actor_loss(loss, batch)
        value.backward()
        return value.detach(), [p.grad.clone() for p in params], meta

    ours, our_grads, our_meta = loss_and_grads(F.LeanTD3Loss.actor_loss)
    theirs, their_grads, their_meta = loss_and_grads(TD3Loss.actor_loss)
    assert torch.equal(ours, theirs)
    # TD3Loss logs both critics' values at the actor's action ([2, B]); ours Q1's ([B])
    assert torch.equal(
        our_meta["state_action_value_actor"], their_meta["state_action_value_actor"][0]
    )
    assert all(torch.equal(a, b) for a, b in zip(our_grads, their_grads))
    assert all(p.grad is None for p in loss.qvalue_network_params.flatten_keys().values())
    # and the value is minus the mean of the first critic at the actor's action
    with torch.no_grad():
        action = actor(batch.clone())["action"]
        with loss.qvalue_network_params[0].to_module(qvalue):
            q = qvalue(batch.clone().set("action", action))["state_action_value"]
    assert ours == pytest.approx(-q.mean().item(), rel=1e-6)


def _replay_batch(n: int, human: bool = False) -> TensorDict:
    """``n`` transitions as the replay holds them: random observations, actions in the box
    [-1, 1], held 1-5 steps, 30% of them done, half of those terminated; ``human``: with
    human_0's observations (80 values) at both ends."""
    g = torch.Generator().manual_seed(0)
    done = torch.rand(n, 1, generator=g) < 0.3
    batch = TensorDict(
        {
            "observation": torch.randn(n, 111, generator=g),
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            F.STEPS_KEY: torch.randint(1, 6, (n, 1), generator=g),
            "next": {
                "observation": torch.randn(n, 111, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "done": done,
                "terminated": done & (torch.rand(n, 1, generator=g) < 0.5),
            },
        },
        [n],
    )
    if human:
        batch["human_observation"] = torch.randn(n, 80, generator=g)
        batch["next", "human_observation"] = torch.randn(n, 80, generator=g)
    return batch


def _boxed_loss_with_moved_targets(**changes):
    """(config, actor, critic, loss) in goal mode with a goal box and held actions, seeded,
    the target networks moved off the online ones (a target read as the online network, or
    the other way round, would show)."""
    box = {"goal_box": (-1.0, 4.0, -2.5, 2.5), "action_repeat": 5, "eval_interval": 250}
    cfg = TD3Config(**{**TINY, **box, **changes})
    env_config = cfg.env_config()
    torch.manual_seed(3)
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, _ = F.make_loss(cfg, actor, qvalue, env_config)
    with torch.no_grad():
        for p in loss.target_qvalue_network_params.flatten_keys().values():
            p.add_(0.1 * torch.randn_like(p))
        for p in loss.target_actor_network_params.flatten_keys().values():
            p.add_(0.1 * torch.randn_like(p))
    return cfg, actor, qvalue, loss


def test_lean_critic_loss_is_td3losss_own():
    """The critic loss on plain tensors gives TorchRL's ``TD3Loss.value_loss`` value, critic
    gradients and TD errors (the same noise from the same seed), on a batch that separates
    every input it could misread: episodes done but not terminated (a truncation must
    still bootstrap) and terminated ones, actions held for 1-5 steps (``gamma ** steps``),
    a goal box, so that the clamp of the smoothed target action is not [-1, 1], and target
    networks that differ from the critics."""
    from torchrl.objectives import TD3Loss

    _, _, _, loss = _boxed_loss_with_moved_targets()
    n = 64
    batch = _replay_batch(n)
    assert batch["next", "done"].any() and batch["next", "terminated"].any()
    assert (batch["next", "done"] & ~batch["next", "terminated"]).any()
    params = list(loss.qvalue_network_params.flatten_keys().values())

    def loss_and_grads(value_loss):
        for p in params:
            p.grad = None
        torch.manual_seed(11)
        value, meta = value_loss(loss, batch.clone())
        value.backward()
        return value.detach(), [p.grad.clone() for p in params], meta["td_error"]

    ours, our_grads, our_td = loss_and_grads(F.LeanTD3Loss.value_loss)
    theirs, their_grads, their_td = loss_and_grads(TD3Loss.value_loss)
    assert ours.item() == pytest.approx(theirs.item(), rel=1e-6)
    for a, b in zip(our_grads, their_grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(our_td, their_td, rtol=1e-5, atol=1e-7)
    assert our_td.shape == (2, n)  # one row per critic, as TD3Loss.forward expects


def test_the_asymmetric_critics_losses_by_hand():
    """``critic_sees_person``: the critics read human_0's observation, the actor does not.
    TorchRL's ``TD3Loss`` (0.15) hands a critic only the actor's inputs and action, so it
    cannot run this critic (``make_loss`` refuses it); the losses are checked against
    Fujimoto et al.'s formulas written out here instead: actor loss -Q1(o, h, pi(o)), critic
    loss sum_i mean((Q_i(o, h, a) - y)^2), y = r + gamma^steps (1 - terminated) min_j
    Q'_j(o', h', clamp(pi'(o') + clip(noise))). Human_0's observation differs between the
    two ends of each transition, so a critic reading the wrong end, or none, would show."""
    from torchrl.objectives import TD3Loss

    cfg, actor, qvalue, loss = _boxed_loss_with_moved_targets(critic_sees_person=True)
    env_config = cfg.env_config()
    batch = _replay_batch(64, human=True)
    obs, human, action = batch["observation"], batch["human_observation"], batch["action"]
    mlp = qvalue.module
    assert mlp[0].in_features == 111 + 80 + 2

    def pi(params, observation):
        with params.to_module(actor):
            return actor(TensorDict({"observation": observation}, observation.shape[:1]))["action"]

    def q(params, *inputs):
        with params.to_module(qvalue):
            return mlp(torch.cat(inputs, -1))

    # the actor: the same action whatever human_0 sees; the critic: another value
    with torch.no_grad():
        a = pi(loss.actor_network_params, obs)
        other = batch.clone().set("human_observation", human + 1.0)
        assert torch.equal(actor(other.clone())["action"], actor(batch.clone())["action"])
        q_here = q(loss.qvalue_network_params[0], obs, human, a)
        assert not torch.allclose(q_here, q(loss.qvalue_network_params[0], obs, human + 1, a))
    value, _ = loss.actor_loss(batch.clone())
    assert value.item() == pytest.approx(-q_here.mean().item(), rel=1e-5)

    torch.manual_seed(11)
    ours, _ = loss.value_loss(batch.clone())
    torch.manual_seed(11)  # the same noise, drawn first as the loss draws it
    noise = (torch.randn_like(action) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
    box = F.action_spec(env_config, cfg.goal_box).space  # the goal box, not [-1, 1]
    nxt = batch["next"]
    with torch.no_grad():
        next_a = pi(loss.target_actor_network_params, nxt["observation"]) + noise
        next_a = torch.max(torch.min(next_a, box.high), box.low)
        next_q = torch.min(
            *(
                q(p, nxt["observation"], nxt["human_observation"], next_a)
                for p in loss.target_qvalue_network_params.unbind(0)
            )
        )
        discount = cfg.gamma ** batch[F.STEPS_KEY].float()
        y = nxt["reward"] + discount * (1 - nxt["terminated"].float()) * next_q
        expected = sum(
            (q(p, obs, human, action) - y).pow(2).mean()
            for p in loss.qvalue_network_params.unbind(0)
        )
    assert ours.item() == pytest.approx(expected.item(), rel=1e-5)
    with pytest.raises(ValueError, match="critic_sees_person"):
        F.make_loss(cfg, actor, qvalue, env_config, loss_class=TD3Loss)


def test_bfloat16_matmuls_give_float32s_losses_within_rounding():
    """``matmul_dtype="bfloat16"``: the hidden layers really run in bfloat16 (their outputs
    are bfloat16) while the critics' output layer, the losses and the gradients are float32,
    and the critic and actor losses and gradients are float32's within bfloat16's rounding
    (not equal to them: the products are not float32's)."""
    cfg = TD3Config(**{**TINY, "hidden_sizes": (256, 256)})
    env_config = cfg.env_config()
    torch.manual_seed(3)
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, _ = F.make_loss(cfg, actor, qvalue, env_config)
    half, _ = F.make_loss(cfg.replace(matmul_dtype="bfloat16"), actor, qvalue, env_config)
    half.load_state_dict(loss.state_dict())  # the same weights, targets included
    assert half.half_precision and not loss.half_precision
    batch = _replay_batch(256)
    dtypes = {}
    critic = qvalue.module

    def record(name):
        def hook(module, inputs, output) -> None:
            dtypes.setdefault(name, output.dtype)

        return hook

    hooks = [critic[0].register_forward_hook(record("hidden"))]
    hooks.append(critic[-1].register_forward_hook(record("head")))

    def loss_and_grads(lean, part, params):
        for p in params:
            p.grad = None
        torch.manual_seed(11)  # the same target-policy noise
        value, _ = getattr(lean, part)(batch.clone())
        value.backward()
        return value.detach(), [p.grad.clone() for p in params]

    for part, owner in (("value_loss", "qvalue"), ("actor_loss", "actor")):
        full = loss_and_grads(loss, part, _grad_params(loss, owner))
        dtypes.clear()
        low = loss_and_grads(half, part, _grad_params(half, owner))
        assert dtypes == {"hidden": torch.bfloat16, "head": torch.float32}, part
        assert low[0].dtype == torch.float32
        assert low[0].item() != full[0].item()
        assert low[0].item() == pytest.approx(full[0].item(), rel=0.01), part
        for a, b in zip(low[1], full[1], strict=True):
            assert a.dtype == torch.float32
            cosine = torch.nn.functional.cosine_similarity(a.flatten(), b.flatten(), dim=0)
            assert cosine > 0.99, (part, cosine.item())
    for hook in hooks:
        hook.remove()


def test_bfloat16_on_a_cpu_without_it_warns_that_it_is_emulated(monkeypatch):
    cfg = TD3Config(**{**TINY, "matmul_dtype": "bfloat16"})
    actor, qvalue, _ = F.make_agent(cfg, cfg.env_config())
    monkeypatch.setattr(F, "native_bfloat16", lambda: False)
    with pytest.warns(UserWarning, match="emulated and slower"):
        F.make_loss(cfg, actor, qvalue, cfg.env_config())
    with pytest.raises(ConfigError, match="matmul_dtype must be one of"):
        TD3Config(matmul_dtype="float16")


def _grad_params(loss, owner: str) -> list[torch.Tensor]:
    params = getattr(loss, f"{owner}_network_params").flatten_keys().values()
    return [p for p in params if p.requires_grad]


def test_bench_pairs_the_loops_within_rounds():
    """The bench's figures: a rate is the median over rounds, a ratio the median over rounds of
    the two loops' times in the same round. Hand-built rounds where the machine slows down
    2x in round 2 and 3x in round 4 for both loops, and the loop is 1.2x the reference in
    every round but round 3, where a fast spell hit the loop alone (both took 0.9): the
    paired median is 1.2, where the ratio of the two loops' best rounds (the old figure)
    would be 1.0."""
    from fa_marl.algos.td3.bench import paired_medians

    reference = [1.0, 2.0, 0.9, 3.0, 1.0]
    ours = [1.2, 2.4, 0.9, 3.6, 1.2]
    out = paired_medians({"torch": reference, "ours": ours}, "torch")
    assert out["torch"] == (pytest.approx(1.0), pytest.approx(1.0))
    rate, ratio = out["ours"]
    assert ratio == pytest.approx(1.2)
    assert rate == pytest.approx(1 / 1.2)  # the median of 1/t: 1/1.2 (rounds 1 and 5)


def test_held_actions_store_their_real_steps():
    """With actions held (``action_repeat`` > 1, from 2 on) the replay keeps each
    transition's real env steps, and those are the env's step counter at the transition's
    end minus at its start (hand-built: 0 -> 5, 5 -> 10, 10 -> 12 at an episode end, a reset
    to 0 -> 3)."""
    assert F.STEPS_KEY not in F.stored_keys(TD3Config(action_repeat=1))
    assert F.STEPS_KEY in F.stored_keys(TD3Config(action_repeat=2))
    batch = TensorDict(
        {
            "info": {"step": torch.tensor([[0.0], [5.0], [10.0], [0.0]])},
            "next": {"info": {"step": torch.tensor([[5.0], [10.0], [12.0], [3.0]])}},
        },
        [4],
    )
    assert F.real_steps(batch).squeeze(-1).tolist() == [5, 5, 2, 3]


def test_the_loss_takes_the_configs_settings():
    """Target-policy smoothing uses the config's noise std and clip and the TD target its
    gamma, not TorchRL's defaults (0.2, 0.5, 0.99); the critics regress with the squared
    error (Fujimoto et al.; TorchRL's default is smooth L1); without a goal box the smoothed
    target action is clamped to the env's own action space."""
    cfg = TD3Config(**TINY, policy_noise=0.1, noise_clip=0.3, gamma=0.9)
    env_config = cfg.env_config()
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, _ = F.make_loss(cfg, actor, qvalue, env_config)
    assert (loss.policy_noise, loss.noise_clip) == (0.1, 0.3)
    assert loss.value_estimator.gamma == pytest.approx(0.9)
    assert loss.loss_function == "l2"
    space = robot_env(env_config).action_space
    assert loss.min_action.tolist() == space.low.tolist()
    assert loss.max_action.tolist() == space.high.tolist()


def test_config_is_checked_and_round_trips():
    cfg = TD3Config(mode="velocity", hidden_sizes=(64, 64))
    assert TD3Config.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert cfg.env_config().robot_action == "velocity"
    assert cfg.env_config().scenario.n_obstacles == (0, 12)
    with pytest.raises(ConfigError, match="mode"):
        TD3Config(mode="wheels")
    with pytest.raises(ConfigError, match="multiple of frames_per_batch"):
        TD3Config(eval_interval=150, frames_per_batch=100)
    with pytest.raises(ConfigError, match="unknown"):
        TD3Config(train_overrides={"scenario.no_such_field": 1})
    with pytest.raises(ConfigError, match="final score"):
        TD3Config(eval_suite="v1")
    assert TD3Config(eval_suite="v1@seed1000").eval_suite == "v1@seed1000"


def _tensors(run_dir):
    """The networks of a run's last checkpoint (online and target) and its best actor."""
    last = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)["state"]["loss"]
    best = torch.load(run_dir / "checkpoints" / "best.pt", weights_only=True)["actor"]
    return {**dict(last.items()), **{f"best.{k}": v for k, v in best.items()}}


def _kept_exports(run_dir):
    """``keep_evaluated``'s files: step -> (actor tensors, manifest)."""
    kept = {}
    for path in sorted((run_dir / "checkpoints").glob("step_*.pt")):
        manifest = json.loads(path.with_suffix(".json").read_text())
        kept[int(path.stem.split("_")[1])] = (
            torch.load(path, weights_only=True)["actor"],
            manifest,
        )
    return kept


def test_resume_equals_uninterrupted(tmp_path):
    cfg = TD3Config(**TINY, keep_evaluated=True)
    T.train(cfg, tmp_path / "straight", progress=False, log=lambda _: None)
    T.train(cfg, tmp_path / "cut", progress=False, max_segments=1, log=lambda _: None)
    first = json.loads((tmp_path / "cut" / "checkpoints" / "last.json").read_text())
    assert first["env_steps"] == 200
    state = T.train(cfg, tmp_path / "cut", progress=False, log=lambda _: None)
    assert state["frames"] == 400 and state["segment"] == 2
    a, b = _tensors(tmp_path / "straight"), _tensors(tmp_path / "cut")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    for name in ("eval.csv", "eval_episodes.csv", "train_episodes.csv"):
        straight = (tmp_path / "straight" / name).read_text()
        cut = (tmp_path / "cut" / name).read_text()
        if name == "eval.csv":  # wall time differs
            straight, cut = (_drop_column(t, "wall_time_s") for t in (straight, cut))
        assert straight == cut, name
    # keep_evaluated: one export per evaluation (frames 0, 200, 400), the same in both runs;
    # the best of them is best.pt, each manifest carries its evaluation's return
    kept, kept_cut = _kept_exports(tmp_path / "straight"), _kept_exports(tmp_path / "cut")
    assert sorted(kept) == sorted(kept_cut) == [0, 200, 400]
    with open(tmp_path / "straight" / "eval.csv") as f:
        returns = {int(row["frames"]): float(row["return"]) for row in csv.DictReader(f)}
    best = json.loads((tmp_path / "straight" / "checkpoints" / "best.json").read_text())
    for step, (actor, manifest) in kept.items():
        assert manifest["evaluation"]["return"] == pytest.approx(returns[step])
        assert all(torch.equal(actor[k], kept_cut[step][0][k]) for k in actor)
    assert not all(torch.equal(kept[0][0][k], kept[400][0][k]) for k in kept[0][0])
    # the last kept actor is the actor of the last training state, not another export
    loss_state = torch.load(tmp_path / "straight" / "checkpoints" / "last.pt", weights_only=False)[
        "state"
    ]["loss"]
    assert all(
        torch.equal(v, loss_state[f"actor_network_params.{k}"]) for k, v in kept[400][0].items()
    )
    best_actor = torch.load(tmp_path / "straight" / "checkpoints" / "best.pt")["actor"]
    assert all(torch.equal(best_actor[k], v) for k, v in kept[best["step"]][0].items())
    # a finished run resumes to nothing new, a larger budget extends it; another config is
    # refused
    assert T.train(cfg, tmp_path / "cut", progress=False, log=lambda _: None)["frames"] == 400
    longer = cfg.replace(frames=600)
    assert T.train(longer, tmp_path / "cut", progress=False, log=lambda _: None)["frames"] == 600
    with pytest.raises(RunConfigMismatch, match="another config: seed"):
        T.train(cfg.replace(seed=1), tmp_path / "cut", progress=False)


def test_a_run_made_before_the_newer_fields_resumes_at_their_defaults(tmp_path):
    """A run folder whose stored config predates ``obstacle_proximity_cost`` and
    ``obstacle_proximity_margin`` (the loop passes its config as a dict, so the defaults come
    from ``TD3Config()``) resumes; a non-default value now is still refused. Turning
    ``keep_evaluated`` on for the resumed part is allowed (it changes what is written, not the
    run) and keeps only the evaluations from then on; by default nothing is kept."""
    cfg = TD3Config(**TINY)
    T.train(cfg, tmp_path, progress=False, max_segments=1, log=lambda _: None)
    assert not list((tmp_path / "checkpoints").glob("step_*.pt"))
    stored = json.loads((tmp_path / "config.json").read_text())
    for key in ("obstacle_proximity_cost", "obstacle_proximity_margin"):
        del stored["train_config"][key]
    (tmp_path / "config.json").write_text(json.dumps(stored))
    with pytest.raises(RunConfigMismatch, match="obstacle_proximity_cost"):
        T.train(cfg.replace(obstacle_proximity_cost=1.0), tmp_path, progress=False)
    state = T.train(cfg.replace(keep_evaluated=True), tmp_path, progress=False, log=lambda _: None)
    assert state["frames"] == 400
    kept = sorted(p.name for p in (tmp_path / "checkpoints").glob("step_*.pt"))
    assert kept == ["step_000000400.pt"]


def test_collector_process_is_reproduced_and_resumes_as_uninterrupted(tmp_path, monkeypatch):
    """collector_process: the env steps in a worker process (MultiAsyncCollector); two runs
    of one config, one of them cut after a segment and resumed, end with the same networks
    and the same logged episodes (the worker's seed and the weights' one-batch lag are
    fixed, not a matter of timing)."""
    from torchrl.collectors import MultiAsyncCollector

    made = []
    make = T.F.make_process_collector

    def spy(*args, **kwargs):
        made.append(make(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(T.F, "make_process_collector", spy)
    from fa_marl.algos.td3.config import TRAIN_SCENARIO

    short = {**TRAIN_SCENARIO, "max_steps": 30}  # episodes end, and their rows are compared
    # no exploration noise: the worker's actions are its actor's, to be recomputed here
    cfg = TD3Config(**TINY, collector_process=True, train_overrides=short, exploration_std=0.0)
    T.train(cfg, tmp_path / "straight", progress=False, log=lambda _: None)
    T.train(cfg, tmp_path / "cut", progress=False, max_segments=1, log=lambda _: None)
    first_segment = torch.load(tmp_path / "cut" / "checkpoints" / "last.pt", weights_only=False)
    T.train(cfg, tmp_path / "cut", progress=False, log=lambda _: None)
    assert len(made) == 4 and all(isinstance(c, MultiAsyncCollector) for c in made)
    a, b = _tensors(tmp_path / "straight"), _tensors(tmp_path / "cut")
    for key in a:
        assert torch.equal(a[key], b[key]), key
    for name in ("eval_episodes.csv", "train_episodes.csv"):
        assert (tmp_path / "straight" / name).read_text() == (tmp_path / "cut" / name).read_text()

    # The second segment's first batch (frames 200-249) was collected with the weights of the
    # segment's start, its last batch (350-399) with later ones: the worker follows learning.
    env_config = cfg.env_config()
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, _ = F.make_loss(cfg, actor, qvalue, env_config)
    loss.load_state_dict(first_segment["state"]["loss"])
    saved = torch.load(tmp_path / "cut" / "checkpoints" / "last.pt", weights_only=False)
    replay = F.make_replay_buffer(cfg)
    replay.loads(tmp_path / "cut" / saved["state"]["replay"])
    frames = replay.storage[200:400]
    with torch.no_grad():
        recomputed = actor(frames.select("observation").clone())["action"]
    assert torch.allclose(recomputed[:50], frames["action"][:50], atol=1e-6)
    assert not torch.allclose(recomputed[150:], frames["action"][150:], atol=1e-3)
    with pytest.raises(ConfigError, match="exclusive"):
        TD3Config(**TINY, collector_process=True, ray_collectors=2)


def _drop_column(text, name):
    rows = [line.split(",") for line in text.splitlines()]
    col = rows[0].index(name)
    return [r[:col] + r[col + 1 :] for r in rows]


def test_nan_loss_stops_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    cfg = TD3Config(**TINY)
    T.train(cfg, tmp_path, progress=False, max_segments=1, log=lambda _: None)
    before = file_sha256(tmp_path / "checkpoints" / "last.pt")
    real = F.LeanTD3Loss.value_loss

    def poisoned(self, batch):
        loss, meta = real(self, batch)
        return loss * float("nan"), meta

    monkeypatch.setattr(F.LeanTD3Loss, "value_loss", poisoned)
    with pytest.raises(T.TrainingDiverged, match="non-finite loss.*critic=nan.*step 200"):
        T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert file_sha256(tmp_path / "checkpoints" / "last.pt") == before


def test_policy_loads_its_checkpoint_and_refuses_a_foreign_one(tmp_path):
    cfg = TD3Config(**{**TINY, "frames": 200})
    T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    path = tmp_path / "checkpoints" / "best.pt"
    goal = EnvConfig(robot_action="goal")
    policy = TD3Policy(goal, checkpoint=path)
    obs = np.zeros(111, np.float32)
    action = policy.act(obs)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)
    assert policy.describe()["manifest"]["env_steps"] in (0, 200)  # the best of two
    with pytest.raises(CheckpointMismatchError, match="robot_action='goal'.*'velocity'"):
        TD3VelocityPolicy(EnvConfig(robot_action="velocity"), checkpoint=path)
    with pytest.raises(CheckpointMismatchError, match="expects a 111-value.*lidar_rays=32"):
        TD3Policy(goal.replace(lidar_rays=32), checkpoint=path)


@pytest.mark.slow
def test_a_short_run_beats_its_initial_policy_on_a_tiny_task(tmp_path):
    """Goal mode on one fixed family (straight route, robot starting ahead, no obstacles,
    15 s episodes): 12,000 frames of TD3 deciding every 0.5 s (action_repeat 5) must beat the
    untrained actor on the matching smoke episode (its first) in return. A shorter horizon
    (gamma 0.95), two updates per decision and a larger step size make the critic converge
    within this budget. (Deciding every step, 3000 frames rose from -34.5 to -15.4 and
    stayed there: the goal saturated at the box's edge; measured 2026-12-17.)"""
    tiny_task = {
        "scenario.route_type": "straight",
        "scenario.start_placement": "ahead",
        "scenario.n_obstacles": 0,
        "scenario.n_moving_obstacles": 0,
        "max_steps": 150,
    }
    cfg = TD3Config(
        hidden_sizes=(64, 64),
        batch_size=64,
        frames=12_000,
        action_repeat=5,
        frames_per_batch=50,
        init_random_frames=500,
        eval_interval=1000,
        eval_episodes=1,
        eval_overrides={"max_steps": 150},
        train_overrides=tiny_task,
        gamma=0.95,
        utd_ratio=2.0,
        actor_lr=1e-3,
        critic_lr=1e-3,
    )
    T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    rows = (tmp_path / "eval.csv").read_text().splitlines()
    header = rows[0].split(",")
    returns = [float(r.split(",")[header.index("return")]) for r in rows[1:]]
    assert len(returns) == 13
    assert returns[-1] > returns[0] + 20, returns
    assert np.mean(returns[-3:]) > returns[0] + 20, returns


def test_cli_train_td3_parses_and_refuses_bad_arguments(tmp_path, capsys):
    import argparse

    from fa_marl.algos.td3 import cli

    parser = argparse.ArgumentParser(prog="fa-marl")
    sub = parser.add_subparsers(dest="command")
    cli.register(sub)
    cli.register(sub)  # idempotent; another learner would add its own `train NAME`
    args = parser.parse_args(
        ["train", "td3", "--mode", "velocity", "--frames", "1000", "--seed", "3", "--out", "x"]
    )
    assert args.func is cli.cmd_train_td3 and args.mode == "velocity" and args.frames == 1000
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "td3", "--mode", "wheels", "--out", "x"])
    bad = parser.parse_args(["train", "td3", "--frames", "0", "--out", str(tmp_path)])
    assert bad.func(bad) == 2
    assert "frames must be >= 1" in capsys.readouterr().err


def test_training_on_batched_envs_stores_every_envs_frames_in_time_order(tmp_path):
    """num_envs > 1: the collector steps 5 batched envs; the frames and episodes counted
    are the envs' own (each episode's return and length are the batched env's)."""
    from fa_marl.algos.td3.config import TRAIN_SCENARIO

    short = {**TRAIN_SCENARIO, "max_steps": 12}
    cfg = TD3Config(**{**TINY, "frames": 200, "num_envs": 5, "train_overrides": short})
    counters = T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert counters["frames"] == 200
    with open(tmp_path / "train_episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows, "episodes of the batched envs end and are logged"
    frames = [int(r["frames"]) for r in rows]
    assert frames == sorted(frames) and frames[-1] <= 200
    assert all(1 <= int(r["length"]) <= cfg.env_config().max_steps for r in rows)
    with pytest.raises(ConfigError, match="multiple of num_envs"):
        TD3Config(**{**TINY, "num_envs": 3})


def _loss_part(run_dir, prefix):
    """One network's parameters in a run's last checkpoint, flattened in key order."""
    loss = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)["state"]["loss"]
    return torch.cat([v.flatten() for k, v in loss.items() if k.startswith(prefix)])


def test_a_run_whose_critics_see_the_person_stores_it_and_ships_a_plain_actor(
    tmp_path, monkeypatch
):
    """``critic_sees_person``: the replay holds human_0's observation at both ends of every
    transition (equal, across a transition, to the next one's start), the critics read
    111 + 80 values plus the action, the policy file is a plain 111-value actor that
    ``td3`` loads, and another run's agent without it is refused; batched envs are refused."""
    cfg = TD3Config(**{**TINY, "frames": 200, "critic_sees_person": True})
    saved = {}
    real = T.learn_from_batch

    def keep(batch, replay_buffer, *args):
        saved["buffer"] = replay_buffer
        return real(batch, replay_buffer, *args)

    monkeypatch.setattr(T, "learn_from_batch", keep)
    T.train(cfg, tmp_path / "asym", progress=False, log=lambda _: None)
    stored = saved["buffer"][:]
    assert stored["human_observation"].shape == (200, 80)
    same_episode = ~stored["next", "done"][:-1, 0]
    np.testing.assert_array_equal(
        stored["next", "human_observation"][:-1][same_episode].numpy(),
        stored["human_observation"][1:][same_episode].numpy(),
    )
    assert not torch.equal(stored["human_observation"][0], stored["human_observation"][-1])
    critic_in = _loss_part(tmp_path / "asym", "qvalue_network_params.module.0.weight")
    assert critic_in.numel() == 2 * 32 * (111 + 80 + 2)  # twin critics, first layer
    policy = TD3Policy(
        EnvConfig(robot_action="goal"), checkpoint=tmp_path / "asym" / "checkpoints" / "best.pt"
    )
    assert policy.act(np.zeros(111, np.float32)).shape == (2,)
    T.train(
        TD3Config(**{**TINY, "frames": 200}), tmp_path / "plain", progress=False, log=lambda _: None
    )
    with pytest.raises(CheckpointMismatchError, match="critic_sees_person: False vs True"):
        T.train(cfg.replace(init_agent=str(tmp_path / "plain")), tmp_path / "from", progress=False)
    with pytest.raises(ConfigError, match="critic_sees_person needs num_envs == 1"):
        cfg.replace(num_envs=2)


def test_init_actor_starts_the_actor_and_the_warmup_keeps_it_while_the_critics_learn(tmp_path):
    """A run started from another run's policy file begins with that actor (online and
    target) and, during ``actor_warmup_frames``, changes only the critics and their
    targets; without the warmup the same run moves the actor."""
    T.train(
        TD3Config(**{**TINY, "frames": 200}),
        tmp_path / "first",
        progress=False,
        log=lambda _: None,
    )
    start_file = tmp_path / "first" / "checkpoints" / "best.pt"
    start = torch.cat([v.flatten() for v in torch.load(start_file)["actor"].values()])
    cfg = TD3Config(**{**TINY, "seed": 3, "init_actor": str(start_file)})
    runs = {}
    for name, warmup, segments in (("fresh", 300, 0), ("warm", 300, 1), ("cold", 0, 1)):
        run_cfg = cfg.replace(actor_warmup_frames=warmup)
        T.train(run_cfg, tmp_path / name, progress=False, max_segments=segments, log=lambda _: None)
        runs[name] = {
            part: _loss_part(tmp_path / name, f"{part}_network_params.")
            for part in ("actor", "target_actor", "qvalue", "target_qvalue")
        }
    # 200 frames: 100 random, then 100 updates of the critics only
    for part in ("actor", "target_actor"):
        assert torch.equal(runs["fresh"][part], start), part
        assert torch.equal(runs["warm"][part], start), part
    assert not torch.equal(runs["warm"]["qvalue"], runs["fresh"]["qvalue"])
    # the target critics follow the critics while the actor is held
    assert not torch.equal(runs["warm"]["target_qvalue"], runs["fresh"]["target_qvalue"])
    assert not torch.equal(runs["cold"]["actor"], start)
    with pytest.raises(CheckpointMismatchError, match="hidden layers"):
        T.train(cfg.replace(hidden_sizes=(16, 16)), tmp_path / "other", progress=False)


def test_init_agent_starts_actor_critics_and_targets_from_another_run(tmp_path):
    """``init_agent`` copies the other run's last actor, critics and targets (its
    checkpoint's tensors, read back independently), refuses a run of another shape, a
    folder that is no run, and the combination with ``init_actor``."""
    T.train(
        TD3Config(**{**TINY, "frames": 200}), tmp_path / "first", progress=False, log=lambda _: None
    )
    cfg = TD3Config(**{**TINY, "seed": 4, "init_agent": str(tmp_path / "first")})
    T.train(cfg, tmp_path / "second", progress=False, max_segments=0, log=lambda _: None)
    for part in ("actor", "target_actor", "qvalue", "target_qvalue"):
        prefix = f"{part}_network_params."
        first = _loss_part(tmp_path / "first", prefix)
        assert torch.equal(_loss_part(tmp_path / "second", prefix), first), part
    fresh = tmp_path / "fresh"
    T.train(cfg.replace(init_agent=None), fresh, progress=False, max_segments=0, log=print)
    assert not torch.equal(
        _loss_part(fresh, "qvalue_network_params."),
        _loss_part(tmp_path / "first", "qvalue_network_params."),
    )
    with pytest.raises(CheckpointMismatchError, match="hidden_sizes"):
        T.train(cfg.replace(hidden_sizes=(16, 16)), tmp_path / "other", progress=False)
    with pytest.raises(CheckpointError, match="not a TD3 run folder"):
        T.train(cfg.replace(init_agent=str(tmp_path)), tmp_path / "none", progress=False)
    with pytest.raises(ConfigError, match="exclusive"):
        cfg.replace(init_actor="td3.pt")


def test_action_repeat_holds_the_action_and_stops_at_the_episode_end():
    """``ActionRepeat(env, 3)`` equals three plain steps of the same action (rewards summed),
    and a decision that meets the episode's end stops there (max_steps 7: 3 + 3 + 1)."""
    from fa_marl.envs.robot_only import ActionRepeat, RobotOnlyEnv

    config = EnvConfig(robot_action="velocity", max_steps=7)
    plain, held = RobotOnlyEnv(config), ActionRepeat(RobotOnlyEnv(config), 3)
    obs_plain, _ = plain.reset(seed=5)
    obs_held, _ = held.reset(seed=5)
    np.testing.assert_array_equal(obs_plain, obs_held)
    action = np.array([0.5, 0.2])
    for expected_steps in (3, 3, 1):
        total, ended = 0.0, False
        for _ in range(expected_steps):
            obs_plain, reward, terminated, truncated, info_plain = plain.step(action)
            total += reward
            ended = terminated or truncated
        obs_held, reward_held, term_held, trunc_held, info_held = held.step(action)
        np.testing.assert_array_equal(obs_plain, obs_held)
        assert reward_held == pytest.approx(total, abs=1e-12)
        assert info_held["step"] == info_plain["step"]
    assert ended and (term_held or trunc_held) and info_held["step"] == 7


def test_td3_policy_holds_its_action_for_action_repeat_steps():
    cfg = TD3Config(**TINY)
    config = cfg.env_config()
    actor = F.make_actor(cfg, config)
    every_step = TD3Policy.from_actor(config, actor, 1)
    held = TD3Policy.from_actor(config, actor, 3)
    rng = np.random.default_rng(0)
    observations = rng.uniform(-1, 1, (8, 111)).astype(np.float32)
    held.reset(seed=0)
    actions = [held.act(o) for o in observations[:5]]
    fresh = [every_step.act(o) for o in observations]
    assert not np.allclose(fresh[0], fresh[1])  # so holding is visible
    for i, action in enumerate(actions):  # decisions at steps 0 and 3
        np.testing.assert_array_equal(action, fresh[3 * (i // 3)])
    held.reset(seed=1)  # a new episode decides at once
    np.testing.assert_array_equal(held.act(observations[7]), fresh[7])
    with pytest.raises(ValueError, match="needs each env's step count"):
        held.act_batch(observations)
    # act_batch over two envs whose episodes restart at different times equals act() per env
    # (a reset wherever that env's step count is 0): env 1 restarts at t = 2
    steps = [(0, 0), (1, 1), (2, 0), (3, 1), (0, 2), (1, 3)]
    singles = [TD3Policy.from_actor(config, actor, 3) for _ in range(2)]
    batch = TD3Policy.from_actor(config, actor, 3)
    for t, pair in enumerate(steps):
        obs = observations[t : t + 2]
        expected = []
        for env, (policy, step) in enumerate(zip(singles, pair)):
            if step == 0:
                policy.reset(seed=0)
            expected.append(policy.act(obs[env]))
        got = batch.act_batch(obs, steps=np.array(pair))  # one matmul for both rows: float32
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)


def test_training_with_action_repeat_counts_real_env_steps(tmp_path):
    """action_repeat 2 on 15-step episodes: every episode's last decision holds for one
    step only. The run counts real env steps (the replay's per-transition steps sum to the
    run's frames), stores them for the TD(0) discount, and the policy file keeps the repeat."""
    from fa_marl.algos.td3.config import TRAIN_SCENARIO

    short = {**TRAIN_SCENARIO, "max_steps": 15}
    cfg = TD3Config(**{**TINY, "action_repeat": 2, "train_overrides": short})
    counters = T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    last = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["state"]
    buffer = F.make_replay_buffer(cfg)
    buffer.loads(tmp_path / last["replay"])
    steps = buffer[: len(buffer)][F.STEPS_KEY]
    assert set(steps.unique().tolist()) == {1, 2}
    assert int(steps.sum()) == counters["frames"]
    assert 400 - 2 * 15 < counters["frames"] <= 400  # 200 decisions, one short per episode
    with open(tmp_path / "train_episodes.csv") as f:
        lengths = [int(r["length"]) for r in csv.DictReader(f)]
    assert lengths and all(1 <= n <= 15 for n in lengths)
    best = tmp_path / "checkpoints" / "best.pt"
    policy = TD3Policy(cfg.eval_config(), checkpoint=best)
    assert policy.action_repeat == 2
    # the adversary's batched envs take it as their robot
    from fa_marl.algos.adversary.config import AdversaryConfig

    robot = AdversaryConfig(robot="td3", robot_checkpoint=str(best)).robot_policy()
    assert robot.action_repeat == 2  # act_batch follows the envs' step counts
    # the stored key is the one TD3Loss's TD(0) target discounts by: r + gamma^steps Q'
    actor, qvalue, _ = F.make_agent(cfg, cfg.env_config())
    loss, _ = F.make_loss(cfg, actor, qvalue, cfg.env_config())
    td = TensorDict(
        {
            F.STEPS_KEY: torch.tensor([[1], [2]]),
            "next": {
                "reward": torch.ones(2, 1),
                "state_action_value": torch.full((2, 1), 10.0),
                "done": torch.zeros(2, 1, dtype=torch.bool),
                "terminated": torch.zeros(2, 1, dtype=torch.bool),
            },
        },
        [2],
    )
    target = loss.value_estimator.value_estimate(td).squeeze(-1)
    expected = torch.tensor([1 + cfg.gamma * 10, 1 + cfg.gamma**2 * 10])
    torch.testing.assert_close(target, expected)
    with pytest.raises(ConfigError, match="action_repeat > 1 needs num_envs == 1"):
        TD3Config(**{**TINY, "action_repeat": 2, "num_envs": 5})
    with pytest.raises(ConfigError, match="frames_per_batch x action_repeat"):
        TD3Config(**{**TINY, "action_repeat": 3})


def test_training_rewards_reach_the_replay_only_on_their_transitions():
    """``termination_reward`` changes the stored reward of a terminal transition only (not
    a truncated one, the time limit, nor a plain one), ``obstacle_collision_reward`` that of
    a transition that touched an obstacle; the collector's batch keeps the env's rewards."""
    obs = torch.zeros(4, 4)
    batch = TensorDict(
        {
            "observation": obs,
            "action": torch.zeros(4, 2),
            "next": {
                "observation": obs,
                "reward": torch.tensor([[0.5], [0.25], [-1.0], [-1.0]]),
                "done": torch.tensor([[False], [True], [True], [True]]),
                "terminated": torch.tensor([[False], [False], [True], [True]]),
                "info": {
                    "robot_obstacle_collision": torch.tensor([0.0, 0.0, 0.0, 1.0]),
                    "robot_clearance": torch.tensor([1.0, 0.125, 0.3, -0.1]),
                },
            },
        },
        [4],
    )
    for changes, expected in (
        ({"termination_reward": -50.0}, [0.5, 0.25, -51.0, -51.0]),
        ({"obstacle_collision_reward": -20.0}, [0.5, 0.25, -1.0, -21.0]),
        (
            {"termination_reward": -50.0, "obstacle_collision_reward": -20.0},
            [0.5, 0.25, -51.0, -71.0],
        ),
        # margin 0.25 m: clearance 1.0 and 0.3 m cost nothing, 0.125 m half the cost, an
        # overlap (-0.1 m) the whole cost
        ({"obstacle_proximity_cost": 2.0}, [0.5, -0.75, -1.0, -3.0]),
        (
            {"obstacle_proximity_cost": 2.0, "obstacle_proximity_margin": 0.5},
            [0.5, 0.25 - 2.0 * 0.75, -1.0 - 2.0 * 0.4, -3.0],
        ),
    ):
        cfg = TD3Config(**{**TINY, **changes})
        buffer = F.make_replay_buffer(cfg)
        state = {"frames": 0, "updates": 0}
        assert T.learn_from_batch(batch, buffer, None, state, cfg) is None  # random frames
        stored = buffer[:4]["next", "reward"].squeeze(-1).tolist()
        assert stored == pytest.approx(expected, abs=1e-6), changes
    assert batch["next", "reward"].squeeze(-1).tolist() == [0.5, 0.25, -1.0, -1.0]
    with pytest.raises(ConfigError, match="obstacle_collision_reward must be finite"):
        TD3Config(obstacle_collision_reward=float("inf"))
    with pytest.raises(ConfigError, match="obstacle_proximity_cost must be finite and >= 0"):
        TD3Config(obstacle_proximity_cost=-1.0)
    with pytest.raises(ConfigError, match="obstacle_proximity_margin must be finite and > 0"):
        TD3Config(obstacle_proximity_margin=0.0)


def test_episode_mixed_people_draw_per_episode_from_the_seeded_stream():
    from fa_marl.algos.adversary.policy import AdversaryPerson, EpisodeMixedPeople

    config = EnvConfig()
    adversary = AdversaryPerson(config)

    def draws(people):
        people.reset(seed=3)
        seen = [people.current is adversary]
        for _ in range(39):
            people.reset(seed=None)  # the env's later resets
            seen.append(people.current is adversary)
        return seen

    first = draws(EpisodeMixedPeople(config, adversary, 0.5))
    assert first == draws(EpisodeMixedPeople(config, adversary, 0.5))
    assert 8 <= sum(first) <= 32  # both people walk (binomial(40, 0.5): 99.9% within)
    assert not any(draws(EpisodeMixedPeople(config, adversary, 0.0)))
    assert all(draws(EpisodeMixedPeople(config, adversary, 1.0)))
    people = EpisodeMixedPeople(config, adversary, 1.0)
    people.reset(seed=0)
    obs = np.random.default_rng(1).uniform(-1, 1, 80).astype(np.float32)
    np.testing.assert_array_equal(people.act(obs), adversary.act(obs))
    with pytest.raises(ConfigError, match="adversary_fraction is for one env"):
        TD3Config(**{**TINY, "num_envs": 5, "adversary_fraction": 0.5})


def test_goal_box_bounds_the_actor_the_noise_and_the_loaded_policy(tmp_path):
    """goal_box (-1, 4, -2.5, 2.5) m: every goal the actor, its exploration and TD3Loss's
    smoothed targets produce lies in that box (in env units / goal_range = 5 m), and a policy
    file keeps the box."""
    box = (-1.0, 4.0, -2.5, 2.5)
    cfg = TD3Config(**{**TINY, "goal_box": box, "frames": 200})
    env_config = cfg.env_config()
    low, high = torch.tensor([-0.2, -0.5]), torch.tensor([0.8, 0.5])  # box / 5 m, by hand
    actor, _, explore = F.make_agent(cfg, env_config)
    g = torch.Generator().manual_seed(0)
    obs = TensorDict({"observation": torch.randn(2000, 111, generator=g) * 5}, [2000])
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for action in (actor(obs.clone())["action"], explore(obs.clone())["action"]):
            assert (action >= low - 1e-6).all() and (action <= high + 1e-6).all()
    loss, _ = F.make_loss(cfg, actor, F.make_qvalue(cfg, env_config), env_config)
    torch.testing.assert_close(loss.min_action, low)  # the smoothed targets' clamp
    torch.testing.assert_close(loss.max_action, high)
    spec = F.action_spec(env_config, box)
    torch.testing.assert_close(spec.space.low, low)
    torch.testing.assert_close(spec.space.high, high)
    T.train(cfg, tmp_path, progress=False, log=lambda _: None)
    policy = TD3Policy(cfg.eval_config(), checkpoint=tmp_path / "checkpoints" / "best.pt")
    actions = np.stack([policy.act(o) for o in obs["observation"][:200].numpy()])
    assert (actions >= low.numpy() - 1e-6).all() and (actions <= high.numpy() + 1e-6).all()
    assert actions[:, 0].max() - actions[:, 0].min() > 0.05  # not a constant
    with pytest.raises(ConfigError, match="goal_box"):
        TD3Config(goal_box=(2.0, 1.0, -1.0, 1.0))
    with pytest.raises(ConfigError, match="goal_box"):
        TD3Config(mode="velocity", goal_box=box)


def test_cli_goal_mode_defaults_to_the_shipped_recipe(monkeypatch, tmp_path):
    import argparse

    from fa_marl.algos.td3 import cli

    seen = []

    def fake_train(cfg, out, **kwargs):
        seen.append(cfg)
        return {"frames": 0, "updates": 0, "wall_time_s": 0.0}

    monkeypatch.setattr(T, "train", fake_train)
    parser = argparse.ArgumentParser(prog="fa-marl")
    cli.register(parser.add_subparsers(dest="command"))
    for argv in (
        ["--out", str(tmp_path)],
        ["--out", str(tmp_path), "--action-repeat", "1", "--goal-box=-5,5,-5,5"],
        ["--out", str(tmp_path), "--mode", "velocity"],
        [
            "--out",
            str(tmp_path),
            "--mode",
            "velocity",
            "--obstacle-proximity-cost",
            "2",
            "--obstacle-proximity-margin",
            "0.4",
            "--keep-evaluated",
        ],
    ):
        args = parser.parse_args(["train", "td3", *argv])
        assert args.func(args) == 0
    goal, plain, velocity, shaped = seen
    assert (velocity.obstacle_proximity_cost, velocity.keep_evaluated) == (0.0, False)
    assert (shaped.obstacle_proximity_cost, shaped.obstacle_proximity_margin) == (2.0, 0.4)
    assert shaped.keep_evaluated
    assert (goal.action_repeat, goal.goal_box, goal.frames) == (5, (-1, 4, -2.5, 2.5), 150_000)
    assert (plain.action_repeat, plain.goal_box) == (1, (-5, 5, -5, 5))
    assert (velocity.action_repeat, velocity.goal_box, velocity.frames) == (1, None, 60_000)


def test_cli_env_overrides_reach_training_and_evaluation_envs(monkeypatch, tmp_path, capsys):
    """--env KEY=VALUE changes the training env and the evaluations' env alike, on top of the
    training scenario distribution, except scenario.* fields (the training scenarios only:
    the suite pins each evaluation's); an unknown field is refused (status 2) by name, and
    robot_action too (that is --mode)."""
    import argparse

    from fa_marl.algos.td3 import cli
    from fa_marl.algos.td3.config import TRAIN_SCENARIO

    seen = []
    monkeypatch.setattr(
        T,
        "train",
        lambda cfg, out, **kw: seen.append(cfg) or {"frames": 0, "updates": 0, "wall_time_s": 0.0},
    )
    parser = argparse.ArgumentParser(prog="fa-marl")
    cli.register(parser.add_subparsers(dest="command"))
    argv = ["train", "robust-robot", "--out", str(tmp_path), "--env", "history_dt=0.3"]
    args = parser.parse_args([*argv, "--env", "lidar_rays=32"])
    assert args.func(args) == 0
    (cfg,) = seen
    assert cfg.env_config().history_dt == pytest.approx(0.3)
    assert cfg.eval_config().history_dt == pytest.approx(0.3)
    assert cfg.env_config().lidar_rays == cfg.eval_config().lidar_rays == 32
    for key, value in TRAIN_SCENARIO.items():  # the training distribution is kept
        assert cfg.train_overrides[key] == value
    assert "scenario.n_obstacles" not in cfg.eval_overrides  # the suite pins each scenario
    plain = parser.parse_args(["train", "robust-robot", "--out", str(tmp_path)])
    assert plain.func(plain) == 0 and seen[1].eval_config().history_dt == pytest.approx(0.1)
    scenario = parser.parse_args([*argv, "--env", "scenario.person_speed=0.45"])
    assert scenario.func(scenario) == 0  # the training scenarios only: smoke keeps its own
    assert seen[2].env_config().scenario.person_speed == pytest.approx(0.45)
    assert seen[2].eval_config().scenario.person_speed == EnvConfig().scenario.person_speed
    bad = parser.parse_args([*argv, "--env", "histroy_dt=0.3"])
    assert bad.func(bad) == 2
    assert "histroy_dt" in capsys.readouterr().err
    mode = parser.parse_args([*argv, "--env", "robot_action=velocity"])
    assert mode.func(mode) == 2
    assert "--mode" in capsys.readouterr().err
    assert not any(c.critic_sees_person for c in seen)
    one_env = ["--num-envs", "1", "--adversary-fraction", "0.5", "--critic-sees-person"]
    asym = parser.parse_args(["train", "robust-robot", "--out", str(tmp_path), *one_env])
    assert asym.func(asym) == 0 and seen[-1].critic_sees_person
    batched = parser.parse_args(["train", "robust-robot", "--out", str(tmp_path), one_env[-1]])
    assert batched.func(batched) == 2  # robust-robot's 16 batched envs
    assert "critic_sees_person needs num_envs == 1" in capsys.readouterr().err


def test_a_privileged_actor_reads_the_persons_view_from_the_live_env(tmp_path):
    """``actor_sees_person`` (a diagnostic): the actor reads 111 + 80 values; its file
    loads only as ``TD3PrivilegedPolicy``, which takes human_0's observation from the env
    each decision (so another view of the person gives another goal) and refuses to act
    without the env; ``td3`` refuses the file, and the privileged class a plain one."""
    from fa_marl.algos.td3.policy import TD3PrivilegedPolicy
    from fa_marl.envs import parallel_env

    cfg = TD3Config(
        **{**TINY, "frames": 200, "critic_sees_person": True, "actor_sees_person": True}
    )
    T.train(cfg, tmp_path / "priv", progress=False, log=lambda _: None)
    best = tmp_path / "priv" / "checkpoints" / "best.pt"
    assert _loss_part(
        tmp_path / "priv", "actor_network_params.module.0.module.0.weight"
    ).numel() == 32 * (111 + 80)
    goal = EnvConfig(robot_action="goal", max_steps=20)
    policy = TD3PrivilegedPolicy(goal, checkpoint=best)
    env = parallel_env(goal)
    obs, _ = env.reset(seed=3)
    policy.reset(seed=3)
    np.testing.assert_array_equal(env.unwrapped.observe("human_0"), obs["human_0"])
    first = policy.act(obs["robot_0"], env.unwrapped)
    later = obs
    for _ in range(3):  # observe() is what the last step returned, for both agents
        later = env.step({a: env.action_space(a).sample() * 0 for a in env.agents})[0]
    for agent in ("robot_0", "human_0"):
        np.testing.assert_array_equal(env.unwrapped.observe(agent), later[agent])
    with pytest.raises(KeyError, match="unknown agent 'human_1'"):
        env.unwrapped.observe("human_1")

    class Shifted:  # the same env, human_0 seeing another scene
        def observe(self, agent):
            return obs["human_0"] + 0.5

    policy.reset(seed=3)
    assert not np.allclose(policy.act(obs["robot_0"], Shifted()), first)
    with pytest.raises(ValueError, match="live env"):
        policy.act(obs["robot_0"])
    with pytest.raises(CheckpointError, match="load it with TD3PrivilegedPolicy"):
        TD3Policy(goal, checkpoint=best)
    T.train(
        TD3Config(**{**TINY, "frames": 200}), tmp_path / "plain", progress=False, log=lambda _: None
    )
    with pytest.raises(CheckpointError, match="does not read human_0's observation"):
        TD3PrivilegedPolicy(goal, checkpoint=tmp_path / "plain" / "checkpoints" / "best.pt")
    with pytest.raises(ConfigError, match="actor_sees_person needs critic_sees_person"):
        TD3Config(**TINY, actor_sees_person=True)
