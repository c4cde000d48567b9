"""The experiment scripts whose figures the README cites, checked on hand-built inputs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def _script(relative: str):
    """Import ``experiments/<relative>`` (a script folder, not a package)."""
    spec = importlib.util.spec_from_file_location(Path(relative).stem, EXPERIMENTS / relative)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_variance_parts_splits_candidates_from_scenario_noise():
    """Returns = overall + candidate + scenario + an interaction whose rows and columns sum
    to zero: the noise is the interaction's mean square, the candidates' variance that of
    their effects less the noise's share of a mean over the scenarios."""
    variance_parts = _script("world_model/fitness_repeatability.py").variance_parts
    candidate = np.array([-4.0, 0.0, 4.0])
    scenario = np.array([10.0, -30.0, 20.0])
    e = 3.0
    interaction = np.array([[e, -e, 0.0], [-e, e, 0.0], [0.0, 0.0, 0.0]])
    returns = 100.0 + candidate[:, None] + scenario[None, :] + interaction
    signal, noise = variance_parts(returns)
    assert noise == pytest.approx(4 * e**2 / ((3 - 1) * (3 - 1)))  # 4 cells of e^2, 4 dof
    assert signal == pytest.approx(np.var(candidate, ddof=1) - noise / 3)
    # without the interaction: no noise, the candidates' spread only
    signal, noise = variance_parts(returns - interaction)
    assert noise == pytest.approx(0.0, abs=1e-12)
    assert signal == pytest.approx(16.0)
    # scenarios alone move every candidate alike: nothing is the candidates'
    assert variance_parts(np.tile(scenario, (3, 1)))[0] == pytest.approx(0.0, abs=1e-12)


def test_steps_to_return_reads_each_curve_and_finds_the_first_reach(tmp_path):
    steps = _script("world_model/steps_to_return.py")
    points = [(0.0, 110.0), (5000.0, 90.0), (10000.0, 130.0), (15000.0, 125.0)]
    assert steps.first_reaching(points, 110.0) == 0  # at least, not above
    assert steps.first_reaching(points, 120.0) == 10000  # a later dip does not matter
    assert steps.first_reaching(points, 131.0) is None

    td3 = tmp_path / "eval.csv"
    td3.write_text("frames,return,front_zone_frac\n0,100.5,0.5\n5000,120.0,0.6\n")
    wm = tmp_path / "evaluations.csv"
    wm.write_text("round,generation,env_steps,return\n0,0,16144,112.1\n0,1,25782,126.9\n")
    assert steps.read_csv_curve(td3) == [(0.0, 100.5), (5000.0, 120.0)]
    assert steps.read_csv_curve(wm) == [(16144.0, 112.1), (25782.0, 126.9)]
    bad = tmp_path / "other.csv"
    bad.write_text("step,value\n1,2\n")
    with pytest.raises(SystemExit, match="frames or env_steps"):
        steps.read_csv_curve(bad)

    curves = tmp_path / "curves.json"
    mean, low, high = [10.0, 20.0], [5.0, 15.0], [15.0, 25.0]
    record = {
        "frames": [0, 5000],
        "runs": ["s0", "s1"],
        "return": {"mean": mean, "min": low, "max": high, "per_run": [low, high]},
    }
    curves.write_text(json.dumps(record))
    read = steps.read_json_curves(curves)
    assert read["mean"] == [(0, 10.0), (5000, 20.0)]
    assert read["s0"] == read["min"] and read["s1"] == read["max"]
    assert steps.run_label("runs/wm/eval1-s0/evaluations.csv") == "World Model eval1-s0"
    assert steps.run_label("results/eval1-s2_evaluations.csv") == "World Model eval1-s2"


