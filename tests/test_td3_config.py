"""``TD3Config`` bound by bound: each accepted on its edge and refused past it (NaN and
infinity too), the refusal's message in full; dicts back and forth as JSON stores them; the
training and evaluation env configs."""

from __future__ import annotations

import math

import pytest

from fa_marl.algos.td3.config import TRAIN_SCENARIO, TD3Config
from fa_marl.config import ConfigError, EnvConfig
from tests.helpers import refused

NAN, INF = math.nan, math.inf


@pytest.mark.parametrize(
    "name", ["frames", "frames_per_batch", "batch_size", "policy_delay", "eval_interval"]
)
def test_counts_of_at_least_one(name):
    changes = {name: 1}
    if name in ("frames_per_batch", "eval_interval"):
        changes = {"frames_per_batch": 1, "eval_interval": 1}
    assert getattr(TD3Config(**changes), name) == 1
    for bad in (0, -1):
        with refused(f"{name} must be >= 1, got {bad}"):
            TD3Config(**{**changes, name: bad})


def test_num_envs_of_at_least_one():
    with refused("num_envs must be >= 1, got 0"):
        TD3Config(num_envs=0)


@pytest.mark.parametrize("name", ["utd_ratio", "actor_lr", "critic_lr"])
def test_rates_are_finite_and_positive(name):
    assert getattr(TD3Config(**{name: 1e-6}), name) == 1e-6
    for bad in (0.0, -1e-4, NAN, INF):
        with refused(f"{name} must be finite and > 0, got {bad}"):
            TD3Config(**{name: bad})


@pytest.mark.parametrize("name", ["policy_noise", "noise_clip", "exploration_std"])
def test_noise_scales_are_finite_and_not_negative(name):
    assert getattr(TD3Config(**{name: 0.0}), name) == 0.0
    for bad in (-0.01, NAN, INF):
        with refused(f"{name} must be finite and >= 0, got {bad}"):
            TD3Config(**{name: bad})


