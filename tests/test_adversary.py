"""The adversarial person's reward, term by term on hand-built steps, and the plausibility
report on hand-built trajectories (the expected values worked out by hand)."""

import math

import numpy as np
import pytest

from fa_marl.algos.adversary.plausibility import WalkedEpisode, motion, plausibility_report
from fa_marl.algos.adversary.reward import AdversaryReward
from fa_marl.config import ConfigError, EnvConfig
from tests.helpers import ADVERSARY_TINY

CONFIG = EnvConfig()
QUIET = dict(
    robot_reward=0.0,
    progress_m=0.0,
    person_obstacle_contact=False,
    robot_person_contact=False,
    speed_change=0.0,
    turn_change=0.0,
    route_unfinished_at_end=False,
)


def _reward(**changes):
    return float(AdversaryReward()(CONFIG, **{**QUIET, **changes}))


def test_each_reward_term_alone():
    person, dt = CONFIG.person, CONFIG.dt
    cruise = CONFIG.scenario.person_speed
    assert _reward() == 0.0
    assert _reward(robot_reward=0.75) == pytest.approx(-0.75)  # the robot doing well costs
    assert _reward(robot_reward=-1.0) == pytest.approx(1.0)
    assert _reward(progress_m=cruise * dt) == pytest.approx(1.0)  # one step at cruise speed
    assert _reward(progress_m=cruise * dt / 2) == pytest.approx(0.5)
    assert _reward(person_obstacle_contact=True) == pytest.approx(-1.0)
    assert _reward(robot_person_contact=True) == pytest.approx(-1.0)
    assert _reward(turn_change=-person.max_turn_accel * dt) == pytest.approx(-0.1)
    assert _reward(speed_change=person.max_accel * dt / 2) == pytest.approx(-0.05)
    assert _reward(route_unfinished_at_end=True) == pytest.approx(-50.0)


def test_terms_add_and_broadcast_over_envs():
    reward = AdversaryReward(follow_weight=2.0)(
        CONFIG, **{**QUIET, "robot_reward": np.array([0.5, -0.5]), "robot_person_contact": [1, 0]}
    )
    np.testing.assert_allclose(reward, [-1.0 - 1.0, 1.0])


@pytest.mark.parametrize("field", ["follow_weight", "incomplete_penalty"])
@pytest.mark.parametrize("value", [-0.1, float("nan")])
def test_negative_or_nan_weights_are_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        AdversaryReward(**{field: value})


def _straight(speed=0.5, steps=50, dt=0.1):
    t = np.arange(steps + 1) * dt
    return np.column_stack((speed * t, np.zeros_like(t), np.zeros_like(t)))


def test_motion_of_a_straight_walk():
    m = motion(_straight(), 0.1)
    np.testing.assert_allclose(m["speed"], 0.5)
    np.testing.assert_allclose(m["turn_rate"], 0.0)
    np.testing.assert_allclose(m["speed_change"], 0.0, atol=1e-12)
    assert m["path_length"] == pytest.approx(2.5)


def test_motion_of_a_circle_and_of_a_spin():
    radius, w, dt, steps = 2.0, 0.25, 0.1, 40
    theta = w * dt * np.arange(steps + 1)
    circle = np.column_stack((radius * np.sin(theta), radius * (1 - np.cos(theta)), theta))
    m = motion(circle, dt)
    chord = 2 * radius * math.sin(w * dt / 2) / dt  # the speed along each step's chord
    np.testing.assert_allclose(m["speed"], chord)
    np.testing.assert_allclose(m["turn_rate"], w)
    spin = np.column_stack((np.zeros(steps + 1), np.zeros(steps + 1), theta * 4))
    m = motion(spin, dt)
    np.testing.assert_allclose(m["speed"], 0.0)
    np.testing.assert_allclose(m["turn_rate"], 4 * w)


def test_report_over_a_walker_and_a_spinner():
    dt = 0.1
    walker = WalkedEpisode(_straight(steps=50), dt, route_length=2.5, completed=True)
    theta = 1.0 * dt * np.arange(51)
    spin = np.column_stack((np.ones(51), np.ones(51), theta))
    spinner = WalkedEpisode(spin, dt, route_length=2.5, completed=False, obstacle_collision=True)
    report = plausibility_report([walker, spinner])
    assert report["completion_rate"] == 0.5
    assert report["mean_speed"] == pytest.approx(0.25)  # 0.5 and 0
    assert report["path_over_route"] == pytest.approx(0.5)  # 1 and 0
    assert report["turn_rate_p50"] == pytest.approx(0.5)  # half the steps at 0, half at 1
    assert report["turn_rate_p95"] == pytest.approx(1.0)
    assert report["obstacle_collision_rate"] == 0.5


