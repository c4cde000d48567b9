"""The README says what the code does: its generated tables are current, the commands it
shows exist, and the imports it shows work."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_layout_tables_are_the_generated_ones():
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import layout_tables
    finally:
        sys.path.pop(0)
    assert layout_tables.readme_block(README) == layout_tables.layout_markdown()


def test_every_fa_marl_command_in_the_readme_exists():
    from fa_marl.cli import build_parser

    parser = build_parser()
    known = set(parser._subparsers._group_actions[0].choices)  # noqa: SLF001
    shown = set(re.findall(r"^\s*(?:\$ )?fa-marl ([a-z][a-z-]*)", README, flags=re.M))
    shown |= set(re.findall(r"`fa-marl ([a-z][a-z-]*)", README))
    assert shown, "the README shows no fa-marl command"
    assert shown <= known, f"README shows unknown commands: {sorted(shown - known)}"


def test_readme_imports_work():
    for line in re.findall(r"^from fa_marl[\w.]* import [\w, ]+$", README, flags=re.M):
        exec(line, {})  # noqa: S102 - the README's own import lines


def _expand_braces(path: str) -> list[str]:
    """``a/s{0,1}/b`` -> ``a/s0/b``, ``a/s1/b`` (the shell's brace expansion, as cited)."""
    match = re.search(r"\{([^{}]*)\}", path)
    if match is None:
        return [path]
    head, tail = path[: match.start()], path[match.end() :]
    return [p for alt in match.group(1).split(",") for p in _expand_braces(head + alt + tail)]


def test_every_experiments_path_the_docs_cite_is_in_the_repo():
    """A figure's source (a curve, a results file, a script) cited in a README is shipped:
    catches files written under an ignored folder, or moved, after the text cites them."""
    docs = [ROOT / "README.md", *ROOT.glob("experiments/**/README.md"), *ROOT.glob("docs/*.md")]
    cited = re.compile(r"(?<![\w/.])(experiments/[\w./{},-]*[\w}])")
    missing = [
        f"{doc.relative_to(ROOT)}: {path}"
        for doc in docs
        for match in cited.finditer(doc.read_text())
        for path in _expand_braces(match.group(1))
        if not (ROOT / path).exists()
    ]
    assert not missing, "cited but not in the repo:\n" + "\n".join(missing)
