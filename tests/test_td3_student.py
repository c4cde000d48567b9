"""The DAgger student of a privileged TD3 actor (``fa_marl.algos.td3.student``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fa_marl.algos.td3 import student as S
from fa_marl.algos.td3 import train as T
from fa_marl.algos.td3.config import TD3Config
from fa_marl.algos.td3.policy import TD3PrivilegedPolicy
from fa_marl.common.manifest import CheckpointError, write_manifest
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import parallel_env
from tests.helpers import TD3_TINY, one_thread  # noqa: F401 (autouse fixture)

GOAL = EnvConfig(robot_action="goal")
#: a privileged TD3 actor in goal mode, a decision every 5 steps, td3's goal box
TEACHER_RUN = {
    **TD3_TINY,
    "frames": 250,
    "eval_interval": 250,
    "action_repeat": 5,
    "goal_box": (-1.0, 4.0, -2.5, 2.5),
    "critic_sees_person": True,
    "actor_sees_person": True,
}
#: a DAgger run of a few short episodes
TINY = dict(
    rounds=1,
    history=3,
    hidden_sizes=(16,),
    people=("scripted",),
    suite="smoke",
    episodes=2,
    max_epochs=3,
    workers=1,
)


@pytest.fixture(scope="module")
def teacher(tmp_path_factory) -> str:
    """A privileged TD3 actor (goal mode, a decision every 5 steps, the box of td3's)."""
    out = tmp_path_factory.mktemp("teacher")
    torch.set_num_threads(1)
    T.train(TD3Config(**TEACHER_RUN), out / "run", progress=False, log=lambda _: None)
    return str(out / "run" / "checkpoints" / "best.pt")


def test_the_stack_holds_the_last_decisions_oldest_first_padded_with_the_first():
    stack = S.DecisionStack(3)
    a, b, c, d = (np.full(2, v, dtype=np.float32) for v in (1, 2, 3, 4))
    np.testing.assert_array_equal(stack.push(a), [1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(stack.push(b), [1, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(stack.push(c), [1, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(stack.push(d), [2, 2, 3, 3, 4, 4])
    stack.reset()
    np.testing.assert_array_equal(stack.push(d), [4, 4, 4, 4, 4, 4])


def test_the_driver_runs_the_students_goal_and_records_the_teachers_on_the_true_views(teacher):
    """Every 5th step the driver records (the student's input, the teacher's action on
    robot_0's and human_0's observations of that step) and sends the student's action, held
    for 5 steps; in round 0 (no student) the teacher's."""
    config = GOAL.replace(max_steps=23)
    t = TD3PrivilegedPolicy(config, checkpoint=teacher)
    student = S.make_student(config, 2, (8,), t.goal_box)
    driver = S.DaggerDriver(t, student, history=2)
    env = parallel_env(config)
    obs, _ = env.reset(seed=4)
    driver.reset(seed=4)
    seen, sent = [], []
    for step in range(23):
        if step % 5 == 0:
            seen.append((obs["robot_0"].copy(), env.unwrapped.observe("human_0").copy()))
        action = driver.act(obs["robot_0"], env.unwrapped)
        sent.append(action)
        obs = env.step({"robot_0": action, "human_0": np.zeros(2)})[0]
    assert len(driver.labels) == len(seen) == 5
    for k, (robot, human) in enumerate(seen):
        with torch.no_grad():
            out = t.actor(
                observation=torch.as_tensor(robot), human_observation=torch.as_tensor(human)
            )
        np.testing.assert_allclose(
            driver.labels[k], out[t.actor.out_keys.index("action")], atol=1e-6
        )
        previous = seen[max(k - 1, 0)][0]
        np.testing.assert_array_equal(driver.inputs[k], np.concatenate([previous, robot]))
        student_goal = S.student_action(student, driver.inputs[k])
        for held in sent[5 * k : 5 * k + 5]:
            np.testing.assert_allclose(held, student_goal, atol=1e-6)
        assert not np.allclose(student_goal, driver.labels[k], atol=1e-3)
    bc = S.DaggerDriver(TD3PrivilegedPolicy(config, checkpoint=teacher), None, history=2)
    obs, _ = env.reset(seed=4)
    bc.reset(seed=4)
    np.testing.assert_array_equal(bc.act(obs["robot_0"], env.unwrapped), bc.labels[0])


def test_held_out_episodes_are_whole_and_their_share():
    def gen(seed):
        return torch.Generator().manual_seed(seed)

    episode = np.repeat(np.arange(40), 7)
    held = S.held_out_episodes(episode, 0.1, gen(3))
    assert len(held) == 4 and len(set(held)) == 4 and set(held) <= set(range(40))
    assert not np.array_equal(held, S.held_out_episodes(episode, 0.1, gen(4)))
    assert len(S.held_out_episodes(np.zeros(5, dtype=int), 0.1, gen(0))) == 1


def test_a_fit_learns_a_map_far_below_the_labels_variance():
    """Labels a fixed smooth function of the inputs: the held-out error of the fit student
    ends far below the labels' variance (what predicting their mean scores)."""
    rng = np.random.default_rng(0)
    cfg = S.StudentConfig(**{**TINY, "hidden_sizes": (64,), "max_epochs": 60, "history": 1})
    n_obs = 111
    x = rng.normal(0, 1, (3000, n_obs)).astype(np.float32)
    w = rng.normal(0, 0.15, (n_obs, 2))
    y = (0.8 * np.tanh(x @ w)).astype(np.float32)
    episode = np.repeat(np.arange(300), 10)
    student, fit = S.fit_student(x, y, episode, GOAL, cfg, None, seed=0)
    gen = torch.Generator().manual_seed(0)  # the fit's split: its seed's generator
    held = np.isin(episode, S.held_out_episodes(episode, cfg.holdout, gen))
    mse = float(((S.student_action(student, x[held]) - y[held]) ** 2).mean())
    assert mse == pytest.approx(fit["val_mse"], rel=1e-4)
    assert mse < 0.1 * float(y[held].var(0).mean())
    assert 1 <= fit["epochs"] <= 60


def _payload_file(tmp_path, teacher, history=2):
    t = TD3PrivilegedPolicy(GOAL, checkpoint=teacher)
    torch.manual_seed(0)
    student = S.make_student(GOAL, history, (8,), t.goal_box)
    cfg = S.StudentConfig(history=history, hidden_sizes=(8,))
    path = tmp_path / "student.pt"
    torch.save(S.student_payload(student, GOAL, cfg, t), path)
    from fa_marl.algos.checkpointed import layout_record

    write_manifest(
        path,
        method="td3-student",
        command="test",
        seed=0,
        env_config=GOAL.to_dict(),
        env_steps=0,
        wall_time_s=0.0,
        layout=layout_record(GOAL),
    )
    return path, student


def test_the_policy_acts_as_its_student_on_its_stack_and_holds_between_decisions(tmp_path, teacher):
    path, student = _payload_file(tmp_path, teacher)
    policy = S.StudentPolicy(GOAL, checkpoint=path)
    policy.reset(seed=0)
    rng = np.random.default_rng(1)
    observations = rng.uniform(-1, 1, (12, 111)).astype(np.float32)
    decided = []
    for step, obs in enumerate(observations):
        action = policy.act(obs)
        if step % 5 == 0:
            decided.append(obs)
            inputs = np.concatenate([decided[max(len(decided) - 2, 0)], obs])
            expected = S.student_action(student, inputs)
        np.testing.assert_allclose(action, expected, atol=1e-6)
    policy.reset()
    np.testing.assert_allclose(
        policy.act(observations[7]),
        S.student_action(student, np.concatenate([observations[7]] * 2)),
        atol=1e-6,
    )


def test_act_batch_is_act_per_env_with_resets_at_step_zero(tmp_path, teacher):
    """Three envs, two of them restarting their episodes at other times: each env's goals
    equal those of a policy of its own run through ``act``."""
    path, _ = _payload_file(tmp_path, teacher, history=3)
    batch = S.StudentPolicy(GOAL, checkpoint=path)
    singles = [S.StudentPolicy(GOAL, checkpoint=path) for _ in range(3)]
    rng = np.random.default_rng(2)
    steps = np.zeros(3, dtype=int)
    for t in range(23):
        obs = rng.uniform(-1, 1, (3, 111)).astype(np.float32)
        for i, restart in ((1, 7), (2, 13)):
            if t == restart:
                steps[i] = 0
        for i in range(3):
            if steps[i] == 0:
                singles[i].reset()
        got = batch.act_batch(obs, steps)
        for i in range(3):
            np.testing.assert_allclose(got[i], singles[i].act(obs[i]), atol=1e-6)
        steps += 1
    with pytest.raises(ValueError, match="step count"):
        batch.act_batch(obs)


def test_the_policy_refuses_a_td3_actor_and_another_layout(tmp_path, teacher):
    with pytest.raises(
        CheckpointError, match="trained by method .td3.; StudentPolicy loads .td3-student."
    ):
        S.StudentPolicy(GOAL, checkpoint=teacher)
    path, _ = _payload_file(tmp_path, teacher)
    with pytest.raises(CheckpointError, match="lidar_rays|observation"):
        S.StudentPolicy(GOAL.replace(lidar_rays=32), checkpoint=path)


def test_config_refuses_bad_values(tmp_path):
    for bad in ({"rounds": 0}, {"holdout": 1.0}, {"lr": float("nan")}, {"people": ()}):
        with pytest.raises(ConfigError):
            S.StudentConfig(**bad)
    with pytest.raises(ConfigError, match="a teacher is needed"):
        S.train_student(S.StudentConfig(**TINY, teacher=""), tmp_path / "a")
    with pytest.raises(CheckpointError, match="not found"):
        S.train_student(S.StudentConfig(**TINY, teacher="no/such.pt"), tmp_path / "b")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def _arrays(run_dir):
    out = {}
    for f in sorted((run_dir / "data").glob("*.npz")):
        with np.load(f) as z:
            out.update({f"{f.stem}/{k}": z[k] for k in z.files})
    payload = torch.load(run_dir / "checkpoints" / "step_000000001.pt", weights_only=True)
    out.update({f"student/{k}": v.numpy() for k, v in payload["student"].items()})
    return out


def test_a_run_resumed_after_a_crash_equals_an_uninterrupted_one(tmp_path, teacher, monkeypatch):
    """Round 0 (the teacher drives), round 1 (its student), the scoring round 2; a crash in
    round 1's episodes, then the same command again: the same data and the same students.
    The rounds' suites are the re-drawn ones of the config's seeds, never the suite's own."""
    cfg = S.StudentConfig(**TINY, teacher=teacher)
    whole = S.train_student(cfg, tmp_path / "whole", progress=False)
    assert [r["round"] for r in whole["rounds"]] == [0, 1, 2]
    assert whole["rounds"][0]["driver"] == "teacher"
    data = np.load(tmp_path / "whole" / "data" / "round_00.npz")
    assert data["labels"].shape[1] == 2 and data["inputs"].shape[1] == 3 * 111
    assert len(data["steps"]) == 2 and data["labels"].shape[0] == sum(
        -(-int(s) // 5) for s in data["steps"]
    )
    real = S.collect_round

    def crash(cfg_, state, round_index, progress=None):
        if round_index == 1:
            raise KeyboardInterrupt
        return real(cfg_, state, round_index, progress)

    monkeypatch.setattr(S, "collect_round", crash)
    with pytest.raises(KeyboardInterrupt):
        S.train_student(cfg, tmp_path / "cut", progress=False)
    assert not (tmp_path / "cut" / "data" / "round_01.npz").exists()
    monkeypatch.setattr(S, "collect_round", real)
    S.train_student(cfg, tmp_path / "cut", progress=False)

    def no_episodes(*args, **kwargs):
        raise AssertionError("a finished run ran episodes again")

    monkeypatch.setattr(S, "collect_round", no_episodes)
    again = S.train_student(cfg, tmp_path / "cut", progress=False)  # finished: read back
    assert again["rounds"][-1] == whole["rounds"][-1]
    a, b = _arrays(tmp_path / "whole"), _arrays(tmp_path / "cut")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    from fa_marl.evaluation.suite import get_suite

    seeds = {s.seed for s in get_suite("smoke").episodes}
    assert cfg.round_seed(0) not in seeds and cfg.round_seed(0) == 5000


@pytest.mark.slow
def test_a_rounds_data_do_not_depend_on_the_worker_count(teacher):
    cfg = S.StudentConfig(**TINY, teacher=teacher)
    one = S.collect_round(cfg, None, 0)
    two = S.collect_round(S.StudentConfig(**{**TINY, "workers": 2}, teacher=teacher), None, 0)
    for key in one:
        np.testing.assert_array_equal(one[key], two[key], err_msg=key)


def test_cli_refuses_bad_arguments_and_a_foreign_teacher(tmp_path, capsys, teacher):
    from fa_marl.cli import main

    command = ["train", "robust-student", "--teacher", teacher, "--out", str(tmp_path / "a")]
    with pytest.raises(SystemExit) as exit_:
        main([*command, "--rounds", "0"])
    assert exit_.value.code == 2 and "--rounds: must be >= 1" in capsys.readouterr().err
    plain = tmp_path / "plain"
    T.train(
        TD3Config(**{**TEACHER_RUN, "critic_sees_person": False, "actor_sees_person": False}),
        plain,
        progress=False,
        log=lambda _: None,
    )
    status = main(
        [
            "train",
            "robust-student",
            "--teacher",
            str(plain / "checkpoints" / "best.pt"),
            "--out",
            str(tmp_path / "b"),
        ]
    )
    assert status == 1
    assert "does not read human_0's observation" in capsys.readouterr().err
