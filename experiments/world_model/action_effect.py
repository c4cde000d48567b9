"""Does M respond to C's action? Two checks on a run's last M.

    python experiments/world_model/action_effect.py RUN_DIR

1. From 256 real mid-episode states of the run's data (the LSTM teacher-forced up to
   there), M rolls 20 steps (2 s) with its mixture mean under each of three constant goals
   (1.5 m ahead of, behind and left of the person); the newest robot position of the
   predicted latents (person frame, m) is compared. The real navigation stack drives the
   robot to the goal at up to its top speed (0.8 m/s), so in reality the three cases end
   metres apart.
2. The observation's ``previous_action`` field after step t IS a_t, which M reads as input:
   M's one-step prediction of it (teacher forced, every step of the data) against copying
   the last latent. A model that reads its action input predicts it almost exactly.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_controllers import load_run, mid_episode_states  # noqa: E402

from fa_marl.algos.world_model.data import concatenate  # noqa: E402
from fa_marl.algos.world_model.train import load_rounds, sequences  # noqa: E402
from fa_marl.envs.observation import robot_layout  # noqa: E402

GOALS = {
    "goal 1.5 m ahead": (0.3, 0.0),
    "goal 1.5 m behind": (-0.3, 0.0),
    "goal 1.5 m left": (0.0, 0.3),
}


@torch.no_grad()
def main() -> None:
    torch.set_num_threads(1)
    run = Path(sys.argv[1])
    cfg, env_config, lidar, vae, m, rounds = load_run(run)
    fields = robot_layout(env_config).slices
    offset = cfg.latent_size  # z = [V's latent, the relative state]
    newest = fields["robot_history"].stop - 2  # the newest robot (x, y) sample
    robot_xy = [offset + newest, offset + newest + 1]
    prev = fields["previous_action"]
    prev_idx = list(range(offset + prev.start, offset + prev.stop))

    batch = sequences(vae, concatenate(load_rounds(run, rounds, lidar.stop)), lidar, 0, False)
    z0, h0, c0 = mid_episode_states(m, batch)
    ends = {}
    for name, a in GOALS.items():
        z, h, c = z0.clone(), h0.clone(), c0.clone()
        act = torch.tensor(a).expand(len(z), 2)
        for _ in range(20):
            out = m.step(z, act, h, c)
            h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
            z = m.advance(z, m.expected_delta(out))
        ends[name] = z[:, robot_xy] * env_config.position_scale
        shown = [round(v, 2) for v in ends[name].mean(0).tolist()]
        print(f"{name}: mean predicted robot position after 2 s (person frame, m) {shown}")
    names = list(ends)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            d = (ends[names[i]] - ends[names[j]]).norm(dim=1).mean()
            print(f"  mean separation, {names[i]} vs {names[j]}: {d:.3f} m")

    lat, act, mask = batch["latent"], batch["action"], batch["mask"]
    h, c = m.initial_state(lat.shape[0])
    errors, copies = [], []
    for t in range(lat.shape[1]):
        out = m.step(lat[:, t], act[:, t], h, c)
        h, c = out["next", "recurrent_state_h"], out["next", "recurrent_state_c"]
        pred = m.advance(lat[:, t], m.expected_delta(out))
        target = batch["next_latent"][:, t]
        errors.append(((pred - target)[:, prev_idx] ** 2).mean(-1))
        copies.append(((lat[:, t] - target)[:, prev_idx] ** 2).mean(-1))
    keep = mask.bool()
    err = torch.stack(errors, 1)[keep].mean().item()
    copy = torch.stack(copies, 1)[keep].mean().item()
    print(f"previous_action one step ahead (= the action M reads): MSE {err:.4f}, copy {copy:.4f}")


if __name__ == "__main__":
    main()
