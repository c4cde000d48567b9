"""Mutation score per module from a finished mutmut 3 run (run in the mutmut work folder).

    python tools/mutation/report.py --triage docs/mutation/triage.md --out survivors.txt
    python tools/mutation/report.py --set-modules fa_marl/envs/reward.py ...   # edit config

Score = killed / (all mutants - equivalent ones), per module; "killed" counts mutants a test
failed on or that timed out; survivors include mutants no selected test covers. Equivalent
mutants are the names listed in the triage file as "equivalent" (one per line:
`` `NAME` `` ... equivalent ...).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

KILLED = {"killed", "timeout"}


def set_modules(modules: list[str]) -> None:
    path = Path("pyproject.toml")
    text = path.read_text()
    listed = ",\n".join(f'    "{m}"' for m in modules)
    text, n = re.subn(r"only_mutate = \[[^\]]*\]", f"only_mutate = [\n{listed},\n]", text)
    if n != 1:
        sys.exit("pyproject.toml: no [tool.mutmut] only_mutate list")
    path.write_text(text)


def results() -> dict[str, str]:
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    status = {}
    for line in out.splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep and "__mutmut_" in name:
            status[name] = state.strip()
    return status


def module_of(name: str) -> str:
    # fa_marl.envs.reward.x_lbgp_reward__mutmut_3, fa_marl.envs.world.xǁWorldǁstep__mutmut_1
    head = re.split(r"\.x[_ǁ]", name, maxsplit=1)[0]
    return head.replace(".", "/") + ".py"


def equivalents(triage: Path | None) -> set[str]:
    if triage is None or not triage.exists():
        return set()
    names = set()
    for line in triage.read_text().splitlines():
        if "equivalent" in line.lower():
            names.update(re.findall(r"`([^`]*__mutmut_\d+)`", line))
    return names


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--set-modules", nargs="+")
    parser.add_argument("--triage", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.set_modules:
        set_modules(args.set_modules)
        return
    status = results()
    equivalent = equivalents(args.triage)
    per_module: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    survivors = []
    for name, state in sorted(status.items()):
        row = per_module[module_of(name)]
        row["all"] += 1
        if state in KILLED:
            row["killed"] += 1
        elif state == "not checked":  # an interrupted run: left out of the score
            row["unchecked"] += 1
        elif name in equivalent:
            row["equivalent"] += 1
        else:
            row["survived"] += 1
            survivors.append((name, state))
    print(f"{'module':34s} {'mutants':>7s} {'killed':>7s} {'equiv':>6s} {'left':>8s} {'score':>6s}")
    total = defaultdict(int)
    for module, row in sorted(per_module.items()):
        for k, v in row.items():
            total[k] += v
        denom = row["all"] - row["equivalent"] - row["unchecked"]
        score = row["killed"] / denom if denom else float("nan")
        print(
            f"{module:34s} {row['all']:7d} {row['killed']:7d} {row['equivalent']:6d} "
            f"{row['survived']:8d} {score:6.1%}"
        )
    denom = total["all"] - total["equivalent"] - total["unchecked"]
    if total["unchecked"]:
        print(f"({total['unchecked']} mutants not checked: the run was interrupted)")
    if denom:
        print(
            f"{'all':34s} {total['all']:7d} {total['killed']:7d} {total['equivalent']:6d} "
            f"{total['survived']:8d} {total['killed'] / denom:6.1%}"
        )
    if args.out:
        blocks = []
        for name, state in survivors:
            diff = subprocess.run(
                [sys.executable, "-m", "mutmut", "show", name], capture_output=True, text=True
            ).stdout
            blocks.append(f"## {name} ({state})\n{diff.strip()}\n")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            f"# Surviving mutants ({len(survivors)}), not listed as equivalent in triage\n\n"
            + "\n".join(blocks)
        )
        print(f"survivors written to {args.out}")


if __name__ == "__main__":
    main()