def test_choose_reads_the_kept_actors_in_order_and_pools_the_suites(tmp_path, monkeypatch):
    """``choose.py``: the kept ``step_*.pt`` from ``--min-frames`` on, in step order; a run
    without any is refused; a checkpoint's rates are over the episodes of all its suites
    together (hand-made episodes: 1 obstacle contact in 4 episodes over two suites)."""
    from types import SimpleNamespace

    choose = _script("td3/choose.py")
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    with pytest.raises(SystemExit, match="no checkpoints/step_"):
        choose.kept_checkpoints(run, 0)
    for step in (1000, 0, 200):
        (run / "checkpoints" / f"step_{step:09d}.pt").write_bytes(b"")
    kept = choose.kept_checkpoints(run, 200)
    assert [p.name for p in kept] == ["step_000000200.pt", "step_000001000.pt"]
    with pytest.raises(SystemExit, match="no kept actor at 1001 frames or later"):
        choose.kept_checkpoints(run, 1001)
    monkeypatch.setattr("sys.argv", ["choose.py", str(run), "--suite", "v1"])
    with pytest.raises(SystemExit):  # v1 itself is the final score, never a tuning suite
        choose.main()

    def episode(obstacle: float, front: float) -> dict:
        return {
            "return": 100.0 * front,
            "reward_per_step": front,
            "front_zone_frac": front,
            "dist_err_mean": 0.2,
            "bearing_err_mean_deg": 20.0,
            "obstacle_collision": obstacle,
            "person_collision": 0.0,
            "lost": 0.0,
            "success": 1.0 - obstacle,
            "min_clearance": 0.5,
            "length": 300,
        }

    episodes = {
        "v1@seed8000": [episode(0.0, 0.5), episode(1.0, 0.3)],
        "v1@seed9000": [episode(0.0, 0.7), episode(0.0, 0.9)],
    }
    seen = []

    def fake_evaluate(policy, suite, **kwargs):
        seen.append((policy.__name__, suite.name, kwargs["person"]))
        assert kwargs["policy_kwargs"]["checkpoint"] == str(kept[0])
        halve = kwargs["person"] == "adversary"  # the adversary halves every front zone
        return [
            SimpleNamespace(metrics={**m, "front_zone_frac": m["front_zone_frac"] / (1 + halve)})
            for m in episodes[suite.name]
        ]

    monkeypatch.setattr(choose, "evaluate", fake_evaluate)
    monkeypatch.setattr(choose, "read_manifest", lambda _: {"train_config": {"mode": "velocity"}})
    row = choose.score(kept[0], list(episodes), ["scripted"], workers=1)
    assert [s[:2] for s in seen] == [
        ("TD3VelocityPolicy", "v1@seed8000"),
        ("TD3VelocityPolicy", "v1@seed9000"),
    ]
    assert row["episodes"] == 4
    assert row["obstacle_collision_rate"] == pytest.approx(0.25)
    assert row["front_zone_frac"] == pytest.approx(0.6)
    # two people: each walks both suites; per person and pooled over all 8 episodes
    seen.clear()
    row = choose.score(kept[0], list(episodes), ["scripted", "adversary"], workers=1)
    assert [(s[1], s[2]) for s in seen] == [
        ("v1@seed8000", "scripted"),
        ("v1@seed9000", "scripted"),
        ("v1@seed8000", "adversary"),
        ("v1@seed9000", "adversary"),
    ]
    assert row["episodes"] == 8
    assert row["by_person"]["scripted"]["front_zone_frac"] == pytest.approx(0.6)
    assert row["by_person"]["adversary"]["front_zone_frac"] == pytest.approx(0.3)
    assert row["front_zone_frac"] == pytest.approx(0.45)
    assert row["obstacle_collision_rate"] == pytest.approx(0.25)


def _walk(start, velocity, steps, heading=0.0):
    """Person poses (steps + 1, 3): from ``start`` at a constant world velocity, m/s."""
    t = 0.1 * np.arange(steps + 1)[:, None]
    xy = np.asarray(start, float) + t * np.asarray(velocity, float)
    return np.column_stack((xy, np.full(steps + 1, heading)))