def test_zero_weights_are_accepted():
    """A term can be switched off: every weight may be 0."""
    fields = AdversaryReward.__dataclass_fields__
    reward = AdversaryReward(**{name: 0.0 for name in fields})
    assert float(reward(CONFIG, **{**QUIET, "robot_reward": 0.75, "progress_m": 0.1})) == 0.0


def test_report_percentiles_and_fields_by_hand():
    """Percentiles over steps built by hand: 100 steps whose speeds are 0.001 i^2 m/s and
    turn rates -0.0001 i^2 rad/s (i = 0..99), so every speed and turn-rate change differs
    and the 95th percentile is not the 96th; a route of 0.5 m (short, but positive)."""
    dt, i = 0.1, np.arange(100.0)
    speed, turn = 1e-3 * i**2, -1e-4 * i**2
    poses = np.zeros((101, 3))
    poses[1:, 0] = np.cumsum(speed * dt)
    poses[1:, 2] = np.cumsum(turn * dt)
    report = plausibility_report([WalkedEpisode(poses, dt, route_length=0.5, completed=True)])
    assert set(report) == {
        "episodes",
        "completion_rate",
        "mean_speed",
        "path_over_route",
        "turn_rate_p50",
        "turn_rate_p95",
        "speed_change_p95",
        "turn_change_p95",
        "obstacle_collision_rate",
    }
    assert report["turn_rate_p95"] == pytest.approx(np.percentile(np.abs(turn), 95))
    assert report["speed_change_p95"] == pytest.approx(np.percentile(np.diff(speed), 95))
    assert report["turn_change_p95"] == pytest.approx(np.percentile(np.abs(np.diff(turn)), 95))
    assert report["mean_speed"] == pytest.approx(speed.mean())
    assert report["path_over_route"] == pytest.approx(speed.sum() * dt / 0.5)
    # one step per episode: no changes to take a percentile of
    step = WalkedEpisode(_straight(steps=1), dt, route_length=1.0, completed=True)
    report = plausibility_report([step])
    assert (report["speed_change_p95"], report["turn_change_p95"]) == (0.0, 0.0)


def test_walked_episodes_read_the_persons_side_of_the_results():
    from types import SimpleNamespace

    from fa_marl.algos.adversary.plausibility import walked_episodes

    poses = _straight(steps=3)
    results = [
        SimpleNamespace(
            person_poses=poses, route_length=4.0, end_reason=end, person_obstacle_collision=hit
        )
        for end, hit in (("route_end", False), ("lost", True))
    ]
    walked = walked_episodes(results, 0.1)
    assert [(w.completed, w.obstacle_collision) for w in walked] == [(True, False), (False, True)]
    assert walked[0].poses is poses and walked[0].route_length == 4.0 and walked[0].dt == 0.1


def test_bad_trajectories_are_refused():
    with pytest.raises(ValueError, match=r"shape \(T \+ 1, 3\)"):
        motion(np.zeros((1, 3)), 0.1)
    with pytest.raises(ValueError, match=r"shape \(T \+ 1, 3\)"):
        motion(np.zeros((5, 2)), 0.1)  # (x, y) without the heading
    with pytest.raises(ValueError, match="finite"):
        motion(np.array([[0, 0, 0], [np.nan, 0, 0]]), 0.1)
    with pytest.raises(ValueError, match="at least one episode"):
        plausibility_report([])
    with pytest.raises(ValueError, match="route length"):
        plausibility_report([WalkedEpisode(_straight(), 0.1, 0.0, True)])


# -- the adversary's training env ------------------------------------------------------
def test_adversary_env_passes_check_env_specs():
    from torchrl.envs.utils import check_env_specs

    from fa_marl.algos.adversary.env import AdversaryTorchRLEnv

    env = AdversaryTorchRLEnv(EnvConfig(robot_action="goal", max_steps=20), num_envs=3)
    check_env_specs(env, seed=0)


