"""Predictor evaluation: HINN against constant velocity (CV) and constant turn rate and velocity
(CTRV) on one dataset split, overall, per route type, and near obstacles vs in open space.

Errors are Euclidean position errors (m) in the person's frame. With predictions only at the
horizons ``H = (0.5, 1.0, 2.0)`` s, ``fde@h`` is the error at horizon h and ``ade@h`` the mean
error over the predicted horizons up to and including h (so ``ade@0.5 == fde@0.5``). CV and
CTRV use the same sample's measured (v, w) as the HINN's input.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.algos.predictors import ctrv_predict, cv_predict, errors_at_horizons
from fa_marl.config import ROUTE_TYPES

PREDICTORS = ("hinn", "cv", "ctrv")
CURVE_ROUTES = ("left_curve", "right_curve")


def hkey(h: float) -> str:
    """The JSON key of a horizon: "0.5", "1.0", "2.0"."""
    return str(float(h))


def split_arrays(td) -> dict[str, np.ndarray]:
    """A dataset split (TensorDict) as numpy arrays."""
    from fa_marl.hinn.dataset import FIELDS

    return {key: np.asarray(td[key].numpy()) for key in FIELDS}


def predict(name: str, arrays: dict[str, np.ndarray], horizons, hinn=None) -> np.ndarray:
    """Predicted positions (N, H, 2) of predictor ``name`` for a split's samples."""
    horizons = np.asarray(horizons, dtype=float)
    if name == "cv":
        return cv_predict(arrays["v"].astype(float), horizons)[..., :2]
    if name == "ctrv":
        return ctrv_predict(arrays["v"].astype(float), arrays["w"].astype(float), horizons)[..., :2]
    if name == "hinn":
        if hinn is None:
            raise ValueError("predictor 'hinn' needs a HinnPredictor")
        feats = arrays["features"]
        out = [hinn.predict(feats[i : i + 4096]) for i in range(0, len(feats), 4096)]
        return np.concatenate(out)[..., :2] if out else np.zeros((0, len(horizons), 2))
    raise ValueError(f"unknown predictor {name!r}; known: {PREDICTORS}")


def _summary(errors: np.ndarray, horizons) -> dict[str, Any]:
    """{n, "<h>": {ade, fde}} for errors (N, H)."""
    out: dict[str, Any] = {"n": int(len(errors))}
    for j, h in enumerate(horizons):
        if len(errors) == 0:
            out[hkey(h)] = {"ade": None, "fde": None}
            continue
        out[hkey(h)] = {
            "ade": float(errors[:, : j + 1].mean()),
            "fde": float(errors[:, j].mean()),
        }
    return out