def test_zone_ceiling_bounds_on_hand_built_walks():
    """A standing person with the robot 3 m ahead of it; a person faster than the robot
    walking away from it; the robot starting inside the zone of a standing person."""
    from types import SimpleNamespace

    from fa_marl.config import EnvConfig

    ceiling = _script("mcts/zone_ceiling.py")
    config = EnvConfig()
    assert (config.robot.max_speed, config.dt, config.best_distance) == (0.8, 0.1, 1.5)

    def episode(person, robot_start):
        robot = np.zeros_like(person)
        robot[0, :2] = robot_start
        return SimpleNamespace(person_poses=person, robot_poses=robot)

    # Standing at the origin facing +x, robot at (4.5, 0): the zone's nearest point (just
    # under 2.0 m ahead) is 2.5 m away, 31.25 steps at 0.08 m per step.
    standing = episode(_walk((0, 0), (0, 0), 100), (4.5, 0.0))
    entry = ceiling.entry_bound(standing, config)
    # the bound counts a step reachable within one zone-sample spacing (0.137 m) more:
    # 2.5 - 0.137 <= 0.08 k from k = 30 on
    assert entry == pytest.approx((100 - 30 + 1) / 100)
    # the lattice robot moves 3 cells (0.075 m) per step along x: its first lattice point
    # inside the zone (x < 2.0) after 34 steps, in the zone on steps 34-100
    assert ceiling.pursuit_estimate(standing, config, 0.025) == pytest.approx(67 / 100)

    # Starting in the zone (1.9 m ahead) of a person walking away at 1.6 m/s: the zone
    # outruns the robot. It starts inside (entry bound 1) but falls out of the zone's back
    # edge (1.0 m ahead) after about 0.9 / (1.6 - 0.8) s = 11 steps, for good.
    fast = episode(_walk((0, 0), (1.6, 0), 100), (1.9, 0.0))
    assert ceiling.entry_bound(fast, config) == 1.0
    # (the lattice robot, at most 3.2 cells of 0.025 m per step, keeps it 11 steps)
    assert ceiling.pursuit_estimate(fast, config, 0.025) == pytest.approx(11 / 100)

    # In the zone of a standing person: every step.
    inside = episode(_walk((0, 0), (0, 0), 50), (1.5, 0.0))
    assert ceiling.entry_bound(inside, config) == 1.0
    assert ceiling.pursuit_estimate(inside, config, 0.025) == 1.0

    # Inside the zone of the start pose only (the person is 50 m away from step 1 on):
    # step 0 is before the first action and never counts.
    away = _walk((0, 0), (0, 0), 20)
    away[1:, :2] = 50.0
    assert ceiling.entry_bound(episode(away, (1.5, 0.0)), config) == 0.0
    assert ceiling.pursuit_estimate(episode(away, (1.5, 0.0)), config, 0.025) == 0.0

    # A lattice too coarse for one step's move is refused.
    with pytest.raises(ValueError, match="cell must lie in"):
        ceiling.pursuit_estimate(inside, config, 0.1)


def test_track_errors_scores_each_step_against_the_walk_it_forecasts():
    """A straight walk at 0.5 m/s: constant velocity is exact, and a predictor that forecasts
    the right poses 0.1 m to the left is off by 0.1 m at every horizon; it is asked at every
    second step, with the track (and the robot's poses, where recorded) up to and including
    that step."""
    from fa_marl.algos.mcts.track import TrackSpec

    track_errors = _script("mcts/track_errors.py")
    spec, dt = TrackSpec(history_s=1.0, sample_dt=0.5, horizon_s=1.0), 0.1
    n = 40
    poses = np.column_stack((0.05 * np.arange(n), np.zeros(n), np.zeros(n)))
    robot = poses + np.array([1.5, 0.0, 0.0])
    track = {"poses": poses, "velocity": np.tile([0.5, 0.0], (n, 1)), "route_type": 2}

    class LeftOfTheWalk:
        def __init__(self):
            self.spec, self.seen, self.robot = spec, [], []

        def predict(self, seen, velocity, step, robot=None):
            self.seen.append(len(seen))
            self.robot.append(robot)
            ahead = velocity[0] * spec.horizons
            return np.column_stack((ahead, np.full(len(ahead), 0.1), np.zeros(len(ahead))))

    predictor = LeftOfTheWalk()
    errors = track_errors.forecast_errors(predictor, [track], dt)
    steps = list(range(0, n - 10, 2))  # the futures reach 1 s (10 steps)
    assert predictor.seen == [k + 1 for k in steps]
    assert predictor.robot == [None] * len(steps)  # a track without the robot's poses
    assert errors["model"].shape == (len(steps), 2)
    np.testing.assert_allclose(errors["cv"], 0.0, atol=1e-12)
    np.testing.assert_allclose(errors["model"], 0.1, atol=1e-12)
    assert (errors["routes"] == 2).all()
    predictor = LeftOfTheWalk()
    track_errors.forecast_errors(predictor, [dict(track, robot_poses=robot)], dt)
    for k, seen in zip(steps, predictor.robot):
        np.testing.assert_array_equal(seen, robot[: k + 1])


