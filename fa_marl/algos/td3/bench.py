"""TD3 throughput (``fa-marl bench --only td3``): updates/s against plain PyTorch, frames/s
against Stable-Baselines3, at the default sizes (256x256 actor and critics, batch 256).

Figures:

- ``torch_td3_updates_per_s``: the REFERENCE, ``ReferenceTD3`` below: the same TD3 update
  written in plain PyTorch (CleanRL's ``td3_continuous_action.py`` structure), sampling from
  plain tensors.
- ``td3_updates_per_s``: the update the training loop runs (``train.make_update`` on TorchRL's
  ``TD3Loss`` + ``SoftUpdate``, sampling from the ``TensorDictReplayBuffer``).
- ``td3_naive_updates_per_s``: the same, built as TorchRL's sota script builds it (default
  Adam, every collector key stored): what the choices in ``factories`` gain.
- ``td3_frames_per_s``: the training loop's collect-store-update cycle (goal mode, one update
  per step, learning already started), real env steps per second.
- ``td3_process_frames_per_s``: the same loop with ``collector_process``: the env steps in a
  worker process (TorchRL's ``MultiAsyncCollector``) while the learner updates, so it uses a
  second core that SB3's loop (env step, then update, in one process) leaves idle.
- ``sb3_td3_frames_per_s``: Stable-Baselines3's TD3 on the same env (Gymnasium face), same
  nets, batch, update ratio and exploration noise (only if ``stable-baselines3`` is
  installed: the ``sb3`` extra); ``sb3_td3_batched_frames_per_s``: the same on SB3's
  ``DummyVecEnv`` of ``BATCHED.num_envs`` envs (one update per frame still), the reference of
  ``td3_batched_frames_per_s`` (``td3_batched_frames_ratio_vs_sb3_batched``): both learners
  on the same number of envs.

How the figures are taken (this 2-core machine's speed moves by a tenth to a third within
minutes): the loops compared run in turn within each round, many short rounds for the updates
(``UPDATE_ROUNDS_PER_REPEAT`` per ``--repeats``), ``--repeats`` rounds for the frames; a rate
is the median over rounds, a ratio the median over rounds of the two loops' times in the same
round (``paired_medians``). Until 2026-12-22 each rate was the best of 3 long rounds and a
ratio the quotient of two such bests, which moved the update ratio between 1.05 and 1.34 on
the same code in one day.

An "update" is averaged over a cycle of ``policy_delay`` updates, so it contains a critic step
every time and the actor and target step every ``policy_delay``-th, as in training. Both
updates use the same optimiser settings (``TD3Config.fused_adam``) and thread count.
"""

from __future__ import annotations

import copy
import statistics
import time

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import TD3Loss

from fa_marl.algos.td3 import factories as F
from fa_marl.algos.td3.config import TD3Config
from fa_marl.algos.td3.train import learn_from_batch, make_update
from fa_marl.benchmark import Figure, register_benchmark
from fa_marl.envs.observation import robot_layout

N_TRANSITIONS = 20_000

#: the training loop on ``num_envs`` batched envs (``BatchedRobotTorchRLEnv``), one update
#: per frame as in the single-env loop: what the batched simulator gains a learner
BATCHED = TD3Config(num_envs=16, frames_per_batch=160, eval_interval=4_800)


def synthetic_transitions(obs_size: int, n: int = N_TRANSITIONS, seed: int = 0) -> TensorDict:
    """Random transitions with the robot's observation size (the update's cost does not
    depend on the values)."""
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.rand(n, obs_size, generator=g),
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {
                "observation": torch.rand(n, obs_size, generator=g),
                "reward": torch.rand(n, 1, generator=g),
                "done": torch.rand(n, 1, generator=g) < 0.01,
                "terminated": torch.rand(n, 1, generator=g) < 0.01,
            },
        },
        batch_size=[n],
    )


