"""M retrained on a World Model run's round-0 data with the open-loop term, beside the
run's own M: their open-loop errors, and a run folder that holds the new M for
``fitness_repeatability.py`` and ``dream_ranking.py``.

    python experiments/world_model/retrain_m.py runs/wm/eval1-s0 runs/wm-ol/w1 --weight 1.0

M is trained as ``fa-marl train world-model`` trains it in round 0 (the run's config,
data split, V's latents and seeds), plus ``open_loop_loss`` at ``--weight`` over
``--steps``, from a fresh seeded initialisation that is not the run's own: ``--weight 0``
is the control that isolates the open-loop term. The errors printed are
``open_loop_report``'s (k steps ahead from mid-episode states, the LSTM warmed up on the
real history). OUT gets the run's ``config.json`` and ``data/`` and ``checkpoints/best.pt``
with the run's V and C and the new M (C was searched with the old M's hidden state, so with
the new M it is just a controller near the heuristic), and ``m_report.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import torch

from fa_marl.algos.world_model.agent import load_run_parts, to_payload
from fa_marl.algos.world_model.config import WorldModelConfig
from fa_marl.algos.world_model.mdn_rnn import MDNRNN, open_loop_report
from fa_marl.algos.world_model.train import fit_m, load_rounds
from fa_marl.algos.world_model.vae import lidar_slice
from fa_marl.common.files import atomic_torch_save, atomic_write_json
from fa_marl.envs.observation import robot_layout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--weight", type=float, default=1.0, help="open-loop term's weight")
    parser.add_argument("--steps", type=int, default=20, help="open-loop steps")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = WorldModelConfig.from_run(args.run_dir)
    vae, old, shape, params = load_run_parts(args.run_dir)
    env_config = cfg.env_config()
    lidar = lidar_slice(env_config)
    rounds = load_rounds(args.run_dir, 1, robot_layout(env_config).size)
    cfg = cfg.replace(rnn_open_loop_weight=args.weight, rnn_open_loop_steps=args.steps)
    torch.manual_seed(cfg.seed)  # a fresh M: compare with --weight 0, not the run's own M
    m = MDNRNN(old.latent, old.action, old.hidden, old.mixtures, old.head_width)
    start = time.perf_counter()
    rows, val_b = fit_m(
        cfg,
        m,
        vae,
        rounds,
        lidar,
        0,
        progress=lambda row: print(
            f"epoch {row['epoch']}: val loss {row['val_loss']:.3f}", end="\r", flush=True
        ),
    )
    seconds = time.perf_counter() - start
    reports = {
        f"retrained, weight {args.weight}": open_loop_report(m, val_b),
        "the run's own": open_loop_report(old, val_b),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "checkpoints").mkdir(exist_ok=True)
    config = json.loads((args.run_dir / "config.json").read_text())
    config["train_config"]["rnn_open_loop_weight"] = args.weight  # what this M trained with
    config["train_config"]["rnn_open_loop_steps"] = args.steps
    atomic_write_json(args.out / "config.json", config)
    shutil.copytree(args.run_dir / "data", args.out / "data", dirs_exist_ok=True)
    atomic_torch_save(
        to_payload(cfg.mode, vae, m, shape, params.numpy()), args.out / "checkpoints" / "best.pt"
    )
    record = {"run": str(args.run_dir), "weight": args.weight, "steps": args.steps}
    record.update({"epochs": len(rows), "seconds": round(seconds), "reports": reports})
    atomic_write_json(args.out / "m_report.json", record)
    print(f"\n{len(rows)} epochs, {seconds:.0f} s")
    print("| M | NLL/step | k1 | k5 | k10 | k20 MSE | copying, k20 | reward RMSE |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, r in reports.items():
        print(
            f"| {name} | {r['nll_per_step']:.1f} | {r['k1_mse']:.4f} | {r['k5_mse']:.4f} | "
            f"{r['k10_mse']:.4f} | {r['k20_mse']:.4f} | {r['k20_copy_mse']:.4f} | "
            f"{r['reward_rmse']:.3f} |"
        )


if __name__ == "__main__":
    main()
