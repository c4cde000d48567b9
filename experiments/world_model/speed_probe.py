"""What M misses under a goal behind the person: the robot's speed (item 11 of the README).

    python experiments/world_model/speed_probe.py RUN_DIR [RUN_DIR ...] [--episodes 20]

Per run (a World Model run whose last checkpoint holds V and M):

1. a goal 1.5 m behind the person, held 3 s after 2 s of the heuristic's goal, on the first
   ``--episodes`` of ``m_diagnostics.py``'s scenarios (those that last that long): the mean
   change per step of robot_0's measured speed (a fraction of its top speed) over steps
   2-10 under the goal, in the real env, predicted by M from the real history (teacher
   forcing: each step from the real step before it) and in M's dream (its own mixture
   means from the real state at the goal's start);
2. in the run's round-0 data: the share of steps whose speed change is 0 (to 0.001), the
   most common changes, and the moments a random goal at least 1.25 m behind the person
   and within 1.5 m of its line began while the robot was above 0.8 of its top speed and at
   most 0.5 m behind the person;
3. how predictable the speed's one-step change is at all: an MLP (two tanh layers of 256)
   fitted to it alone from (z_t, a_t) on the run's training episodes, R^2 on its held-out
   ones after 20, 40 and 60 epochs (seed 0), beside M's own (``m_diagnostics.one_step_r2``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from m_diagnostics import HEURISTIC_GOAL, WARMUP, one_step_r2  # noqa: E402

from fa_marl.algos.world_model.dream import predict  # noqa: E402
from fa_marl.algos.world_model.latent_reward import LatentReward  # noqa: E402
from fa_marl.algos.world_model.train import (  # noqa: E402
    load_rounds,
    load_run_models,
    sequences,
    split_rounds,
)
from fa_marl.algos.world_model.vae import latent, lidar_slice  # noqa: E402
from fa_marl.envs import robot_env  # noqa: E402
from fa_marl.envs.observation import robot_layout  # noqa: E402

BEHIND = (-1.5, 0.0)  #: the goal, m, person's frame
STEPS = 30  #: steps under the goal each scenario must last


def speed_under_goal(cfg, vae, m, episodes: int) -> dict:
    """Mean speed change per step over steps 2-10 under ``BEHIND``: real, teacher-forced,
    dream; and the real speed at steps 1 and 10."""
    env_config = cfg.env_config()
    lidar = lidar_slice(env_config)
    speed = vae.latent + robot_layout(env_config).slices["robot_velocity"].start
    heuristic = np.asarray(HEURISTIC_GOAL, np.float32) / env_config.goal_range
    goal = np.asarray(BEHIND, np.float32) / env_config.goal_range
    env = robot_env(env_config)
    real, forced, dreamed = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=5_000 + episode)
        history, actions = [obs], []
        for action in [heuristic] * WARMUP + [goal] * STEPS:
            obs, _, terminated, truncated, _ = env.step(action)
            history.append(obs)
            actions.append(action)
            if terminated or truncated:
                break
        if len(actions) < WARMUP + STEPS:
            continue
        with torch.no_grad():
            z = latent(vae, torch.as_tensor(np.stack(history)), lidar)
            out = m.sequences(z[None, :-1], torch.as_tensor(np.stack(actions))[None])
            next_forced = m.advance(z[None, :-1], m.expected_delta(out))[0]
            h, c = m.initial_state(1)
            for k in range(WARMUP):
                step = m.step(z[k : k + 1], torch.as_tensor(heuristic)[None], h, c)
                h, c = step["next", "recurrent_state_h"], step["next", "recurrent_state_c"]
            held = torch.as_tensor(goal).expand(1, STEPS, 2).contiguous()
            future = predict(m, z[WARMUP : WARMUP + 1], held, state=(h, c))["latents"][0]
        real.append(z[WARMUP + 1 : WARMUP + STEPS + 1, speed].numpy())
        forced.append(next_forced[WARMUP : WARMUP + STEPS, speed].numpy())
        dreamed.append(future[:, speed].numpy())
    scenarios = len(real)
    real, forced, dreamed = (np.mean(x, 0) for x in (real, forced, dreamed))
    # index t is step t + 1 under the goal; forced[t] is predicted from the real step t
    return {
        "scenarios": scenarios,
        "real": float(np.mean(real[1:10] - real[0:9])),
        "teacher_forced": float(np.mean(forced[1:10] - real[0:9])),
        "dream": float(np.mean(dreamed[1:10] - dreamed[0:9])),
        "real_speed_steps_1_10": (float(real[0]), float(real[9])),
    }


def data_speed_changes(cfg, episodes) -> dict:
    """Round 0's speed changes: the zero share, the commonest values, the switch moments."""
    env_config = cfg.env_config()
    slices = robot_layout(env_config).slices
    speed = slices["robot_velocity"].start
    position = LatentReward(env_config, 0)
    changes = np.concatenate([np.diff(o[:, speed]) for o in episodes.observations]).round(3)
    values, counts = np.unique(changes, return_counts=True)
    common = [(float(v), int(n)) for v, n in sorted(zip(values, counts), key=lambda x: -x[1])]
    moments = 0
    for obs, act in zip(episodes.observations, episodes.actions):
        ahead = position.robot_position(torch.as_tensor(obs)).numpy()[:, 0]
        for t in range(1, len(act)):
            began = np.any(act[t] != act[t - 1])
            behind = act[t, 0] < -0.25 and abs(act[t, 1]) < 0.3  # x < -1.25 m, |y| < 1.5 m
            if began and behind and obs[t, speed] > 0.8 and ahead[t] > -0.5:
                moments += 1
    return {
        "steps": len(changes),
        "zero_share": float((changes == 0).mean()),
        "common": common[:9],
        "switch_moments": moments,
    }


