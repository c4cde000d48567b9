"""Plant textual changes (bugs, slips) one at a time in a copy of the committed tree and run
tests on each: the shared loop of ``plant_bugs.py`` and ``kernel_slips.py``."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]


def committed_copy(prefix: str) -> pathlib.Path:
    """A fresh temporary folder holding ``git archive HEAD`` of the repository."""
    tree = pathlib.Path(tempfile.mkdtemp(prefix=prefix))
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "HEAD"], capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    return tree


def plant_each(
    tree: pathlib.Path,
    changes: dict[str, tuple[str, str, str]],
    tests: list[str],
    only: list[str],
) -> int:
    """For each change ``name: (path, old, new)`` (or those in ``only``): replace ``old``
    (which must occur once) by ``new`` in ``tree/path``, run ``tests`` there with ``-x``,
    restore the file, and print CAUGHT (a test failed) or MISSED with the first failing
    test. Returns how many were caught; exits naming any unknown name in ``only``."""
    unknown = sorted(set(only) - set(changes))
    if unknown:
        sys.exit(f"unknown names {unknown}; known: {sorted(changes)}")
    width = max(map(len, changes)) + 2
    caught = 0
    for name, (path, old, new) in changes.items():
        if only and name not in only:
            continue
        f = tree / path
        original = f.read_text()
        assert original.count(old) == 1, (name, original.count(old))
        f.write_text(original.replace(old, new))
        try:
            r = subprocess.run(
                [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                cwd=tree,
                capture_output=True,
                text=True,
            )
        finally:
            f.write_text(original)
        lines = r.stdout.splitlines() or [r.stderr.strip()]
        failed = [line for line in lines if line.startswith("FAILED")][:1]
        caught += bool(r.returncode)
        verdict = "CAUGHT" if r.returncode else "MISSED"
        print(f"{name:{width}s} {verdict} {(failed or lines[-1:])[0][:100]}", flush=True)
    print(f"{caught} of {len(only) or len(changes)} caught")
    return caught