def _groups(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    route = arrays["route_type"]
    groups = {"overall": np.ones(len(route), bool)}
    for i, name in enumerate(ROUTE_TYPES):
        groups[name] = route == i
    groups["curve"] = np.isin(route, [ROUTE_TYPES.index(r) for r in CURVE_ROUTES])
    groups["near_obstacle"] = arrays["near_obstacle"].astype(bool)
    groups["open"] = ~groups["near_obstacle"]
    return groups


def _episode_bootstrap_ratio(num, den, episodes, n_boot=1000, seed=0) -> list[float]:
    """95% CI of mean(num)/mean(den), resampling whole episodes."""
    ids, inverse = np.unique(episodes, return_inverse=True)
    s_num = np.bincount(inverse, weights=num)
    s_den = np.bincount(inverse, weights=den)
    rng = np.random.default_rng(seed)
    picks = rng.integers(len(ids), size=(n_boot, len(ids)))
    ratios = s_num[picks].sum(1) / np.maximum(s_den[picks].sum(1), 1e-12)
    return [float(np.quantile(ratios, 0.025)), float(np.quantile(ratios, 0.975))]


def prediction_report(dataset, hinn, split: str = "test") -> dict[str, Any]:
    """ADE/FDE of every predictor and horizon on ``split``, overall and per group, and the
    issue's acceptance checks (HINN FDE@1.0 <= 0.8 x CTRV overall; below CV and CTRV on the
    curve and zig-zag routes)."""
    arrays = split_arrays(dataset.split(split))
    horizons = [float(h) for h in dataset.metadata["horizons_s"]]
    true_xy = arrays["target"][..., :2].astype(float)
    groups = _groups(arrays)
    report: dict[str, Any] = {
        "split": split,
        "dataset": str(dataset.path),
        "n_samples": int(len(true_xy)),
        "n_episodes": int(len(np.unique(arrays["episode"]))),
        "horizons_s": horizons,
        "definitions": {
            "fde@h": "mean Euclidean position error (m) at horizon h",
            "ade@h": "mean Euclidean error over the predicted horizons <= h (m)",
            "near_obstacle": "person surface within "
            f"{dataset.metadata['near_obstacle_distance_m']} m of an obstacle or wall surface",
            "curve": "left_curve and right_curve together",
        },
        "predictors": {},
    }
    errors = {}
    for name in PREDICTORS:
        pred = predict(name, arrays, horizons, hinn)
        errors[name] = errors_at_horizons(pred, true_xy)
        report["predictors"][name] = {
            group: _summary(errors[name][mask], horizons) for group, mask in groups.items()
        }
    j1 = horizons.index(1.0) if 1.0 in horizons else len(horizons) - 1
    key = hkey(horizons[j1])
    fde = {p: report["predictors"][p]["overall"][key]["fde"] for p in PREDICTORS}
    ratio = fde["hinn"] / fde["ctrv"]
    per_route = {}
    for group in (*CURVE_ROUTES, "curve", "zigzag"):
        vals = {p: report["predictors"][p][group][key]["fde"] for p in PREDICTORS}
        if any(v is None for v in vals.values()):
            per_route[group] = None
            continue
        per_route[group] = bool(vals["hinn"] < min(vals["cv"], vals["ctrv"]))
    report["criteria"] = {
        "horizon_s": horizons[j1],
        "hinn_over_ctrv_fde_overall": ratio,
        "hinn_over_ctrv_fde_overall_ci95_episode_bootstrap": _episode_bootstrap_ratio(
            errors["hinn"][:, j1], errors["ctrv"][:, j1], arrays["episode"]
        ),
        "hinn_over_cv_fde_overall": fde["hinn"] / fde["cv"],
        "ratio_at_most_0.8": bool(ratio <= 0.8),
        "hinn_below_cv_and_ctrv": per_route,
        "all_pass": bool(ratio <= 0.8) and all(v for v in per_route.values() if v is not None),
    }
    return report


def write_report(report: dict, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``prediction.json`` and ``prediction.png`` into ``out_dir``."""
    from fa_marl.common.files import atomic_write_json

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / "prediction.json"
    atomic_write_json(json_path, report)
    png_path = out_dir / "prediction.png"
    plot_report(report, png_path)
    return json_path, png_path


def plot_report(report: dict, path: str | os.PathLike) -> None:
    """One panel per horizon: FDE of each predictor per group (bars), ADE as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizons = report["horizons_s"]
    groups = ["overall", *ROUTE_TYPES, "near_obstacle", "open"]
    fig, axes = plt.subplots(1, len(horizons), figsize=(5.5 * len(horizons), 4.2), sharey=False)
    axes = np.atleast_1d(axes)
    width = 0.8 / len(PREDICTORS)
    x = np.arange(len(groups))
    for ax, h in zip(axes, horizons):
        key = hkey(h)
        for i, name in enumerate(PREDICTORS):
            res = report["predictors"][name]
            fde = [res[g][key]["fde"] or 0.0 for g in groups]
            ade = [res[g][key]["ade"] or 0.0 for g in groups]
            pos = x + (i - (len(PREDICTORS) - 1) / 2) * width
            ax.bar(pos, fde, width, label=f"{name} FDE")
            ax.plot(pos, ade, "k.", markersize=4, label="ADE" if i == 0 else None)
        ax.set_xticks(x, [g.replace("_", "\n") for g in groups], fontsize=8)
        ax.set_title(f"horizon {h:g} s ({report['split']} split, n={report['n_samples']})")
        ax.set_ylabel("displacement error (m)")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def format_table(report: dict) -> str:
    """The report as a markdown table: rows group x predictor, columns ADE/FDE per horizon."""
    horizons = report["horizons_s"]
    head = "| group | predictor | n | " + " | ".join(
        f"ADE@{hkey(h)} | FDE@{hkey(h)}" for h in horizons
    )
    lines = [head + " |", "|" + "---|" * (3 + 2 * len(horizons))]
    groups = ["overall", *ROUTE_TYPES, "curve", "near_obstacle", "open"]
    for g in groups:
        for name in PREDICTORS:
            res = report["predictors"][name][g]
            cells = []
            for h in horizons:
                v = res[hkey(h)]
                cells += [_fmt(v["ade"]), _fmt(v["fde"])]
            lines.append(f"| {g} | {name} | {res['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def load_report(path: str | os.PathLike) -> dict:
    return json.loads(Path(path).read_text())