# -- REFERENCE: the TD3 update in plain PyTorch ------------------------------------------
def _mlp(inputs: int, outputs: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers, size = [], inputs
    for h in hidden:
        layers += [nn.Linear(size, h), nn.ReLU()]
        size = h
    return nn.Sequential(*layers, nn.Linear(size, outputs))


class ReferenceTD3:
    """REFERENCE IMPLEMENTATION (benchmark only): TD3's update in plain PyTorch, as CleanRL
    writes it: actor, two critics, their target copies, Adam, clipped double-Q target with
    target-policy smoothing, delayed actor and Polyak target updates (``torch._foreach_lerp_``).
    The training code never uses it."""

    def __init__(self, cfg: TD3Config, obs_size: int, act_size: int = 2) -> None:
        self.cfg = cfg
        self.actor = _mlp(obs_size, act_size, cfg.hidden_sizes)
        self.qf1 = _mlp(obs_size + act_size, 1, cfg.hidden_sizes)
        self.qf2 = _mlp(obs_size + act_size, 1, cfg.hidden_sizes)
        self.actor_target = copy.deepcopy(self.actor)
        self.qf1_target = copy.deepcopy(self.qf1)
        self.qf2_target = copy.deepcopy(self.qf2)
        kind = {"fused": True} if cfg.fused_adam else {}
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, **kind)
        self.q_optimizer = torch.optim.Adam(
            [*self.qf1.parameters(), *self.qf2.parameters()], lr=cfg.critic_lr, **kind
        )
        self.sources = [*self.actor.parameters(), *self.qf1.parameters(), *self.qf2.parameters()]
        self.targets = [
            *self.actor_target.parameters(),
            *self.qf1_target.parameters(),
            *self.qf2_target.parameters(),
        ]
        for p in self.targets:
            p.requires_grad_(False)

    def update(self, obs, action, reward, next_obs, terminated, update_actor: bool) -> None:
        cfg = self.cfg
        with torch.no_grad():
            noise = (torch.randn_like(action) * cfg.policy_noise).clamp(
                -cfg.noise_clip, cfg.noise_clip
            )
            next_action = (torch.tanh(self.actor_target(next_obs)) + noise).clamp(-1.0, 1.0)
            next_input = torch.cat([next_obs, next_action], -1)
            next_q = torch.min(self.qf1_target(next_input), self.qf2_target(next_input))
            target = reward + cfg.gamma * (1.0 - terminated) * next_q
        q_input = torch.cat([obs, action], -1)
        q_loss = nn.functional.mse_loss(self.qf1(q_input), target) + nn.functional.mse_loss(
            self.qf2(q_input), target
        )
        self.q_optimizer.zero_grad(set_to_none=True)
        q_loss.backward()
        self.q_optimizer.step()
        if update_actor:
            actor_loss = -self.qf1(torch.cat([obs, torch.tanh(self.actor(obs))], -1)).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            torch._foreach_lerp_(self.targets, self.sources, cfg.tau)


def reference_update_loop(cfg: TD3Config, update=None):
    """``run(n)``: ``n`` updates of ``ReferenceTD3`` (sampling included: an index into plain
    tensors); ``update``: another function of ``ReferenceTD3.update``'s arguments (e.g. a
    compiled one) run instead."""
    data = synthetic_transitions(robot_layout(cfg.env_config()).size)
    obs, action = data["observation"], data["action"]
    reward, next_obs = data["next", "reward"], data["next", "observation"]
    terminated = data["next", "terminated"].float()
    if update is None:
        update = ReferenceTD3(cfg, obs.shape[-1]).update

    def run(n: int) -> None:
        for i in range(n):
            idx = torch.randint(len(obs), (cfg.batch_size,))
            update(
                obs[idx],
                action[idx],
                reward[idx],
                next_obs[idx],
                terminated[idx],
                (i + 1) % cfg.policy_delay == 0,
            )

    return run


# -- TorchRL: the training loop's update --------------------------------------------------
def _torchrl_update(cfg: TD3Config, naive: bool):
    env_config = cfg.env_config()
    if naive:  # as the sota script: TD3Loss's vmapped twin critics
        cfg = cfg.replace(vmap_critics=True)
    actor, qvalue, _ = F.make_agent(cfg, env_config)
    loss, updater = F.make_loss(
        cfg, actor, qvalue, env_config, loss_class=TD3Loss if naive else None
    )
    if naive:  # as the sota script: default (foreach) Adam
        opt_actor, opt_critic = F.make_optimizers(cfg.replace(fused_adam=False), loss)
    else:
        opt_actor, opt_critic = F.make_optimizers(cfg, loss)
    buffer = F.make_replay_buffer(cfg.replace(buffer_size=N_TRANSITIONS))
    data = synthetic_transitions(robot_layout(env_config).size)
    if naive:  # every key a collector batch carries (episode sums, counters, infos, ids)
        n = data.shape[0]
        data["next", "truncated"] = torch.zeros(n, 1, dtype=torch.bool)
        data["next", "episode_reward"] = torch.zeros(n, 1)
        data["next", "step_count"] = torch.zeros(n, 1, dtype=torch.int64)
        data["next", "info"] = TensorDict({f"k{i}": torch.zeros(n) for i in range(15)}, [n])
        for key in ("done", "terminated", "truncated"):
            data[key] = torch.zeros(n, 1, dtype=torch.bool)
        data["episode_reward"] = torch.zeros(n, 1)
        data["step_count"] = torch.zeros(n, 1, dtype=torch.int64)
        data["collector", "traj_ids"] = torch.zeros(n, dtype=torch.int64)
    buffer.extend(data)
    return buffer, make_update(loss, opt_actor, opt_critic, updater)


