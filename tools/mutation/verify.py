"""Check new tests against the survivors of a finished mutmut run, without a full re-run.

    cd /tmp/fa-marl-mutation/envs.world
    python /path/to/tools/mutation/verify.py tests/test_contract_mutants_world.py [NAME ...]

Copies the given test files from the repository into the work copy's ``mutants/`` tree, then
runs them once per surviving (or "no tests") mutant, each in a child forked from one process
that already imported them (about a second per mutant), with the mutant activated the way
mutmut does. Prints ``NAME: killed|survived`` and a count; names default to every survivor
(and every "no tests" mutant).
One child at a time.

    python /path/to/tools/mutation/verify.py --fresh tests/test_evaluation.py [NAME ...]

runs each mutant in a fresh pytest process started with ``MUTANT_UNDER_TEST`` set instead
(a few seconds per mutant): for code that runs at import time (module-level tables such as
the registered suites), which mutmut reports as "no tests" and a forked child would see
only after the import.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def survivors() -> list[str]:
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "results"], capture_output=True, text=True, check=True
    ).stdout
    names = []
    for line in out.splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep and state.strip() in {"survived", "no tests"}:
            names.append(name)
    return names


def _run(name: str) -> int:
    """Exit code of the tests with mutant ``name`` active, in a forked child."""
    import pytest
    from mutmut.mutation.trampoline import set_mutant_under_test

    pid = os.fork()
    if pid == 0:
        set_mutant_under_test(name)
        signal.alarm(TIMEOUT_S)  # a mutant that hangs the tests counts as killed (timeout)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        args = ["-x", "-q", "-p", "no:randomly", "-p", "no:cacheprovider", *TESTS]
        os._exit(int(pytest.main(args)))
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


TESTS: list[str] = []
TIMEOUT_S = 120


def _run_fresh(name: str) -> int:
    """Exit code of the tests in a new process that imports everything with ``name`` active."""
    args = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:randomly"]
    args += ["-p", "no:cacheprovider", *TESTS]
    env = {**os.environ, "MUTANT_UNDER_TEST": name}
    try:
        done = subprocess.run(args, env=env, capture_output=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return 1  # a mutant that hangs the tests counts as killed (timeout)
    return done.returncode


def main() -> None:
    fresh = "--fresh" in sys.argv[1:]
    argv = [a for a in sys.argv[1:] if a != "--fresh"]
    tests = TESTS
    tests += [a for a in argv if a.endswith(".py")]
    names = [a for a in argv if not a.endswith(".py")] or survivors()
    for t in tests:
        shutil.copy(ROOT / t, Path("mutants") / t)
    os.chdir("mutants")
    if fresh:
        if _run_fresh("") != 0:
            sys.exit("the tests fail without any mutant: fix them first")
        killed = 0
        for name in names:
            code = _run_fresh(name)
            killed += code != 0
            print(f"{name}: {'survived' if code == 0 else 'killed'}", flush=True)
        print(f"{killed} of {len(names)} killed")
        return
    sys.path.insert(0, os.getcwd())
    import pytest

    pytest.main(["-q", "--collect-only", "-p", "no:cacheprovider", *tests])  # warm imports
    killed = 0
    if _run("") != 0:
        sys.exit("the tests fail without any mutant: fix them first")
    for name in names:
        code = _run(name)
        verdict = "survived" if code == 0 else "killed"
        killed += code != 0
        print(f"{name}: {verdict}", flush=True)
    print(f"{killed} of {len(names)} killed")


if __name__ == "__main__":
    main()
