"""Model-selection runs for the HINN on the VALIDATION split (the test split is never used here).

Usage: python experiments/hinn/ablate.py DATA_DIR OUT_JSON NAME [NAME ...]
Each NAME is one entry of VARIANTS; results (val FDE per predictor/horizon, the HINN/CTRV
ratio at 1 s, best epoch, wall time) are appended to OUT_JSON.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import torch

from fa_marl.hinn.dataset import load_dataset
from fa_marl.hinn.evaluate import prediction_report
from fa_marl.hinn.model import HinnPredictor, ModelConfig, load_checkpoint
from fa_marl.hinn.train import TrainConfig, train

HEADING = ("sin_heading", "cos_heading")
ROBOT = ("robot_x", "robot_y", "robot_sin", "robot_cos", "robot_v", "robot_w")
LIDAR = tuple(f"lidar{j}" for j in range(20))
VARIANTS = {
    "base": ({}, {}),
    "ctrv": ({"residual": "ctrv"}, {}),
    "nohead": ({"exclude": HEADING}, {}),
    "ctrv_nohead": ({"residual": "ctrv", "exclude": HEADING}, {}),
    "ctrv_nohead_wd": ({"residual": "ctrv", "exclude": HEADING}, {"weight_decay": 1e-4}),
    "ctrv_nohead_small": ({"residual": "ctrv", "exclude": HEADING, "hidden": (64, 64)}, {}),
    "ctrv_nohead_nolidar": ({"residual": "ctrv", "exclude": HEADING + LIDAR}, {}),
    "ctrv_nohead_norobot": ({"residual": "ctrv", "exclude": HEADING + ROBOT}, {}),
    "ctrv_nohead_h01": ({"residual": "ctrv", "exclude": HEADING, "heading_length": 0.1}, {}),
    "euclid": ({"loss": "euclid"}, {}),
    "ctrv_euclid": ({"residual": "ctrv", "loss": "euclid"}, {}),
    "ctrv_nohead_euclid": ({"residual": "ctrv", "exclude": HEADING, "loss": "euclid"}, {}),
    "cne_lr3e-4": ({"residual": "ctrv", "exclude": HEADING, "loss": "euclid"}, {"lr": 3e-4}),
    "cne_bs128": ({"residual": "ctrv", "exclude": HEADING, "loss": "euclid"}, {"batch_size": 128}),
    "cne_small": (
        {"residual": "ctrv", "exclude": HEADING, "loss": "euclid", "hidden": (64, 64)},
        {},
    ),
    "cne_wd": ({"residual": "ctrv", "exclude": HEADING, "loss": "euclid"}, {"weight_decay": 1e-5}),
}


def main(data: str, out_json: str, names: list[str]) -> None:
    warnings.filterwarnings("ignore")
    torch.set_num_threads(1)
    ds = load_dataset(data)
    results = json.loads(Path(out_json).read_text()) if Path(out_json).exists() else {}
    for name in names:
        mkw, tkw = VARIANTS[name]
        mc = ModelConfig(features=ds.spec, **mkw)
        tc = TrainConfig(epochs=tkw.pop("epochs", 40), patience=6, threads=1, **tkw)
        ckpt = Path(f"runs/hinn-ablate/{name}.pt")
        t0 = time.perf_counter()
        summary = train(ds, ckpt, model_config=mc, train_config=tc, progress=False)
        report = prediction_report(ds, HinnPredictor(load_checkpoint(ckpt)[0]), "val")
        fde = {
            p: {
                h: round(report["predictors"][p]["overall"][h]["fde"], 4)
                for h in report["predictors"][p]["overall"]
                if h != "n"
            }
            for p in report["predictors"]
        }
        groups = {
            g: round(
                report["predictors"]["hinn"][g]["1.0"]["fde"]
                / report["predictors"]["ctrv"][g]["1.0"]["fde"],
                3,
            )
            for g in ("straight", "curve", "zigzag", "random", "near_obstacle", "open")
        }
        results[name] = {
            "val_ratio_fde1_hinn_ctrv": round(report["criteria"]["hinn_over_ctrv_fde_overall"], 4),
            "val_ratio_by_group": groups,
            "val_fde": fde,
            "best_epoch": summary["best_epoch"],
            "best_val_loss": summary["best_val_loss"],
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        print(name, json.dumps(results[name]), flush=True)
        Path(out_json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