def test_tune_prints_stored_candidates_paired_against_the_one_named(tmp_path, monkeypatch, capsys):
    """Candidates already in --out are printed from their stored rows, not run again; the
    paired difference is per episode against --against (by hand: b - a = 0.1, 0.3)."""
    tune = _script("mcts/tune.py")
    suite = "v1@seed3000/every2"
    stored = {
        "episodes": 2,
        "zigzag_front_zone_frac": 0.5,
        "return_mean": 100.0,
        "person_collision_rate": 0.0,
        "obstacle_collision_rate": 0.0,
    }
    out = tmp_path / "rows.jsonl"
    rows = [
        dict(
            stored, candidate=f"a @{suite}", front_zone_frac=0.6, front_zone_by_episode=[0.5, 0.7]
        ),
        dict(
            stored, candidate=f"b @{suite}", front_zone_frac=0.8, front_zone_by_episode=[0.6, 1.0]
        ),
    ]
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    monkeypatch.setattr(tune, "evaluate", lambda *a: pytest.fail("a stored candidate ran again"))
    argv = ["tune.py", "--seed", "3000", "--stride", "2", "--out", str(out)]
    monkeypatch.setattr(
        "sys.argv", argv + ["--candidate", "a", "--candidate", "b", "--against", "b"]
    )
    tune.main()
    lines = capsys.readouterr().out.splitlines()
    assert "paired diff. vs b" in lines[0]
    mean, half = -0.2, 12.706 * np.std([0.1, 0.3], ddof=1) / np.sqrt(2)  # t(1) 97.5%
    assert lines[2].startswith(
        f"| a | 2 | 0.600 | {mean:+.3f} [{mean - half:+.3f}, {mean + half:+.3f}] |"
    )
    assert lines[3].startswith("| b | 2 | 0.800 | +0.000 [+0.000, +0.000] |")
    monkeypatch.setattr("sys.argv", argv + ["--candidate", "a", "--against", "c"])
    with pytest.raises(SystemExit):
        tune.main()
    assert "--against 'c': no such candidate" in capsys.readouterr().err
    # rows against another person are kept apart: the first such row is their reference
    adversary = dict(
        stored,
        candidate=f"a vs adversary @{suite}",
        front_zone_frac=0.3,
        front_zone_by_episode=[0.2, 0.4],
    )
    out.write_text(json.dumps(adversary) + "\n" + out.read_text())  # stored first
    monkeypatch.setattr("sys.argv", argv + ["--candidate", "b"])  # scripted: against a
    tune.main()
    assert capsys.readouterr().out.splitlines()[2].startswith("| b | 2 | 0.800 | +0.200 [")
    monkeypatch.setattr("sys.argv", argv + ["--candidate", "a", "--person", "adversary"])
    tune.main()
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].startswith("| a | 2 | 0.300 | +0.000 [+0.000, +0.000] |")
    assert len(lines) == 3


def test_tune_runs_an_against_candidate_not_yet_stored_first(tmp_path, monkeypatch, capsys):
    """On a new --out, --against names a candidate listed after another: it runs first and
    the other is paired with it (by hand: x - y = -0.1, +0.3)."""
    from types import SimpleNamespace

    tune = _script("mcts/tune.py")
    fronts = {"x": [0.5, 0.9], "y": [0.6, 0.6]}
    ran = []

    def evaluate(setup, suite, workers, progress):
        ran.append(setup.policy)
        return [SimpleNamespace(metrics={"front_zone_frac": v}) for v in fronts[setup.policy]]

    def summarize(results, name, suite):
        mean = float(np.mean([r.metrics["front_zone_frac"] for r in results]))
        overall = {"front_zone_frac": mean, "return_mean": 0.0, "person_collision_rate": 0.0,
                   "obstacle_collision_rate": 0.0}  # fmt: skip
        return {"overall": overall, "by_route": {"zigzag": {"front_zone_frac": 0.0}},
                "by_placement": {}, "by_density": {}}  # fmt: skip

    monkeypatch.setattr(tune, "evaluate", evaluate)
    monkeypatch.setattr(tune, "summarize", summarize)
    out = tmp_path / "new.jsonl"
    monkeypatch.setattr("sys.argv", ["tune.py", "--seed", "3000", "--stride", "2", "--out",
                                     str(out), "--candidate", "x", "--candidate", "y",
                                     "--against", "y"])  # fmt: skip
    tune.main()
    assert ran == ["y", "x"]
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].startswith("| y | 2 | 0.600 | +0.000 [+0.000, +0.000] |")
    assert lines[3].startswith("| x | 2 | 0.700 | +0.100 [")
    assert [json.loads(line)["candidate"].split(" @")[0] for line in out.open()] == ["y", "x"]


