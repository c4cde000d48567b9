"""Tests for the ``fa-marl`` command line, on the smoke suite."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import types

import pytest

from fa_marl import cli
from fa_marl.evaluation.suite import get_suite

SUBCOMMANDS = ("demo", "eval", "suite", "show")


def run(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in (*SUBCOMMANDS, "bench"):
        assert name in out


@pytest.mark.parametrize(
    "name, expected",
    [
        ("demo", ["--seed", "--out", "--no-window", "--route", "--placement", "--density"]),
        ("eval", ["--policy", "--suite", "--workers", "--out", "--seed", "summary.json"]),
        ("suite", ["name", "fingerprint"]),
        ("show", ["RUN_DIR"]),
    ],
)
def test_subcommand_help(capsys, name, expected):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([name, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for word in expected:
        assert word in out


def test_no_command_prints_help(capsys):
    status, out, _ = run(capsys)
    assert status == 2
    assert "COMMAND" in out


def test_suite_lists_and_describes(capsys):
    status, out, _ = run(capsys, "suite")
    assert status == 0
    assert "v1: 150 episodes" in out and "smoke" in out
    status, out, _ = run(capsys, "suite", "smoke")
    assert status == 0
    assert get_suite("smoke").fingerprint() in out
    rows = [line for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert len(rows) == len(get_suite("smoke"))


def test_unknown_suite_is_a_usage_error(capsys):
    status, _, err = run(capsys, "suite", "v0")
    assert status == 2
    assert "unknown suite 'v0'" in err and "v1" in err


@pytest.mark.parametrize("command", ["eval", "demo"])
def test_unknown_policy_is_a_clear_error(capsys, tmp_path, command):
    out = tmp_path / "x"
    status, _, err = run(capsys, command, "--policy", "nope", "--out", str(out))
    assert status == 2
    assert "unknown policy 'nope'" in err and "heuristic" in err
    assert not out.exists()


def test_bad_policy_argument_is_a_clear_error(capsys):
    argv = ["eval", "--policy", "oracle", "--suite", "smoke", "--out", "x"]
    status, _, err = run(capsys, *argv, "--policy-arg", "lookahead=-2")
    assert status == 2
    assert "rejected its arguments" in err and "lookahead" in err
    status, _, err = run(capsys, *argv, "--policy-arg", "speed")
    assert status == 2 and "KEY=VALUE" in err


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    argv = ["eval", "--policy", "heuristic", "--suite", "smoke", "--workers", "1"]
    status = cli.main([*argv, "--out", str(out), "--no-progress"])
    return status, out


def test_eval_writes_a_run_folder(eval_run):
    status, out = eval_run
    assert status == 0
    for name in (
        "config.json",
        "episodes.csv",
        "summary.json",
        "by_route.png",
        "episode_returns.png",
        "trajectories.png",
    ):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"] == "heuristic" and summary["suite"] == "smoke"
    assert summary["episodes"] == len(get_suite("smoke"))
    for key in ("overall", "by_route", "by_density"):
        assert key in summary
    config = json.loads((out / "config.json").read_text())
    assert config["workers"] == 1 and config["seed"] == get_suite("smoke").base_seed


def test_eval_refuses_an_existing_run_folder(capsys, eval_run):
    _, out = eval_run
    status, _, err = run(capsys, "eval", "--policy", "idle", "--suite", "smoke", "--out", str(out))
    assert status == 1
    assert "already exists" in err


def test_show_prints_tables(capsys, eval_run):
    _, out = eval_run
    status, text, _ = run(capsys, "show", str(out))
    assert status == 0
    assert "route zigzag" in text and "density dense" in text
    status, text, _ = run(capsys, "show", str(out), str(out))
    assert status == 0
    assert text.count("| heuristic |") == 2


def test_show_on_a_corrupt_run_folder_is_a_clear_error(capsys, eval_run, tmp_path):
    _, out = eval_run
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    (bad / "summary.json").write_text("{not json")
    status, _, err = run(capsys, "show", str(bad))
    assert status == 1
    assert "summary.json is not valid JSON" in err and str(bad) in err
    status, _, err = run(capsys, "show", str(tmp_path / "missing"))
    assert status == 1
    assert "not a directory" in err


def test_demo_writes_a_gif_and_prints_metrics(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    gif = tmp_path / "demo.gif"
    status, out, _ = run(capsys, "demo", "--no-window", "--out", str(gif))
    assert status == 0
    assert gif.is_file() and gif.stat().st_size > 0
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert "front-zone fraction" in out and "ended by" in out
    # a whole episode (302 steps) in well under a tenth of the old 8 MB
    assert gif.stat().st_size < 800_000


def test_has_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    assert not cli.has_display()
    monkeypatch.setenv("DISPLAY", ":0")
    assert cli.has_display()
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    assert not cli.has_display()


def test_bench_passes_its_arguments_through(capsys, monkeypatch):
    seen = {}
    fake = types.ModuleType("fa_marl.benchmark")

    def fake_main(argv=None):
        seen["argv"] = argv
        print("steps/s 123")

    fake.main = fake_main
    monkeypatch.setitem(sys.modules, "fa_marl.benchmark", fake)
    status, out, _ = run(capsys, "bench", "--quick", "-n", "3")
    assert status == 0
    assert seen["argv"] == ["--quick", "-n", "3"]
    assert "steps/s 123" in out


def test_bench_help_is_the_benchmarks_own():
    from fa_marl import benchmark

    assert hasattr(benchmark, "main")
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["bench", "--help"])
    assert exit_info.value.code == 0


def test_subcommand_modules_register_or_are_skipped(capsys, monkeypatch):
    plugin = types.ModuleType("fa_marl_test_plugin")

    def register(subparsers):
        parser = subparsers.add_parser("hello", help="say hello")
        parser.set_defaults(func=lambda args: print("hello") or 0)

    plugin.register = register
    monkeypatch.setitem(sys.modules, "fa_marl_test_plugin", plugin)
    monkeypatch.setattr(
        cli, "SUBCOMMAND_MODULES", ("fa_marl.no_such_module.cli", "fa_marl_test_plugin")
    )
    status, out, _ = run(capsys, "hello")
    assert status == 0 and out.strip() == "hello"


def test_a_subcommand_module_with_a_broken_import_is_not_hidden(monkeypatch, tmp_path):
    (tmp_path / "fa_marl_broken_plugin.py").write_text("import fa_marl_missing_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cli, "SUBCOMMAND_MODULES", ("fa_marl_broken_plugin",))
    with pytest.raises(ModuleNotFoundError, match="fa_marl_missing_dependency"):
        cli.build_parser()
    sys.modules.pop("fa_marl_broken_plugin", None)


def test_console_script_is_installed():
    exe = shutil.which("fa-marl")
    if exe is None:
        pytest.skip("fa-marl console script not on PATH (package not installed)")
    done = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    assert "eval" in done.stdout


def test_a_command_started_from_python_records_its_own_arguments(monkeypatch, capsys):
    """``main(argv)`` called from Python (a background job, a notebook): manifests record
    ``fa-marl`` + argv, not the interpreter's ``sys.argv``."""
    from fa_marl import cli_args
    from fa_marl.cli import main

    monkeypatch.setattr("sys.argv", ["python", "-c"])
    monkeypatch.setattr(cli_args, "CURRENT_ARGV", None)
    assert main(["suite", "smoke"]) == 0
    assert cli_args.command_line() == "fa-marl suite smoke"
