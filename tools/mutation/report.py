"""Mutation score per module from a finished mutmut 3 run (run in the mutmut work folder).

    python tools/mutation/report.py --triage docs/mutation/triage.md --out survivors.txt
    python tools/mutation/report.py --set-modules fa_marl/envs/lidar.py \
        --selections tools/mutation/selections.toml          # edit the work copy's config
    python tools/mutation/report.py --workdirs /tmp/fa-marl-mutation/* --triage ... --out ...

Score = killed / (all mutants - equivalent ones), per module; "killed" counts mutants a test
failed on, that timed out or that crashed the test process; survivors include mutants no
selected test covers. Equivalent mutants are the names listed in the triage file as
equivalent (one per line: ``- `NAME`: equivalent: reason``).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

# a test process that crashed (SIGSEGV: "segfault"; SIGABRT, e.g. a chipmunk assertion:
# "suspicious") detected its mutant too
KILLED = {"killed", "timeout", "segfault", "suspicious"}


def _toml_list(items: list[str]) -> str:
    return "[\n" + "".join(f'    "{item}",\n' for item in items) + "]"


def _replace_list(text: str, key: str, items: list[str]) -> str:
    text, n = re.subn(rf"(?m)^{key} = \[[^\]]*\]", f"{key} = {_toml_list(items)}", text)
    if n != 1:
        sys.exit(f"pyproject.toml: no [tool.mutmut] {key} list")
    return text


def set_modules(modules: list[str], selections: Path | None = None) -> None:
    """Point the work copy's [tool.mutmut] at ``modules`` and, with ``selections``, at the
    union of their test selections (files, or test ids in files, that exist) and deselected
    slow tests."""
    path = Path("pyproject.toml")
    text = _replace_list(path.read_text(), "only_mutate", modules)
    if selections is not None:
        table = tomllib.loads(selections.read_text())
        tests: list[str] = []
        deselect: list[str] = []
        for module in modules:
            entry = table.get(module)
            if entry is None:
                sys.exit(f"{selections}: no test selection for {module}")
            tests += [
                t for t in entry["tests"] if t not in tests and Path(t.partition("::")[0]).exists()
            ]
            deselect += [d for d in entry.get("deselect", []) if d not in deselect]
        text = _replace_list(text, "pytest_add_cli_args_test_selection", tests)
        args = ["-p", "no:cacheprovider", "-m", "not slow"]
        for node in deselect:
            args += ["--deselect", node]
        text = _replace_list(text, "pytest_add_cli_args", args)
    path.write_text(text)


def results(workdir: Path = Path(".")) -> dict[str, str]:
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"],
        capture_output=True,
        text=True,
        check=True,
        cwd=workdir,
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
    # "- `NAME`: equivalent: reason" (a line that merely mentions the word does not count)
    return set(re.findall(r"`([^`]*__mutmut_\d+)`: equivalent\b", triage.read_text()))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--set-modules", nargs="+")
    parser.add_argument("--selections", type=Path)
    parser.add_argument("--workdirs", nargs="+", type=Path, default=[Path(".")])
    parser.add_argument("--triage", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.set_modules:
        set_modules(args.set_modules, args.selections)
        return
    status: dict[str, str] = {}
    workdir_of: dict[str, Path] = {}
    for workdir in args.workdirs:  # one work copy per module run
        for name, state in results(workdir).items():
            status[name] = state
            workdir_of[name] = workdir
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
                [sys.executable, "-m", "mutmut", "show", name],
                capture_output=True,
                text=True,
                cwd=workdir_of[name],
            ).stdout
            blocks.append(f"## {name} ({state})\n{diff.strip()}\n")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        old = args.out.read_text() if args.out.exists() else ""
        args.out.write_text(merge_survivors(old, blocks, set(per_module)))
        print(f"survivors written to {args.out} (other modules' entries kept)")


def merge_survivors(old: str, blocks: list[str], modules: set[str]) -> str:
    """The survivors file with ``blocks`` (``## NAME (state)`` entries) replacing the entries
    of ``modules`` in ``old``: a run of some modules keeps the other modules' survivors and
    the file's preamble (its ``#`` lines before the first entry, less the count line)."""
    head, *entries = re.split(r"(?m)^(?=## )", old)
    preamble = [line for line in head.splitlines() if not line.startswith("# Surviving mutants")]
    kept = [e for e in entries if module_of(e[3:].split()[0]) not in modules]
    merged = kept + blocks
    count = f"# Surviving mutants ({len(merged)}), not listed as equivalent in triage"
    lines = [line for line in preamble if line.strip()] + [count]
    return "\n".join(lines) + "\n\n" + "\n".join(e.rstrip("\n") + "\n" for e in merged)


if __name__ == "__main__":
    main()