def test_paired_keeps_the_chosen_routes_and_placements(tmp_path, monkeypatch, capsys):
    """Three episodes; by hand: b - a = +0.1 (straight, behind), +0.3 (left curve, behind),
    -0.5 (straight, ahead)."""
    paired = _script("mcts/paired.py")
    episodes = [
        ("0", "straight", "behind"),
        ("1", "left_curve", "behind"),
        ("2", "straight", "ahead"),
    ]
    for name, values in (("a", [0.5, 0.4, 0.9]), ("b", [0.6, 0.7, 0.4])):
        folder = tmp_path / name
        folder.mkdir()
        lines = ["index,route,placement,scenario_digest,front_zone_frac"]
        lines += [f"{i},{r},{p},d{i},{v}" for (i, r, p), v in zip(episodes, values)]
        (folder / "episodes.csv").write_text("\n".join(lines) + "\n")

    def run(*options):
        monkeypatch.setattr(
            "sys.argv", ["paired.py", str(tmp_path / "a"), str(tmp_path / "b"), *options]
        )
        paired.main()
        return capsys.readouterr().out.splitlines()[-1]

    assert run("--placement", "ahead") == "| b | 1 | -0.500 | [+nan, +nan] |"
    row = run("--route", "straight", "--route", "left_curve", "--placement", "behind")
    assert row.startswith("| b | 2 | +0.200 |")
    assert run().startswith("| b | 3 | -0.033 |")


def test_episode_digest_is_repeatable_and_sees_a_changed_trajectory():
    """Two runs of the same seeded episode give one digest; another seed, or the same
    episode with one robot parameter changed by a millimetre per second, another."""
    from dataclasses import replace

    from fa_marl.config import EnvConfig

    digest = _script("scale/episode_digest.py").digest
    config = EnvConfig()
    first = digest(config, 1, seed=3)
    assert first == digest(config, 1, seed=3)
    assert digest(config, 1, seed=4)[0] != first[0]
    slower = config.replace(robot=replace(config.robot, max_speed=0.799))
    assert digest(slower, 1, seed=3)[0] != first[0]


def test_compare_trees_imports_the_package_from_the_tree_it_is_given(tmp_path):
    compare = _script("scale/compare_trees.py")
    result = compare.time_tree(compare.HERE)
    assert Path(result["from"]).resolve().is_relative_to(compare.HERE)
    assert result["velocity"] > 0 and result["planning"] > 0
    with pytest.raises(RuntimeError, match="not from"):  # the installed package, not tmp's
        compare.time_tree(tmp_path)


@pytest.mark.parametrize("workload", ["velocity", "planning"])
def test_stage_times_times_the_stages_of_the_batched_step_and_removes_its_timers(workload):
    import fa_marl.envs.batched as batched
    import fa_marl.envs.batched_planner as batched_planner
    from fa_marl.envs.planner import DWAPlanner

    originals = (DWAPlanner.rollout_parts, batched_planner.plan_many, batched.plan_many)
    stages = _script("scale/stage_times.py")
    rate, per_step = stages.stage_times(2, workload, steps=2)
    expected = set(stages.ENV_STAGES)
    if workload == "planning":
        expected |= {"plan_many", "rollout_parts", "choose"}
    assert expected <= set(per_step) and rate > 0
    assert all(seconds > 0 for seconds in per_step.values())
    # the env's own stages do not nest: together they fit in one step's wall time
    assert sum(per_step[name] for name in stages.ENV_STAGES) < 2 / rate
    assert (DWAPlanner.rollout_parts, batched_planner.plan_many, batched.plan_many) == originals