def test_adversary_env_rewards_are_the_single_envs_steps_scored_by_the_reward():
    """Wiring: each term gets the single env's value (robot reward, route progress, contacts,
    the person's measured velocity change, an unfinished route at the episode's end)."""
    import torch

    from fa_marl.algos.adversary.env import AdversaryTorchRLEnv
    from fa_marl.algos.policies import heuristic_action
    from fa_marl.envs.follow_ahead import FollowAheadEnv

    config = EnvConfig(robot_action="goal", max_steps=30)
    n, steps = 3, 35
    env = AdversaryTorchRLEnv(config, num_envs=n)
    env.set_seed(21)
    rng = np.random.default_rng(0)
    actions = torch.as_tensor(rng.uniform(-1, 1, (steps, n, 2)), dtype=torch.float32)
    it = iter(actions)

    def policy(td):
        td["action"] = next(it)
        return td

    td = env.rollout(steps, policy, break_when_any_done=False)
    score = AdversaryReward()
    goal = heuristic_action(config, config.best_distance)
    for i in range(n):
        single = FollowAheadEnv(config)
        single.reset(seed=21 + i)
        for t in range(steps):
            before = single.world.velocity[1].copy()
            _, rew, term, trunc, infos = single.step(
                {"robot_0": goal, "human_0": actions[t, i].numpy()}
            )
            info = infos["robot_0"]
            end = single.scenario.route[-1]
            person = single.world.poses()[1]
            route_done = math.hypot(*(person[:2] - end)) < config.route_end_tolerance
            change = single.world.velocity[1] - before
            expected = score(
                config,
                rew["robot_0"],
                rew["human_0"],
                info["person_obstacle_collision"] > 0,
                info["person_collision"] > 0,
                change[0],
                change[1],
                (term["robot_0"] or trunc["robot_0"]) and not route_done,
            )
            assert td["next", "reward"][i, t].item() == pytest.approx(float(expected), abs=1e-5)
            if term["robot_0"] or trunc["robot_0"]:
                single.reset()
    assert td["next", "done"].any()


def test_adversary_env_refuses_a_robot_of_the_wrong_mode_or_without_act_batch():
    from fa_marl.algos.adversary.env import AdversaryTorchRLEnv, HeuristicRobot

    with pytest.raises(ConfigError, match="'goal' mode but config.robot_action is 'velocity'"):
        AdversaryTorchRLEnv(EnvConfig(robot_action="velocity"), robot=HeuristicRobot(CONFIG))

    class Single:
        action_mode = "goal"

        def act(self, observation):
            return np.zeros(2)

    with pytest.raises(TypeError, match="act_batch"):
        AdversaryTorchRLEnv(EnvConfig(robot_action="goal"), robot=Single())


# -- training ---------------------------------------------------------------------------


def _actions(actor, observations):
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC):
        obs = TensorDict({"observation": observations}, batch_size=(len(observations),))
        return actor(obs)["action"].detach().clone()


def _last_person(run_dir, cfg):
    import torch

    from fa_marl.algos.adversary.policy import AdversaryPerson
    from fa_marl.algos.adversary.train import make_actor

    payload = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)["state"]
    actor = make_actor(cfg, 80)
    actor.load_state_dict(payload["actor"]["actor"])
    return AdversaryPerson.from_actor(cfg.env_config(), actor)


def test_a_few_ppo_iterations_change_the_persons_walk(tmp_path):
    import torch

    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.policy import AdversaryPerson
    from fa_marl.algos.adversary.train import make_actor, train

    cfg = AdversaryConfig(**ADVERSARY_TINY)
    counters = train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert counters["frames"] == 320 and counters["updates"] == 2 * 4 * 2
    assert (tmp_path / "eval.csv").read_text().count("\n") == 1 + 3  # frames 0, 160, 320
    assert (tmp_path / "train.csv").read_text().count("\n") == 1 + 2
    torch.manual_seed(cfg.seed)  # train draws the initial actor first after seeding
    initial = AdversaryPerson.from_actor(cfg.env_config(), make_actor(cfg, 80))
    trained = _last_person(tmp_path, cfg)
    observations = np.random.default_rng(0).uniform(-1, 1, (64, 80)).astype(np.float32)
    moved = np.abs(initial.act_batch(observations) - trained.act_batch(observations))
    assert moved.mean() > 1e-3  # 16 Adam steps move the person's mean action
    single = trained.act(observations[3])
    np.testing.assert_allclose(single, trained.act_batch(observations)[3], atol=1e-6)
    # the best checkpoint loads as the registered person policy
    best = AdversaryPerson(cfg.env_config(), checkpoint=tmp_path / "checkpoints" / "best.pt")
    assert best.act(observations[0]).shape == (2,)


