"""Conditions from the command line (--env, --person), the policy registries (module:Class,
entry points, argument checks), bounded confidence intervals, and the layer rule."""

from __future__ import annotations

import ast
import csv
import json
import math
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

from fa_marl import cli
from fa_marl.algos.people import make_person
from fa_marl.algos.policies import make_policy
from fa_marl.algos.registry import PolicyArgumentError
from fa_marl.config import ConfigError, EnvConfig, parse_override
from fa_marl.envs import ScriptedHuman, robot_env
from fa_marl.evaluation.metrics import aggregate, t_quantile_975
from fa_marl.evaluation.runner import Setup, evaluate
from fa_marl.evaluation.suite import Suite, get_suite
from fa_marl.evaluation.tables import summary_table

PACKAGE = Path(__file__).resolve().parents[1] / "fa_marl"


def run(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _episodes(folder: Path) -> list[dict[str, str]]:
    with open(folder / "episodes.csv", newline="") as fh:
        return list(csv.DictReader(fh))


ONE = ("--suite", "smoke", "--workers", "1", "--no-plots", "--no-progress")


# -- layers ------------------------------------------------------------------------------------
def test_envs_import_nothing_above_them():
    """No module under fa_marl/envs imports fa_marl.evaluation, fa_marl.algos or fa_marl.hinn
    (at module level or inside a function)."""
    offenders = []
    for path in sorted((PACKAGE / "envs").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                if name.split(".")[:2] in (
                    ["fa_marl", "evaluation"],
                    ["fa_marl", "algos"],
                    [
                        "fa_marl",
                        "hinn",
                    ],
                ):
                    offenders.append(f"{path.name}: {name}")
    assert offenders == []


def test_common_helpers_import_no_other_fa_marl_layer():
    for path in sorted((PACKAGE / "common").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.startswith("fa_marl.") or node.module.startswith(
                    "fa_marl.common"
                ), f"{path.name} imports {node.module}"


# -- env overrides -----------------------------------------------------------------------------
def test_overrides_set_nested_fields_and_validate():
    config = EnvConfig().with_overrides(
        {"scenario.person_speed": 0.6, "lidar_rays": 128, "robot.max_speed": 1}
    )
    assert config.scenario.person_speed == 0.6 and config.lidar_rays == 128
    assert config.robot.max_speed == 1.0 and isinstance(config.robot.max_speed, float)
    assert EnvConfig().with_overrides({"scenario.n_obstacles": 14}).scenario.n_obstacles == (
        14,
        14,
    )
    # the order of the overrides does not matter: the config is validated once, at the end
    both = {"scenario.person_speed": 0.7, "person.max_speed": 0.8}
    assert EnvConfig().with_overrides(both).scenario.person_speed == 0.7


@pytest.mark.parametrize(
    "text, message",
    [
        ("foo=1", "unknown config field 'foo'"),
        ("scenario.bar=2", "unknown config field 'scenario.bar'"),
        ("lidar_rays=1.5", "'lidar_rays' expects an integer"),
        ("dt=abc", "'dt' expects a number"),
        ("terminate_on_lost=1", "expects true or false"),
        ("robot=3", "'robot' is a group"),
        ("dt=NaN", "finite"),
        ("scenario.n_obstacles=[1]", "list of 2"),
    ],
)
def test_bad_overrides_name_the_field(text, message):
    with pytest.raises(ConfigError, match=message):
        EnvConfig().with_overrides(dict([parse_override(text)]))


def test_person_speed_above_its_limit_is_an_error_not_a_silent_cap():
    with pytest.raises(ConfigError, match="person_speed .* exceeds person.max_speed"):
        EnvConfig().with_overrides({"scenario.person_speed": 0.9})


def test_cli_env_override_is_recorded_and_changes_results(capsys, tmp_path):
    plain, fast = tmp_path / "plain", tmp_path / "fast"
    assert run(capsys, "eval", "--policy", "heuristic", *ONE, "--out", str(plain))[0] == 0
    status, out, _ = run(
        capsys,
        "eval",
        "--policy",
        "heuristic",
        *ONE,
        "--env",
        "scenario.person_speed=0.6",
        "--out",
        str(fast),
    )
    assert status == 0
    assert "smoke [scenario.person_speed=0.6]" in out
    config = json.loads((fast / "config.json").read_text())
    assert config["env_overrides"] == {"scenario.person_speed": 0.6}
    assert config["env_config"]["scenario"]["person_speed"] == 0.6
    assert _episodes(plain) != _episodes(fast)  # a faster person: other episodes
    # --person scripted is the default, to the digit
    same = tmp_path / "same"
    argv = ("eval", "--policy", "heuristic", *ONE, "--person", "scripted", "--out", str(same))
    assert run(capsys, *argv)[0] == 0
    assert _episodes(same) == _episodes(plain)
    # the comparison table does not present the override run as the plain suite
    status, out, _ = run(capsys, "show", str(plain), str(fast))
    assert "NOT comparable" in out and "on smoke [scenario.person_speed=0.6]" in out


def test_cli_more_obstacles_override_replaces_every_density(capsys, tmp_path):
    out_dir = tmp_path / "crowded"
    argv = ("eval", "--policy", "idle", *ONE, "--env", "scenario.n_obstacles=14")
    assert run(capsys, *argv, "--out", str(out_dir))[0] == 0
    assert {row["n_obstacles"] for row in _episodes(out_dir)} == {"14"}
    config = json.loads((out_dir / "config.json").read_text())
    assert config["env_config"]["scenario"]["n_obstacles"] == [14, 14]
    assert "scenario.n_obstacles" not in config["per_episode_fields"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--env", "scenario.nope=1"), "unknown config field 'scenario.nope'"),
        (("--env", "lidar_rays=many"), "'lidar_rays' expects an integer"),
        (("--env", "lidar_rays"), "--env expects KEY=VALUE"),
        (("--policy-arg", "ahead=NaN"), "finite"),
        (("--policy-arg", "ahead=abc"), "expects a number"),
        (("--policy-arg", "behind=1"), "accepts: ahead, left"),
        (("--person", "nobody"), "unknown person policy 'nobody'"),
        (("--person-arg", "lookahead=9"), "person policy 'scripted' rejected its arguments"),
    ],
)
def test_cli_bad_conditions_exit_2_and_write_nothing(capsys, tmp_path, extra, message):
    out_dir = tmp_path / "run"
    argv = ("eval", "--policy", "heuristic", *ONE, "--out", str(out_dir), *extra)
    status, _, err = run(capsys, *argv)
    assert status == 2, err
    assert message in err
    assert not out_dir.exists()


def test_cli_negative_seed_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["eval", "--policy", "heuristic", "--seed", "-5"])
    assert exit_info.value.code == 2
    assert "must be >= 0" in capsys.readouterr().err


def test_cli_help_policy_lists_arguments(capsys):
    status, out, _ = run(capsys, "eval", "--policy", "oracle", "--help-policy")
    assert status == 0
    assert "lookahead" in out and "replan_every" in out and "default 1.0" in out


# -- user policies -----------------------------------------------------------------------------
def test_cli_runs_a_users_module_class_policy_in_workers(capsys, tmp_path):
    out_dir = tmp_path / "mine"
    argv = ("eval", "--policy", "tests.plugins.user_policy:GoalAhead", "--suite", "smoke")
    argv += ("--workers", "2", "--no-plots", "--no-progress", "--policy-arg", "ahead=1.0")
    status, out, err = run(capsys, *argv, "--out", str(out_dir))
    assert status == 0, err
    config = json.loads((out_dir / "config.json").read_text())
    assert config["policy"] == "tests.plugins.user_policy:GoalAhead"
    assert config["policy_source"]["file"].endswith("user_policy.py")
    assert len(config["policy_source"]["sha256"]) == 64
    assert config["env_config"]["robot_action"] == "goal"  # the class's own action mode


def test_console_script_finds_a_policy_module_in_the_current_folder(tmp_path):
    """``fa-marl eval --policy my_module:Class`` run from the module's folder, as the README
    shows; ``python -P`` keeps the current folder off sys.path, as a console script does."""
    import subprocess
    import sys

    (tmp_path / "my_policies.py").write_text(
        "import numpy as np\n"
        "from fa_marl.algos import Policy\n\n"
        "class Still(Policy):\n"
        "    action_mode = 'velocity'\n\n"
        "    def act(self, observation, env=None):\n"
        "        return np.zeros(2)\n"
    )
    code = "import sys; from fa_marl.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["eval", "--policy", "my_policies:Still", "--suite", "smoke", "--workers", "2"]
    argv += ["--no-plots", "--no-progress", "--out", str(tmp_path / "run")]
    done = subprocess.run(
        [sys.executable, "-P", "-c", code, *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["policy"] == "my_policies:Still"


def test_evaluate_takes_a_class_a_factory_and_an_instance():
    from tests.plugins.user_policy import StandStill

    suite = Suite("two", 1, get_suite("smoke").episodes[:2])
    by_name = evaluate("idle", suite, progress=False)
    config = EnvConfig()
    for policy in (StandStill, lambda cfg: StandStill(cfg), StandStill(config)):
        results = evaluate(policy, suite, progress=False)
        assert [r.metrics for r in results] == [r.metrics for r in by_name]


def test_entry_point_policies_are_found(monkeypatch):
    from fa_marl.algos import registry

    point = EntryPoint("stand-still", "tests.plugins.user_policy:StandStill", "fa_marl.policies")
    monkeypatch.setattr(
        registry, "entry_points", lambda group: [point] if group == "fa_marl.policies" else []
    )
    policy = make_policy("stand-still", EnvConfig())
    assert type(policy).__name__ == "StandStill"


def test_unknown_module_class_is_a_clear_error():
    with pytest.raises(KeyError, match="cannot import 'no_such_module'"):
        make_policy("no_such_module:X", EnvConfig())
    with pytest.raises(KeyError, match="has no class 'Nope'"):
        make_policy("tests.plugins.user_policy:Nope", EnvConfig())


def test_argument_checks_are_done_before_the_constructor():
    with pytest.raises(PolicyArgumentError, match="accepts: lookahead, ahead, left"):
        make_policy("oracle", EnvConfig(robot_action="goal"), lookahed=1.0)
    with pytest.raises(PolicyArgumentError, match="finite"):
        make_policy("heuristic", EnvConfig(robot_action="goal"), left=math.inf)


# -- people ------------------------------------------------------------------------------------
class CountingPerson:
    """Stands still and records what it was given."""

    privileged = False

    def __init__(self):
        self.seeds, self.calls = [], 0

    def reset(self, seed=None):
        self.seeds.append(seed)

    def act(self, observation, env=None):
        assert env is None
        self.calls += 1
        return np.zeros(2)


def test_gymnasium_face_walks_the_given_person():
    person = CountingPerson()
    env = robot_env(EnvConfig(), person=person)
    env.reset(seed=3)
    start = env.parallel.world.poses()[1].copy()
    for _ in range(5):
        env.step(np.zeros(2))
    assert person.seeds == [3] and person.calls == 5
    # the person stood still: its pose did not change (the scripted one walks off at 0.5 m/s)
    assert np.allclose(env.parallel.world.poses()[1][:2], start[:2], atol=1e-3)


def test_scripted_person_from_the_registry_is_the_scripted_human():
    config = EnvConfig()
    person = make_person("scripted", config, lookahead=2)
    assert isinstance(person, ScriptedHuman) and person.lookahead == 2


def test_evaluate_with_another_person_records_it():
    suite = Suite("one", 1, get_suite("smoke").episodes[:1])
    setup = Setup("heuristic", person=CountingPerson())
    (result,) = evaluate(setup, suite, progress=False)
    assert result.metrics["length"] > 0
    assert setup.describe()["person"].endswith("CountingPerson")


# -- bounded intervals -------------------------------------------------------------------------
def _episode(front: float, collided: float) -> dict[str, float]:
    return {
        "return": front,
        "reward_per_step": front,
        "front_zone_frac": front,
        "dist_err_mean": 0.1,
        "bearing_err_mean_deg": 1.0,
        "length": 10.0,
        "obstacle_collision": collided,
        "person_collision": 0.0,
        "lost": 0.0,
        "success": 1.0 - collided,
        "min_clearance": 1.0,
    }


def test_fraction_intervals_stay_inside_zero_one():
    stats = aggregate([_episode(0.9, 0.0), _episode(0.3, 1.0)])
    half = t_quantile_975(1) * np.std([0.9, 0.3], ddof=1) / math.sqrt(2)  # 12.7 * sd / sqrt 2
    assert stats["front_zone_frac_ci95"] == pytest.approx(half)
    assert stats["front_zone_frac_ci95_low"] == 0.0 and stats["front_zone_frac_ci95_high"] == 1.0
    # Wilson for 1 of 2 (z = 1.96): centre 0.5, half 0.5 * 1.96 / (1 + 1.92) * sqrt(0.125 + 0.48)
    z2n = 1.959963984540054**2 / 2
    wilson_half = 1.959963984540054 / (1 + z2n) * math.sqrt(0.25 / 2 + z2n / 8)
    assert stats["obstacle_collision_rate_ci95_low"] == pytest.approx(0.5 - wilson_half)
    assert stats["obstacle_collision_rate_ci95_high"] == pytest.approx(0.5 + wilson_half)


def test_tables_print_bounded_intervals_and_placements():
    from fa_marl.evaluation.summary import summarize

    suite = Suite("two", 1, get_suite("smoke").episodes[:2])
    results = evaluate("heuristic", suite, progress=False)
    table = summary_table(summarize(results, "heuristic", suite))
    assert "placement " in table
    # no "0.62 ± 4.78": a front-zone cell never reaches past [0, 1]
    rows = [line.split("|") for line in table.splitlines() if line.startswith("| ")][1:]
    for cell in (row[5] for row in rows):
        if "±" in cell:
            mean, half = (float(x) for x in cell.split("±"))
            assert mean - half >= -0.005 and mean + half <= 1.005, cell
        elif "[" in cell:
            low, high = (float(x) for x in cell.split("[")[1].rstrip(" ]").split(","))
            assert 0.0 <= low <= high <= 1.0, cell


# -- compare -----------------------------------------------------------------------------------
def test_compare_runs_each_policy_once_and_resumes(capsys, tmp_path):
    argv = ("compare", "--policies", "idle,random", *ONE, "--out", str(tmp_path))
    status, out, err = run(capsys, *argv)
    assert status == 0, err
    assert "| idle |" in out and "| random |" in out and "straight" in out
    assert (tmp_path / "comparison.md").is_file()
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert set(data["runs"]) == {"idle", "random"}
    status, out, _ = run(capsys, *argv)  # again: both run folders are reused
    assert status == 0 and out.count("reusing") == 2
    status, _, err = run(capsys, *argv, "--env", "lidar_rays=32")
    assert status == 1 and "not on 'smoke [lidar_rays=32]'" in err
    # the same suite label, another policy behind a name: a changed argument (recorded as
    # the run's policy_kwargs) or a changed checkpoint (its describe()) is not reused
    config_file = tmp_path / "random" / "config.json"
    config = json.loads(config_file.read_text())
    config_file.write_text(json.dumps({**config, "policy_kwargs": {"speed": 0.5}}))
    status, _, err = run(capsys, *argv)
    assert status == 1 and "holds a run of another setup (policy_kwargs.speed" in err
    config["policy_description"] = {"checkpoint_sha256": "0" * 64}
    config_file.write_text(json.dumps(config))
    status, _, err = run(capsys, *argv)
    assert status == 1 and "policy_description.checkpoint_sha256" in err


def test_compare_reuses_a_checkpointed_policys_run_made_in_another_clone(capsys, tmp_path):
    """The same shipped checkpoint under another absolute path (another clone) is the same
    setup; another checkpoint file is not."""
    argv = ("compare", "--policies", "td3", *ONE, "--out", str(tmp_path))
    assert run(capsys, *argv)[0] == 0
    config_file = tmp_path / "td3" / "config.json"
    config = json.loads(config_file.read_text())
    shipped = config["policy_description"]["checkpoint"]
    assert Path(shipped).is_absolute()
    moved = "/elsewhere/clone/fa_marl/checkpoints/" + Path(shipped).name
    config["policy_description"]["checkpoint"] = moved
    config["policy_source"]["file"] = "/elsewhere/clone/fa_marl/algos/td3/policy.py"
    config_file.write_text(json.dumps(config))
    status, out, err = run(capsys, *argv)
    assert status == 0 and "td3: reusing" in out, err
    config["policy_description"]["checkpoint"] = "/elsewhere/td3_goal_v1.pt"
    config_file.write_text(json.dumps(config))
    status, _, err = run(capsys, *argv)
    assert status == 1 and "policy_description.checkpoint: 'td3_goal_v1.pt'" in err