def test_tree_shape_finds_the_deepest_level_of_a_search_tree():
    """On a tree grown by ``SearchTree`` itself: with 3 actions every node tries all three
    before any is taken twice, so 3 simulations reach level 1, 12 level 2 (3 + 3 x 3) and a
    13th level 3."""
    from fa_marl.algos.mcts.tree import SearchTree

    shape = _script("mcts/tree_shape.py")
    tree = SearchTree(3, depth=4, period=1, gamma=1.0, exploration=0.5, virtual_loss=1.0)
    levels = []
    for _ in range(13):
        paths, nodes = tree.select(1)
        tree.backup(paths, nodes, np.zeros((1, tree.horizon)))
        levels.append(shape.path_levels(tree.children, tree.n_nodes))
    assert levels == [1] * 3 + [2] * 9 + [3]


def test_train_robot_model_draws_its_segments_and_aligns_each_sample_with_its_step():
    script = _script("mcts/train_robot_model.py")
    goals = script.goal_set()
    assert tuple(goals[-1]) == (1.5, 0.0) and len(goals) == 21  # MCTS's 20, the default last
    rng = np.random.default_rng(0)
    draws = [script.draw_segment(goals, rng) for _ in range(4000)]
    in_set = np.array([any((g == row).all() for row in goals) for g, _ in draws])
    default = np.array([(g == goals[-1]).all() for g, _ in draws])
    assert abs(in_set.mean() - 0.75) < 0.03 and abs(default.mean() - (0.15 + 0.6 / 21)) < 0.02
    free = np.array([g for (g, _), known in zip(draws, in_set, strict=True) if not known])
    assert (np.abs(free) <= 3.0).all() and free.std(0).min() > 1.5  # uniform on [-3, 3]^2
    assert abs(np.mean([stands for _, stands in draws]) - 0.15) < 0.02
    (features, changes), *_ = script.collect(2000, 1, np.random.default_rng(1))[0]
    # the command after step t is the command before step t + 1: (v, w) + change = next (v, w)
    np.testing.assert_allclose(features[:-1, 7:9] + changes[:-1], features[1:, 7:9], atol=1e-12)
    assert len(features) > 50 and np.abs(changes).max() > 0.05
    # With obstacle sectors the same draws give the same 9 features, then 8 proximities.
    (seen, same), *_ = script.collect(2000, 1, np.random.default_rng(1), sectors=8)[0]
    assert seen.shape == (len(features), 17)
    np.testing.assert_array_equal(seen[:, :9], features)
    np.testing.assert_array_equal(same, changes)
    assert (seen[:, 9:] >= 0).all() and (seen[:, 9:] <= 1).all() and seen[:, 9:].max() > 0.3


def test_the_open_loop_rollouts_drive_every_model_from_the_same_starts():
    script = _script("mcts/train_robot_model.py")
    from fa_marl.algos.mcts.models import RobotModel
    from fa_marl.algos.mcts.robot_mlp import DEFAULT_CHECKPOINT, load_robot_mlp
    from fa_marl.config import EnvConfig

    config = EnvConfig(robot_action="goal")
    models = {
        "unicycle": RobotModel(config),
        "v2": load_robot_mlp(config, DEFAULT_CHECKPOINT.parent / "robot_mlp_v2.pt"),
    }
    clearance, errors = script.rollout_errors(models, 2100, 1, 60, np.random.default_rng(0))
    n = len(clearance)
    assert n >= 2 and all(e.shape == (n, script.HORIZON) for e in errors.values())
    # one step from the real start, both models are within a few cm of the real robot
    assert all(e[:, 0].max() < 0.05 for e in errors.values())
    assert not np.array_equal(errors["unicycle"], errors["v2"])