def test_an_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path):
    import torch

    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.train import train

    cfg = AdversaryConfig(**ADVERSARY_TINY)
    train(cfg, tmp_path / "whole", progress=False, log=lambda _: None)
    train(cfg, tmp_path / "parts", progress=False, max_segments=1, log=lambda _: None)
    train(cfg, tmp_path / "parts", progress=False, log=lambda _: None)
    for name in ("eval.csv", "train.csv"):
        assert (tmp_path / "whole" / name).read_text() == (tmp_path / "parts" / name).read_text()
    whole = _last_person(tmp_path / "whole", cfg).actor.state_dict()
    parts = _last_person(tmp_path / "parts", cfg).actor.state_dict()
    assert all(torch.equal(whole[k], parts[k]) for k in whole)


def test_a_nan_loss_stops_the_run_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    from torchrl.objectives import ClipPPOLoss

    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.train import train
    from fa_marl.common.files import file_sha256
    from fa_marl.training import NonFiniteLossError

    cfg = AdversaryConfig(**ADVERSARY_TINY)
    train(cfg, tmp_path, progress=False, max_segments=1, log=lambda _: None)
    before = file_sha256(tmp_path / "checkpoints" / "last.pt")
    real = ClipPPOLoss.forward

    def poisoned(self, batch):
        out = real(self, batch)
        out["loss_critic"] = out["loss_critic"] * float("nan")
        return out

    monkeypatch.setattr(ClipPPOLoss, "forward", poisoned)
    with pytest.raises(NonFiniteLossError, match="non-finite"):
        train(cfg, tmp_path, progress=False, log=lambda _: None)
    assert file_sha256(tmp_path / "checkpoints" / "last.pt") == before


def test_a_person_checkpoint_for_another_layout_or_agent_is_refused(tmp_path):
    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.policy import AdversaryPerson
    from fa_marl.algos.adversary.train import train
    from fa_marl.algos.checkpointed import SHIPPED_DIR, CheckpointError, CheckpointMismatchError

    cfg = AdversaryConfig(**{**ADVERSARY_TINY, "frames": 160})
    train(cfg, tmp_path, progress=False, log=lambda _: None)
    best = tmp_path / "checkpoints" / "best.pt"
    with pytest.raises(CheckpointMismatchError, match="lidar_rays|observation"):
        AdversaryPerson(cfg.env_config().replace(lidar_rays=32), checkpoint=best)
    with pytest.raises(CheckpointError, match="trained by method 'td3'|human_0|robot_0"):
        AdversaryPerson(cfg.env_config(), checkpoint=SHIPPED_DIR / "td3_velocity_v3.pt")


def test_adversary_config_refuses_bad_values():
    from fa_marl.algos.adversary.config import AdversaryConfig

    with pytest.raises(ConfigError, match="multiple of num_envs"):
        AdversaryConfig(num_envs=7)
    with pytest.raises(ConfigError, match="minibatch_size"):
        AdversaryConfig(minibatch_size=300)
    with pytest.raises(ConfigError, match="eval_interval"):
        AdversaryConfig(eval_interval=1000)
    with pytest.raises(ConfigError, match="reward"):
        AdversaryConfig(reward={"no_such_weight": 1.0})


def test_a_residual_adversary_with_zero_correction_walks_as_the_scripted_person():
    import torch

    from fa_marl.algos.adversary.env import AdversaryTorchRLEnv
    from fa_marl.algos.policies import heuristic_action
    from fa_marl.envs.follow_ahead import FollowAheadEnv
    from fa_marl.envs.scripted_human import ScriptedHuman

    config = EnvConfig(robot_action="goal", max_steps=25)
    env = AdversaryTorchRLEnv(config, num_envs=2, residual=True)
    env.set_seed(5)
    env.rollout(20, lambda td: td.set("action", torch.zeros(2, 2)), break_when_any_done=False)
    walker, goal = ScriptedHuman(config), heuristic_action(config, config.best_distance)
    for i in range(2):
        single = FollowAheadEnv(config)
        obs, _ = single.reset(seed=5 + i)
        for _ in range(20):
            obs = single.step({"robot_0": goal, "human_0": walker.act(obs["human_0"])})[0]
            if not single.agents:
                obs, _ = single.reset()
        np.testing.assert_allclose(env.batched.poses[i], single.world.poses(), atol=1e-9)


