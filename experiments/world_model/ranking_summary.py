"""One line per ranking file of ``dream_reward_ranking.py``: its Ms' dream/real Spearman
correlations over the dream settings, beside the real returns' own ceiling.

    python experiments/world_model/ranking_summary.py RANKING.json [RANKING.json ...]

Per file: the run, the temperature, the dreams per candidate and the dream's kinematics
where the file records them (files written before 2026-12-24's last runs may lack the
dreams and the temperature: "-"; files before ``--kinematics`` existed dreamed with it off),
the Spearman correlation of every setting (reward, starts, steps, in the file's order), their
mean, how many are positive and how many reach 0.6, and the real returns' split-half
Spearman stepped up to all their scenarios (``split_half_spearman``; a dream that knew each
candidate's true mean would correlate with the real means at about its square root).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fa_marl.algos.world_model.cmaes import split_half_spearman


def summary(path: Path) -> dict:
    """The figures of one ranking file (see the module's docstring)."""
    data = json.loads(path.read_text())
    rhos = np.array([s["spearman"] for s in data["settings"]])
    _, whole = split_half_spearman(np.asarray(data["real_returns"]))
    return {
        "file": path.name,
        "run": data["run"],
        "temperature": data.get("temperature"),
        "rollouts": data.get("rollouts"),
        "kinematics": data.get("kinematics", "off")
        + (" + constant person" if data.get("person", "drawn") != "drawn" else ""),
        "spearman": rhos.tolist(),
        "mean": float(rhos.mean()),
        "positive": int((rhos > 0).sum()),
        "at_least_0.6": int((rhos >= 0.6).sum()),
        "settings": len(rhos),
        "real_ceiling": float(np.sqrt(max(whole, 0.0))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", type=Path, nargs="+")
    args = parser.parse_args()
    print(
        "| file | temperature | dreams | kinematics | Spearman per setting | mean | > 0 "
        "| >= 0.6 | real ceiling |"
    )
    print("|---|---:|---:|---|---|---:|---:|---:|---:|")
    for path in args.files:
        s = summary(path)
        cells = " ".join(f"{r:+.2f}" for r in s["spearman"])
        t = "-" if s["temperature"] is None else f"{s['temperature']:g}"
        print(
            f"| {s['file']} | {t} | {s['rollouts'] or '-'} | {s['kinematics']} | {cells} | "
            f"{s['mean']:+.2f} | "
            f"{s['positive']}/{s['settings']} | {s['at_least_0.6']} | {s['real_ceiling']:.2f} |"
        )


if __name__ == "__main__":
    main()