def test_pooled_pairs_each_suites_episodes_and_pools_them(tmp_path, monkeypatch, capsys):
    """Two suites in two files; by hand: b - a = (+0.1, +0.3) on s1 and (-0.2,) on s2, pooled
    (+0.1, +0.3, -0.2): mean +0.0667. Rows of other candidates or people are not paired; two
    strides of one seed, or suites of unequal length, are refused."""
    pooled = _script("mcts/pooled.py")

    def write(name, rows):
        path = tmp_path / name
        path.write_text("".join(json.dumps({"candidate": c, "front_zone_by_episode": v}) + "\n"
                                for c, v in rows))  # fmt: skip
        return path

    first = write("1.jsonl", [("a @v1@seed1/every2", [0.5, 0.4]),
                              ("b @v1@seed1/every2", [0.6, 0.7]),
                              ("b vs adversary @v1@seed1/every2", [0.0, 0.0]),
                              ("c @v1@seed2/every3", [0.9])])  # fmt: skip
    second = write("2.jsonl", [("a @v1@seed2/every3", [0.8]), ("b @v1@seed2/every3", [0.6])])
    paired = pooled.paired_by_suite([first, second], "b", "a")
    assert sorted(paired) == ["v1@seed1/every2", "v1@seed2/every3"]
    np.testing.assert_allclose(paired["v1@seed1/every2"], [0.1, 0.3])
    np.testing.assert_allclose(paired["v1@seed2/every3"], [-0.2])
    monkeypatch.setattr("sys.argv", ["pooled.py", "--candidate", "b", "--against", "a",
                                     str(first), str(second)])  # fmt: skip
    pooled.main()
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].startswith("| pooled | 3 | +0.067 | [")
    assert lines[-2] == "| v1@seed2/every3 | 1 | -0.200 | [+nan, +nan] |"
    overlap = write("3.jsonl", [("a @v1@seed1/every4", [0.5]), ("b @v1@seed1/every4", [0.5])])
    with pytest.raises(ValueError, match="v1@seed1/every2 and v1@seed1/every4 share episodes"):
        pooled.paired_by_suite([first, overlap], "b", "a")
    short = write("4.jsonl", [("a @v1@seed5/every2", [0.5, 0.1]), ("b @v1@seed5/every2", [0.5])])
    with pytest.raises(ValueError, match="'b' has 1 episodes, 'a' 2"):
        pooled.paired_by_suite([short], "b", "a")


def test_start_transient_replays_an_episode_by_its_index(monkeypatch, capsys):
    """``--index 148`` picks v1's episode 148 (a far start: the robot 4 m from the person,
    ``EnvConfig.far_distance``) whatever the route filter says; ``--until 20`` prints steps
    0, 10 and 20, each distance/bearing/clearance with ``--clearance``; an index v1 does not
    have is refused by name."""
    script = _script("mcts/start_transient.py")
    argv = ["start_transient.py", "--seed", "6000", "--index", "148", "--until", "20",
            "--clearance", "--candidate", "heuristic"]  # fmt: skip
    monkeypatch.setattr("sys.argv", argv)
    script.main()
    header, row = capsys.readouterr().out.splitlines()
    assert header.startswith("episode 148: ") and ", far, " in header
    points = row.split("every 1 s: ")[1].split()
    assert len(points) == 3 and all(len(p.split("/")) == 3 for p in points)
    assert points[0].startswith("4.00/")
    monkeypatch.setattr("sys.argv", [*argv[:3], "--index", "150", "--candidate", "heuristic"])
    with pytest.raises(SystemExit):
        script.main()
    assert "v1 has no episode [150]" in capsys.readouterr().err