def test_robust_td3_trains_against_the_adversary_in_its_share_of_the_envs(tmp_path):
    """TD3 with adversary_envs: the first k batched envs' people are the adversary (their
    actions are the adversary's, the others' the scripted person's), and a run completes."""
    from fa_marl.algos.adversary.config import AdversaryConfig
    from fa_marl.algos.adversary.policy import AdversaryPerson, MixedPeople
    from fa_marl.algos.adversary.train import train as train_adversary
    from fa_marl.algos.td3 import train as T
    from fa_marl.algos.td3.config import TD3Config
    from fa_marl.envs.scripted_human import ScriptedHuman

    adv_cfg = AdversaryConfig(**{**ADVERSARY_TINY, "frames": 160})
    train_adversary(adv_cfg, tmp_path / "adv", progress=False, log=lambda _: None)
    checkpoint = tmp_path / "adv" / "checkpoints" / "last.pt"
    best = tmp_path / "adv" / "checkpoints" / "best.pt"
    config = adv_cfg.env_config()
    people = MixedPeople(config, AdversaryPerson(config, checkpoint=best), 2)
    observations = np.random.default_rng(1).uniform(0, 1, (4, 80)).astype(np.float32)
    mixed = people.act_batch(observations)
    np.testing.assert_array_equal(mixed[:2], people.adversary.act_batch(observations[:2]))
    np.testing.assert_array_equal(mixed[2:], ScriptedHuman(config).act_batch(observations[2:]))
    assert checkpoint.is_file()
    cfg = TD3Config(
        hidden_sizes=(32, 32),
        buffer_size=1000,
        batch_size=32,
        frames=100,
        init_random_frames=50,
        eval_interval=100,
        frames_per_batch=50,
        eval_episodes=1,
        eval_overrides={"max_steps": 10},
        num_envs=5,
        adversary_envs=2,
        adversary_checkpoint=str(best),
        eval_people=("scripted", "adversary"),
    )
    counters = T.train(cfg, tmp_path / "td3", progress=False, log=lambda _: None)
    assert counters["frames"] == 100
    # each evaluation walks the suite with both people; its summary is their mean
    import csv

    with (tmp_path / "td3" / "eval_episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    with (tmp_path / "td3" / "eval.csv").open() as f:
        summaries = list(csv.DictReader(f))
    assert [(r["frames"], r["person"]) for r in episodes] == [
        ("0", "scripted"), ("0", "adversary"), ("100", "scripted"), ("100", "adversary")
    ]  # fmt: skip
    for summary in summaries:
        rows = [r for r in episodes if r["frames"] == summary["frames"]]
        mean = np.mean([float(r["front_zone_frac"]) for r in rows])
        assert float(summary["front_zone_frac"]) == pytest.approx(mean)
        assert int(summary["episodes"]) == 2
    with pytest.raises(ConfigError, match="eval_people"):
        TD3Config(eval_people=("robot",))
    with pytest.raises(ConfigError, match="adversary_envs"):
        TD3Config(num_envs=5, frames_per_batch=50, eval_interval=100, adversary_envs=6)


def test_the_plausibility_command_reports_a_person_beside_the_scripted_one(tmp_path, capsys):
    import json

    from fa_marl.cli import main

    out = tmp_path / "report.json"
    status = main(
        [
            "plausibility",
            "--suite",
            "smoke",
            "--person",
            "adversary",  # the shipped checkpoint
            "--env",
            "max_steps=30",
            "--workers",
            "1",
            "--no-progress",
            "--json",
            str(out),
        ]
    )
    assert status == 0
    printed = capsys.readouterr().out
    assert "| measure | scripted | adversary |" in printed
    reports = json.loads(out.read_text())["reports"]
    assert set(reports) == {"scripted", "adversary"}
    for report in reports.values():
        assert report["episodes"] == 10
        assert 0 <= report["completion_rate"] <= 1 and report["mean_speed"] > 0