def test_random_frames_threads_buffer_and_evaluation_episodes():
    assert TD3Config(init_random_frames=0).init_random_frames == 0
    with refused("init_random_frames must be >= 0, got -1"):
        TD3Config(init_random_frames=-1)
    with refused("threads must be >= 1, got 0"):
        TD3Config(threads=0)
    assert TD3Config(buffer_size=1).buffer_size == 1
    with refused("buffer_size must be >= 1, got 0"):
        TD3Config(buffer_size=0)
    assert TD3Config(eval_episodes=1).eval_episodes == 1
    assert TD3Config(eval_episodes=None).eval_episodes is None
    with refused("eval_episodes must be >= 1 or None, got 0"):
        TD3Config(eval_episodes=0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"tau": 0.0}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=0.0, gamma=0.99"),
        ({"tau": 1.01}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=1.01, gamma=0.99"),
        ({"tau": NAN}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=nan, gamma=0.99"),
        ({"gamma": -0.1}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=0.005, gamma=-0.1"),
        ({"gamma": 1.5}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=0.005, gamma=1.5"),
        ({"gamma": NAN}, "tau must lie in (0, 1] and gamma in [0, 1], got tau=0.005, gamma=nan"),
    ],
)
def test_target_rate_and_discount(changes, message):
    with refused(message):
        TD3Config(**changes)


def test_target_rate_and_discount_on_their_edges():
    assert TD3Config(tau=1.0, gamma=0.0).tau == 1.0
    assert TD3Config(gamma=1.0).gamma == 1.0


def test_the_mode_and_the_network_sizes():
    assert TD3Config(mode="velocity").env_config().robot_action == "velocity"
    with refused("mode must be one of ('velocity', 'goal'), got 'wheels'"):
        TD3Config(mode="wheels")
    assert TD3Config(hidden_sizes=(1,)).hidden_sizes == (1,)
    with refused("hidden_sizes must be positive, got (64, 0)"):
        TD3Config(hidden_sizes=(64, 0))


def test_reward_shaping_terms():
    for name in ("termination_reward", "obstacle_collision_reward"):
        assert getattr(TD3Config(**{name: -100.0}), name) == -100.0
        with refused(f"{name} must be finite, got nan"):
            TD3Config(**{name: NAN})
        with refused(f"{name} must be finite, got -inf"):
            TD3Config(**{name: -INF})
    assert TD3Config(obstacle_proximity_cost=0.0).obstacle_proximity_cost == 0.0
    with refused("obstacle_proximity_cost must be finite and >= 0, got -0.5"):
        TD3Config(obstacle_proximity_cost=-0.5)
    with refused("obstacle_proximity_margin must be finite and > 0 m, got 0.0"):
        TD3Config(obstacle_proximity_margin=0.0)


def test_each_start_and_collection_set_up_alone_is_fine():
    assert TD3Config(init_actor="a.pt").init_actor == "a.pt"
    assert TD3Config(init_agent="run").init_agent == "run"
    assert TD3Config(ray_collectors=2).ray_collectors == 2
    assert TD3Config(collector_process=True).collector_process


def test_a_bad_goal_box_is_refused_at_construction():
    with refused(
        "goal_box (4.0, -1.0, -2.5, 2.5) must be two ordered ranges within +-goal_range (5.0 m)"
    ):
        TD3Config(goal_box=(4.0, -1.0, -2.5, 2.5))
    with refused("goal_box is 4 distances (m) for mode 'goal'"):
        TD3Config(mode="velocity", goal_box=(-1.0, 4.0, -2.5, 2.5))


def test_two_envs_are_batched_envs():
    with refused("action_repeat > 1 needs num_envs == 1 (the single env holds it)"):
        TD3Config(action_repeat=2, num_envs=2)
    with refused("adversary_fraction is for one env; batched envs use adversary_envs"):
        TD3Config(adversary_fraction=0.5, num_envs=2)


def test_the_evaluation_interval_counts_real_steps_of_held_actions():
    # 100 decisions of 4 steps each per batch: 400 real steps; 200 is not a multiple
    with refused(
        "eval_interval (200) must be a multiple of frames_per_batch x action_repeat (100 x 4): "
        "checkpoints fall between collector batches"
    ):
        TD3Config(action_repeat=4, eval_interval=200)
    assert TD3Config(action_repeat=4, eval_interval=400).eval_interval == 400


def test_collection_set_ups_that_exclude_each_other():
    with refused("ray_collectors must be >= 0, got -1"):
        TD3Config(ray_collectors=-1)
    with refused("collector_process and ray_collectors are exclusive"):
        TD3Config(ray_collectors=2, collector_process=True)
    with refused("init_actor and init_agent are exclusive: start from one of them"):
        TD3Config(init_actor="a.pt", init_agent="run")
    with refused("actor_warmup_frames must be >= 0, got -5"):
        TD3Config(actor_warmup_frames=-5)


def test_held_actions_and_batches():
    assert TD3Config(action_repeat=5, eval_interval=500).action_repeat == 5
    with refused("action_repeat must be >= 1, got 0"):
        TD3Config(action_repeat=0)
    with refused("action_repeat > 1 needs num_envs == 1 (the single env holds it)"):
        TD3Config(action_repeat=2, num_envs=4, frames_per_batch=100, eval_interval=5000)
    with refused(
        "eval_interval (5000) must be a multiple of frames_per_batch x action_repeat (100 x 3): "
        "checkpoints fall between collector batches"
    ):
        TD3Config(action_repeat=3)
    with refused(
        "frames_per_batch (100) must be a multiple of num_envs (3): every env steps once per "
        "collected frame group"
    ):
        TD3Config(num_envs=3)


def test_adversaries_in_the_training_envs():
    assert TD3Config(num_envs=4, adversary_envs=4).adversary_envs == 4
    with refused("adversary_envs must lie in [0, num_envs=4], got 5"):
        TD3Config(num_envs=4, adversary_envs=5)
    with refused("adversary_envs must lie in [0, num_envs=4], got -1"):
        TD3Config(num_envs=4, adversary_envs=-1)
    with refused("adversary_envs needs num_envs > 1 (batched envs mix the people)"):
        TD3Config(adversary_envs=1)
    assert TD3Config(adversary_fraction=1.0).adversary_fraction == 1.0
    for bad in (1.5, -0.1, NAN):
        with refused(f"adversary_fraction must lie in [0, 1], got {bad}"):
            TD3Config(adversary_fraction=bad)
    with refused("adversary_fraction is for one env; batched envs use adversary_envs"):
        TD3Config(adversary_fraction=0.5, num_envs=4)


def test_evaluation_people_and_suite():
    assert TD3Config(eval_people=("scripted", "adversary")).eval_people == ("scripted", "adversary")
    with refused("eval_people must name scripted and/or adversary, got ['robot']"):
        TD3Config(eval_people=("robot",))
    with refused("eval_people must name scripted and/or adversary, got []"):
        TD3Config(eval_people=())
    with pytest.raises(ConfigError, match="final score"):
        TD3Config(eval_suite="v1")


def test_bad_training_overrides_fail_at_construction():
    with refused(
        "unknown config field 'warp' (known here: " + ", ".join(sorted(EnvConfig().to_dict())) + ")"
    ):
        TD3Config(train_overrides={"warp": 1})


def test_the_training_env_draws_the_wider_world_and_evaluation_the_plain_one():
    config = TD3Config(mode="goal")
    train = config.env_config()
    assert train.robot_action == "goal"
    assert train.scenario.n_obstacles == (0, 12) and train.scenario.n_moving_obstacles == 1
    assert TRAIN_SCENARIO == {"scenario.n_obstacles": [0, 12], "scenario.n_moving_obstacles": 1}
    assert config.eval_config() == EnvConfig(robot_action="goal")
    # empty evaluation overrides: the plain config, not the training scenario
    assert TD3Config(eval_overrides={}).eval_config() == EnvConfig(robot_action="goal")
    faster = TD3Config(eval_overrides={"robot.max_speed": 1.0}).eval_config()
    assert faster.robot.max_speed == 1.0 and faster.robot_action == "goal"


def test_dicts_back_and_forth():
    config = TD3Config(
        mode="goal", hidden_sizes=(64, 32), goal_box=(-1.0, 4.0, -2.5, 2.5),
        eval_people=("scripted", "adversary"), frames=1234,
    )  # fmt: skip
    data = config.to_dict()
    assert data["hidden_sizes"] == [64, 32] and data["goal_box"] == [-1.0, 4.0, -2.5, 2.5]
    assert data["eval_people"] == ["scripted", "adversary"]
    back = TD3Config.from_dict(data)
    assert back == config and isinstance(back.goal_box, tuple)
    assert isinstance(back.hidden_sizes, tuple) and isinstance(back.eval_people, tuple)
    assert TD3Config().to_dict()["goal_box"] is None
    assert TD3Config.from_dict(TD3Config().to_dict()) == TD3Config()
    with refused("unknown TD3Config fields: ['lr', 'zeta']"):
        TD3Config.from_dict({"zeta": 1, "lr": 3e-4})


def test_replace_validates():
    assert TD3Config().replace(frames=10).frames == 10
    with refused("frames must be >= 1, got 0"):
        TD3Config().replace(frames=0)