def test_pooled_by_density_groups_each_suites_episodes_by_their_spec():
    """v1's densities repeat every 6 episodes (none, none, sparse, sparse, dense, dense), so
    every 2nd of its 150 holds 25 of each and every 3rd 25 none and 25 sparse. Differences
    +0.1 on the dense episodes of the first suite and -0.2 on the empty scenes of the second,
    0 elsewhere: dense +0.1 (25), none (25 x 0 + 25 x -0.2) / 50 = -0.1, sparse 0 (50)."""
    pooled = _script("mcts/pooled.py")
    pattern = ["none", "none", "sparse", "sparse", "dense", "dense"]
    every2 = np.array([0.1 if pattern[i % 6] == "dense" else 0.0 for i in range(0, 150, 2)])
    every3 = np.array([-0.2 if pattern[i % 6] == "none" else 0.0 for i in range(0, 150, 3)])
    groups = pooled.by_group({"v1@seed1/every2": every2, "v1@seed2/every3": every3}, "density")
    assert list(groups) == ["dense", "none", "sparse"]
    assert [g.size for g in groups.values()] == [25, 50, 50]
    np.testing.assert_allclose([g.mean() for g in groups.values()], [0.1, -0.1, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="has 75 episodes, its rows 74"):
        pooled.by_group({"v1@seed1/every2": every2[:-1]}, "density")
    with pytest.raises(ValueError, match="not a suite key"):
        pooled.suite_of("v1/every2")


def test_the_robust_plot_averages_each_persons_smoke_episodes_per_evaluation(tmp_path):
    """``plot_robust.py``: a hand-written eval_episodes.csv with two evaluations (rows out of
    frame order) and both people; a run without the adversary's episodes is refused."""
    plot = _script("adversary/plot_robust.py")
    run = tmp_path / "run"
    run.mkdir()
    header = "frames,person,episode,return,front_zone_frac\n"
    rows = [
        "800,scripted,0,1,0.6",
        "0,scripted,0,1,0.2",
        "0,scripted,1,1,0.4",
        "0,adversary,0,1,0.1",
        "800,adversary,0,1,0.5",
        "800,scripted,1,1,1.0",
    ]
    (run / "eval_episodes.csv").write_text(header + "\n".join(rows) + "\n")
    curves = plot.read_curves(run)
    assert curves["scripted"]["frames"] == [0, 800]
    assert curves["scripted"]["front_zone_frac"] == pytest.approx([0.3, 0.8])
    assert curves["adversary"]["front_zone_frac"] == pytest.approx([0.1, 0.5])
    (run / "eval_episodes.csv").write_text(header + rows[0] + "\n")
    with pytest.raises(SystemExit, match="no smoke episodes walked by adversary"):
        plot.read_curves(run)


def test_spearman_by_scenarios_reads_each_generation_in_scenario_order(tmp_path, monkeypatch):
    """Four candidates whose dream order is the order of their real means over all four
    scenarios (+1), while the first two scenarios alone rank them in reverse (-1): the
    table has both, read per generation in the trainer's scenario order, and the
    reference run's real means are compared over the first two."""
    script = _script("world_model/spearman_by_scenarios.py")
    run, ref = tmp_path / "run", tmp_path / "ref"
    run.mkdir()
    ref.mkdir()
    # real returns [candidate, scenario]: columns 0-1 reversed, columns 2-3 ten times larger
    real = np.array([[4, 4, 10, 10], [3, 3, 20, 20], [2, 2, 30, 30], [1, 1, 40, 40]], float)
    rows = ["round,generation,candidate,dream_return,real_return"]
    rows += [f"0,9,{i},{i * 1.5},{real[i].mean()}" for i in range(4)]
    rows += [f"0,0,{i},{i},{i}" for i in range(4)]  # measured before the per-scenario table
    (run / "candidates.csv").write_text("\n".join(rows) + "\n")
    episodes = ["round,generation,candidate,scenario_seed,real_return"]
    episodes += [f"0,9,{i},{100 + j},{real[i, j]}" for i in range(4) for j in range(4)]
    (run / "candidate_episodes.csv").write_text("\n".join(episodes) + "\n")
    theirs = ["round,generation,candidate,dream_return,real_return"]
    theirs += [f"0,9,{i},0.0,{real[i, :2].mean() + (0.5 if i == 2 else 0.0)}" for i in range(4)]
    (ref / "candidates.csv").write_text("\n".join(theirs) + "\n")
    out = tmp_path / "table.md"
    argv = ["x", str(run), "--first", "2", "--reference", str(ref), "--out", str(out)]
    monkeypatch.setattr("sys.argv", argv)
    script.main()
    table = out.read_text().splitlines()
    assert len(table) == 3  # header, rule, generation 9: generation 0 has no scenario rows
    row = table[-1].split("|")
    cells = [c.strip() for c in row[1:-1]]
    assert cells[:3] == ["0", "9", "-1.00"] and cells[4] == "+1.00" and cells[6] == "4"
    assert float(cells[3]) == 1.0  # the first two scenarios agree with each other
    # over all four, halves split 0-1 | 2-3 disagree and mixed ones agree: some ceiling
    # below 1, as the library computes it for the whole array (not the first two columns)
    from fa_marl.algos.world_model.cmaes import real_ceiling

    assert float(cells[5]) == pytest.approx(real_ceiling(real), abs=0.005)
    assert float(cells[5]) < 0.9
    assert float(cells[7]) == pytest.approx(0.5)