def torchrl_update_loop(cfg: TD3Config, naive: bool = False):
    """``run(n)``: ``n`` updates as the training loop runs them (or as the sota script
    builds them, ``naive``), sampling from the replay buffer."""
    buffer, update = _torchrl_update(cfg, naive)

    def run(n: int) -> None:
        for i in range(n):
            update(buffer.sample(), (i + 1) % cfg.policy_delay == 0)

    return run


UPDATE_ROUNDS_PER_REPEAT = 10
"""Rounds of the update timing per ``--repeats``: short rounds, many of them, so that the
median of the paired ratios sees through this machine's spells (one of 3 long rounds moved
the ratio by 0.3 from run to run)."""


def paired_medians(times: dict[str, list[float]], reference: str) -> dict[str, tuple]:
    """Per loop, from its times (s per unit of work) in the same rounds as the others':
    ``(median rate over rounds, median over rounds of its time / the reference's time in
    that round)``. Pairing within a round cancels a slow spell that hits every loop of the
    round; the median ignores a round that a spell hit half-way."""
    base = times[reference]
    return {
        name: (
            statistics.median(1.0 / t for t in values),
            statistics.median(t / b for t, b in zip(values, base, strict=True)),
        )
        for name, values in times.items()
    }


def update_rates(cfg: TD3Config, updates: int, rounds: int) -> dict[str, tuple]:
    """``paired_medians`` of the reference (``"torch"``), the training loop's update
    (``"ours"``), the naive one (``"naive"``) and the training loop's in bfloat16
    (``"ours_bf16"``, ``matmul_dtype``): ``rounds`` rounds (after one warm-up), each
    timing ``updates`` of each in turn; rates in updates/s."""
    loops = {
        "torch": reference_update_loop(cfg),
        "ours": torchrl_update_loop(cfg),
        "naive": torchrl_update_loop(cfg, True),
        "ours_bf16": torchrl_update_loop(cfg.replace(matmul_dtype="bfloat16")),
    }
    for run in loops.values():
        run(max(updates // 10, 4))
    times: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(rounds):
        for name, run in loops.items():
            start = time.perf_counter()
            run(updates)
            times[name].append((time.perf_counter() - start) / updates)
    return paired_medians(times, "torch")


# -- frames/s: the training loop and SB3 ---------------------------------------------------
def time_training_frames(cfg: TD3Config, frames: int, fill: int = 1000) -> float:
    """Real env steps/s of the loop's collect-store-update cycle once learning runs: the
    buffer first gets about ``fill`` random steps (not timed), then about ``frames`` steps
    (whole collector batches of ``cfg.frames_per_batch``) are timed."""
    per_batch = cfg.frames_per_batch
    fill = -(-fill // per_batch) * per_batch
    frames = -(-frames // per_batch) * per_batch
    cfg = cfg.replace(init_random_frames=fill, frames=fill + frames)
    env_config = cfg.env_config()
    actor, qvalue, explore = F.make_agent(cfg, env_config)
    loss, updater = F.make_loss(cfg, actor, qvalue, env_config)
    update = make_update(loss, *F.make_optimizers(cfg, loss), updater)
    buffer = F.make_replay_buffer(cfg)
    if cfg.collector_process:
        collector = F.make_process_collector(
            cfg, env_config, explore, fill + frames, cfg.seed, init_random_frames=fill
        )
    else:
        if cfg.num_envs == 1:
            env = F.make_env(env_config, cfg.action_repeat, None, cfg.critic_sees_person)
        else:
            env = F.make_batched_env(env_config, cfg.num_envs)
        env.set_seed(cfg.seed)
        collector = F.make_collector(cfg, env, explore, fill + frames, init_random_frames=fill)
    state = {"frames": 0, "updates": 0}
    start = None
    for batch in collector:
        batch = batch.reshape(-1)
        state["frames"] += batch.numel()
        learn_from_batch(batch, buffer, update, state, cfg)
        if state["frames"] == fill:
            start = time.perf_counter()
    elapsed = time.perf_counter() - start
    collector.shutdown()
    return frames / elapsed


def time_sb3_frames(
    cfg: TD3Config, frames: int, fill: int = 1000, n_envs: int = 1, bfloat16: bool = False
):
    """Stable-Baselines3's TD3 on the Gymnasium face: same nets, batch, one update per step,
    Gaussian exploration noise of the same std; frames/s, None if SB3 is not installed.
    ``n_envs`` > 1: on SB3's ``DummyVecEnv`` of that many envs, as many updates after each
    vector step as it collected (``gradient_steps=-1``), so still one update per frame.
    ``bfloat16``: its gradient steps under CPU autocast (SB3 has no precision option; this
    is the like-for-like reference for ``matmul_dtype="bfloat16"``, its critics' output
    layers in bfloat16 too)."""
    try:
        from stable_baselines3 import TD3
        from stable_baselines3.common.noise import NormalActionNoise
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        return None
    from fa_marl.envs import robot_env

    if n_envs == 1:
        env = robot_env(cfg.env_config())
    else:
        env = DummyVecEnv([lambda: robot_env(cfg.env_config()) for _ in range(n_envs)])
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=cfg.actor_lr,
        buffer_size=fill + frames,
        learning_starts=fill,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=1,
        gradient_steps=1 if n_envs == 1 else -1,
        policy_delay=cfg.policy_delay,
        target_policy_noise=cfg.policy_noise,
        target_noise_clip=cfg.noise_clip,
        action_noise=NormalActionNoise(np.zeros(2), cfg.exploration_std * np.ones(2)),
        policy_kwargs={"net_arch": list(cfg.hidden_sizes)},
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    if bfloat16:
        model.train = _under_bf16_autocast(model.train)
    model.learn(fill)
    start = time.perf_counter()
    model.learn(frames, reset_num_timesteps=False)
    return frames / (time.perf_counter() - start)


def _under_bf16_autocast(train):
    """SB3's gradient steps (``TD3.train``) under CPU bfloat16 autocast; its action
    selection stays float32 (it converts actions to numpy, which has no bfloat16), as our
    collection does."""

    def train_bf16(*args, **kwargs):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return train(*args, **kwargs)

    return train_bf16


def frame_rates(cfg: TD3Config, frames: int, rounds: int) -> dict[str, tuple]:
    """Per loop, ``(median frames/s, median paired time ratio)`` over ``rounds`` rounds in
    which all are measured in turn: the loop in process (``"ours"``), with
    ``collector_process`` (``"process"``), on ``BATCHED`` envs (``"batched"``), SB3 on one env
    (``"sb3"``) and on a vector of ``BATCHED.num_envs`` envs (``"sb3_batched"``). The ratios
    are against ``"sb3"``, except ``"batched"``'s, which is against ``"sb3_batched"``, the
    same number of envs. In bfloat16 (``matmul_dtype``) the loop in process (``"ours_bf16"``,
    its ratio against ``"sb3"``) and SB3 under autocast (``"sb3_bf16"``), whose ratio is
    ``"ours_bf16"``'s against it (``"ours_bf16_vs_sb3_bf16"``). Without SB3 installed: our
    loops, ratios against ``"ours"``."""
    n = BATCHED.num_envs
    bf16 = cfg.replace(matmul_dtype="bfloat16")
    loops = {
        "sb3": lambda: time_sb3_frames(cfg, frames),
        "sb3_batched": lambda: time_sb3_frames(cfg, frames, n_envs=n),
        "sb3_bf16": lambda: time_sb3_frames(cfg, frames, bfloat16=True),
        "ours": lambda: time_training_frames(cfg, frames),
        "process": lambda: time_training_frames(cfg.replace(collector_process=True), frames),
        "batched": lambda: time_training_frames(BATCHED, frames),
        "ours_bf16": lambda: time_training_frames(bf16, frames),
    }
    times: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(rounds):
        for name, measure in loops.items():
            rate = measure()
            if rate is not None:
                times[name].append(1.0 / rate)
    if not times["sb3"]:
        del times["sb3"], times["sb3_batched"], times["sb3_bf16"]
        return paired_medians(times, "ours")
    vector = {key: times.pop(key) for key in ("sb3_batched", "batched")}
    same_precision = {"sb3_bf16": times.pop("sb3_bf16"), "ours_bf16": times["ours_bf16"]}
    low = paired_medians(same_precision, "sb3_bf16")
    return {
        **paired_medians(times, "sb3"),
        **paired_medians(vector, "sb3_batched"),
        "sb3_bf16": low["sb3_bf16"],
        "ours_bf16_vs_sb3_bf16": low["ours_bf16"],
    }


@register_benchmark("td3")
def bench_td3(steps: int = 2000, repeats: int = 3) -> list[Figure]:
    """TD3 updates/s (TorchRL vs plain PyTorch) and frames/s (vs SB3), 256x256, batch 256."""
    cfg = TD3Config()
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        updates = max(steps // 40, 20)
        rates = update_rates(cfg, updates, repeats * UPDATE_ROUNDS_PER_REPEAT)
        frames = frame_rates(cfg, max(steps // 4, 200), repeats)
    finally:
        torch.set_num_threads(threads)
    label = f"{'x'.join(map(str, cfg.hidden_sizes))}, batch {cfg.batch_size}, {cfg.threads} thread"
    paired = " (median of paired rounds)"
    updates_table = (  # (name, text, loop, 0: its rate or 1: its time ratio)
        ("torch_td3_updates_per_s", f"TD3 update, plain PyTorch REFERENCE ({label})", "torch", 0),
        ("td3_updates_per_s", f"TD3 update, TorchRL TD3Loss as trained ({label})", "ours", 0),
        (
            "td3_update_ratio_vs_torch",
            "  TorchRL update time / plain PyTorch's" + paired,
            "ours",
            1,
        ),
        ("td3_naive_updates_per_s", "TD3 update, TorchRL as the sota script builds it", "naive", 0),
        (
            "td3_bf16_updates_per_s",
            "TD3 update as trained, matmul_dtype=bfloat16 (hidden layers under autocast)",
            "ours_bf16",
            0,
        ),
        (
            "td3_bf16_update_ratio_vs_torch",
            "  bfloat16 update time / plain PyTorch's float32" + paired,
            "ours_bf16",
            1,
        ),
    )
    figures = [
        Figure(name, text, rates[key][index], "x" if index else "updates/s")
        for name, text, key, index in updates_table
    ]
    frames_table = [  # (name, text, loop)
        ("td3_frames_per_s", "TD3 training loop, goal mode, 1 update per step", "ours"),
        (
            "td3_process_frames_per_s",
            "TD3 training loop, env in a collector process (collector_process)",
            "process",
        ),
        (
            "td3_batched_frames_per_s",
            f"TD3 training loop, goal mode, {BATCHED.num_envs} batched envs, 1 update per step",
            "batched",
        ),
        ("td3_bf16_frames_per_s", "TD3 training loop, one env, matmul_dtype=bfloat16", "ours_bf16"),
    ]
    ratios = []  # (name, text, loop): SB3's time over the loop's, i.e. frames/s over SB3's
    if "sb3" in frames:
        frames_table += [
            ("sb3_td3_frames_per_s", "Stable-Baselines3 TD3, same env, nets, batch, ratio", "sb3"),
            (
                "sb3_td3_batched_frames_per_s",
                f"Stable-Baselines3 TD3, {BATCHED.num_envs} envs (DummyVecEnv), same ratio",
                "sb3_batched",
            ),
            (
                "sb3_td3_bf16_frames_per_s",
                "Stable-Baselines3 TD3, one env, its gradient steps under bfloat16 autocast",
                "sb3_bf16",
            ),
        ]
        ratios = [
            ("td3_frames_ratio_vs_sb3", "  TorchRL loop frames/s / SB3's", "ours"),
            (
                "td3_process_frames_ratio_vs_sb3",
                "  TorchRL loop with a collector process, frames/s / SB3's",
                "process",
            ),
            (
                "td3_batched_frames_ratio_vs_sb3_batched",
                f"  TorchRL loop on batched envs, frames/s / SB3's on {BATCHED.num_envs} envs",
                "batched",
            ),
            (
                "td3_bf16_frames_ratio_vs_sb3",
                "  TorchRL loop in bfloat16, frames/s / SB3's (float32, as SB3 runs)",
                "ours_bf16",
            ),
            (
                "td3_bf16_frames_ratio_vs_sb3_bf16",
                "  TorchRL loop in bfloat16, frames/s / SB3's under bfloat16 autocast",
                "ours_bf16_vs_sb3_bf16",
            ),
        ]
    figures += [Figure(name, text, frames[key][0], "frames/s") for name, text, key in frames_table]
    figures += [Figure(name, text + paired, 1 / frames[key][1], "x") for name, text, key in ratios]
    return figures