def mlp_r2(cfg, vae, rounds, epochs=(20, 40, 60)) -> dict[int, float]:
    """Held-out R^2 of an MLP fitted to the speed's one-step change from (z_t, a_t)."""
    lidar = lidar_slice(cfg.env_config())
    speed = vae.latent + robot_layout(cfg.env_config()).slices["robot_velocity"].start
    train_eps, val_eps = split_rounds(cfg, rounds)

    def rows(eps):
        s = sequences(vae, eps, lidar, seed=0, sample=False)
        mask = s["mask"].bool()
        x = torch.cat([s["latent"], s["action"]], -1)[mask]
        y = (s["next_latent"] - s["latent"])[..., speed][mask]
        return x, y

    (x, y), (xv, yv) = rows(train_eps), rows(val_eps)
    mu, sd, ys = x.mean(0), x.std(0) + 1e-6, y.std()
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 256),
        torch.nn.Tanh(),
        torch.nn.Linear(256, 256),
        torch.nn.Tanh(),
        torch.nn.Linear(256, 1),
    )
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    out = {}
    for epoch in range(1, max(epochs) + 1):
        for batch in torch.randperm(len(x)).split(256):
            loss = ((net((x[batch] - mu) / sd)[:, 0] - y[batch] / ys) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        if epoch in epochs:
            with torch.no_grad():
                p = net((xv - mu) / sd)[:, 0] * ys
            out[epoch] = float(1 - ((p - yv) ** 2).mean() / yv.var())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--episodes", type=int, default=20, help="scenarios for part 1")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run_dir in args.run_dirs:
        cfg, vae, m, _ = load_run_models(run_dir)
        env_config = cfg.env_config()
        rounds = load_rounds(run_dir, 1, robot_layout(env_config).size)
        print(f"== {run_dir}")
        s = speed_under_goal(cfg, vae, m, args.episodes)
        print(
            f"goal {BEHIND} m: speed change per step, steps 2-10: real {s['real']:+.3f}, "
            f"teacher-forced {s['teacher_forced']:+.3f}, dream {s['dream']:+.3f} (real speed "
            f"{s['real_speed_steps_1_10'][0]:.2f} at step 1, {s['real_speed_steps_1_10'][1]:.2f}"
            f" at step 10; {s['scenarios']} scenarios)"
        )
        d = data_speed_changes(cfg, rounds[0])
        common = ", ".join(f"{v:+.3f} ({n})" for v, n in d["common"])
        print(
            f"round 0's {d['steps']} speed changes: 0 on {d['zero_share']:.3f}; commonest "
            f"{common}; moments a goal behind began at speed: {d['switch_moments']}"
        )
        r2 = mlp_r2(cfg, vae, rounds)
        own = one_step_r2(cfg, vae, m, rounds, lidar_slice(env_config))["robot speed"]
        print(
            "held-out R^2 of the speed's one-step change: MLP "
            + ", ".join(f"{v:+.2f} after {k} epochs" for k, v in r2.items())
            + f"; M {own:+.2f}"
        )


if __name__ == "__main__":
    main()
