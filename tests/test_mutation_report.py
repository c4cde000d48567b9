"""tools/mutation/report.py: a run of some modules keeps the other modules' survivors."""

from __future__ import annotations

import importlib.util
from pathlib import Path

spec = importlib.util.spec_from_file_location(
    "mutation_report", Path(__file__).parents[1] / "tools" / "mutation" / "report.py"
)
report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(report)

OLD = """# Survivors of the first runs (hand-written note).
# Surviving mutants (3), not listed as equivalent in triage

## fa_marl.envs.world.xǁWorldǁstep__mutmut_1 (survived)
-    a
+    b

## fa_marl.envs.lidar.x_scan__mutmut_2 (no tests)
-    c
+    d

## fa_marl.envs.world.x_helper__mutmut_3 (survived)
-    e
+    f
"""


def test_a_run_of_one_module_replaces_only_that_modules_survivors():
    new = ["## fa_marl.envs.world.xǁWorldǁstep__mutmut_9 (survived)\n-    g\n+    h\n"]
    merged = report.merge_survivors(OLD, new, {"fa_marl/envs/world.py"})
    assert merged.startswith("# Survivors of the first runs (hand-written note).\n")
    assert "# Surviving mutants (2), not listed" in merged
    assert merged.count("# Surviving mutants") == 1
    entries = [line for line in merged.splitlines() if line.startswith("## ")]
    assert entries == [
        "## fa_marl.envs.lidar.x_scan__mutmut_2 (no tests)",
        "## fa_marl.envs.world.xǁWorldǁstep__mutmut_9 (survived)",
    ]
    assert "-    c\n+    d\n" in merged and "-    g\n+    h\n" in merged


def test_a_module_with_no_survivors_left_clears_its_entries_and_an_empty_file_starts_one():
    merged = report.merge_survivors(OLD, [], {"fa_marl/envs/lidar.py"})
    assert "lidar" not in merged and "# Surviving mutants (2)" in merged
    fresh = report.merge_survivors("", [], {"fa_marl/envs/lidar.py"})
    assert fresh.startswith("# Surviving mutants (0)")


def test_a_selection_keeps_test_ids_and_files_that_exist(tmp_path, monkeypatch):
    """The work copy's test selection: a test id (``file::test``) stays if its file exists, a
    missing file is dropped, and only_mutate names the module."""
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_a.py").write_text("")
    (tmp_path / "pyproject.toml").write_text(
        "[tool.mutmut]\nonly_mutate = [\n]\npytest_add_cli_args = [\n]\n"
        "pytest_add_cli_args_test_selection = [\n]\n"
    )
    selections = tmp_path / "selections.toml"
    selections.write_text(
        '["m.py"]\ntests = ["tests/test_a.py::test_one", "tests/test_gone.py", "tests/test_a.py"]\n'
    )
    monkeypatch.chdir(tmp_path)
    report.set_modules(["m.py"], selections)
    config = (tmp_path / "pyproject.toml").read_text()
    selection = config.split("pytest_add_cli_args_test_selection = ")[1]
    assert '"tests/test_a.py::test_one"' in selection and '"tests/test_a.py"' in selection
    assert "test_gone" not in selection
    assert '"m.py"' in config.split("pytest_add_cli_args")[0]
