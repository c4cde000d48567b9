"""The track model (issue 10's learned person model with a long memory): features and targets
against tracks built by hand (straight walks, circular arcs), the two inference paths against
each other, checkpoint errors, that it learns a rhythm constant velocity cannot, and the
``mcts`` forecaster's track of the person."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import fa_marl
from fa_marl.algos.mcts.models import PersonForecaster
from fa_marl.algos.mcts.track import (
    TrackNet,
    TrackPredictor,
    TrackSpec,
    mirror_features,
    mirror_targets,
    track_features,
    track_targets,
)
from fa_marl.algos.mcts.track_train import (
    collect_tracks,
    load_track_model,
    load_tracks,
    run_track_episode,
    save_track_model,
    train_track_model,
    training_samples,
)
from fa_marl.algos.policies import make_policy
from fa_marl.common.manifest import CheckpointError
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.scripted_human import ScriptedHuman

DT = 0.1
SPEC = TrackSpec(history_s=2.0, sample_dt=0.5, horizon_s=1.5)  # K = 4 past, J = 3 ahead


def arc_track(n: int, v: float, w: float, start=(3.0, -2.0, 0.7)) -> np.ndarray:
    """(n, 3) world poses, one per DT, of a walk at speed v and turn rate w (exact arc)."""
    x0, y0, th0 = start
    t = DT * np.arange(n)
    th = th0 + w * t
    if w == 0:
        x, y = x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0)
    else:
        x = x0 + v / w * (np.sin(th) - math.sin(th0))
        y = y0 - v / w * (np.cos(th) - math.cos(th0))
    return np.column_stack((x, y, th))


def block(features: np.ndarray, b: int) -> np.ndarray:
    """Block b (0 x, 1 y, 2 sin, 3 cos, 4 valid) of the past samples of the features."""
    k = SPEC.n_past
    return features[:, 2 + b * k : 2 + (b + 1) * k]


def test_features_of_a_straight_walk_are_the_points_behind_the_person():
    track = arc_track(40, v=0.5, w=0.0)
    f = track_features(track, np.array([30]), np.array([[0.5, 0.0]]), SPEC, DT)
    np.testing.assert_allclose(f[0, :2], [0.5, 0.0])
    np.testing.assert_allclose(block(f, 0)[0], [-0.25, -0.5, -0.75, -1.0], atol=1e-6)
    np.testing.assert_allclose(block(f, 1)[0], 0.0, atol=1e-6)
    np.testing.assert_allclose(block(f, 2)[0], 0.0, atol=1e-6)
    np.testing.assert_allclose(block(f, 3)[0], 1.0, atol=1e-6)
    np.testing.assert_array_equal(block(f, 4)[0], 1.0)


def test_features_on_an_arc_match_the_circle_in_the_current_frame():
    """A left turn at rate w: tau seconds ago the person stood at (R sin(-w tau),
    R (1 - cos(w tau))) of its current frame (R = v / w), heading -w tau."""
    v, w = 0.6, 0.4
    track = arc_track(60, v, w)
    f = track_features(track, np.array([50]), np.array([[v, w]]), SPEC, DT)
    tau = 0.5 * np.arange(1, 5)
    r = v / w
    np.testing.assert_allclose(block(f, 0)[0], -r * np.sin(w * tau), atol=1e-5)
    np.testing.assert_allclose(block(f, 1)[0], r * (1 - np.cos(w * tau)), atol=1e-5)
    np.testing.assert_allclose(block(f, 2)[0], -np.sin(w * tau), atol=1e-5)
    np.testing.assert_allclose(block(f, 3)[0], np.cos(w * tau), atol=1e-5)


def test_samples_before_the_track_began_are_zero_and_marked_invalid():
    track = arc_track(40, v=0.5, w=0.3)
    f = track_features(track, np.array([12]), np.zeros((1, 2)), SPEC, DT)
    # 12 steps in: 0.5 and 1.0 s ago exist (steps 7, 2), 1.5 and 2.0 s ago do not.
    np.testing.assert_array_equal(block(f, 4)[0], [1, 1, 0, 0])
    for b in range(4):
        np.testing.assert_array_equal(block(f, b)[0, 2:], 0.0)


def test_targets_on_an_arc_are_the_future_points_of_the_circle():
    v, w = 0.5, -0.6  # a right turn
    track = arc_track(60, v, w)
    y = track_targets(track, SPEC, DT, np.array([10, 20]))
    t = SPEC.horizons
    r = v / w
    for row in y:
        np.testing.assert_allclose(row[:, 0], r * np.sin(w * t), atol=1e-5)
        np.testing.assert_allclose(row[:, 1], r * (1 - np.cos(w * t)), atol=1e-5)
        np.testing.assert_allclose(row[:, 2], np.sin(w * t), atol=1e-5)
        np.testing.assert_allclose(row[:, 3], np.cos(w * t), atol=1e-5)
    with pytest.raises(ValueError, match="past the track's end"):
        track_targets(track, SPEC, DT, np.array([50]))


def test_an_untrained_residual_of_zero_is_constant_velocity():
    net = TrackNet(SPEC, hidden=(8,))
    torch.nn.init.zeros_(net.mlp[-1].weight)
    torch.nn.init.zeros_(net.mlp[-1].bias)
    features = torch.zeros(2, SPEC.n_features)
    features[:, 0] = torch.tensor([0.4, 0.6])
    with torch.no_grad():
        out = net(features)
    np.testing.assert_allclose(out[..., 0].numpy(), np.outer([0.4, 0.6], SPEC.horizons), atol=1e-6)
    np.testing.assert_allclose(out[..., 1:3].numpy(), 0.0, atol=1e-6)
    np.testing.assert_allclose(out[..., 3].numpy(), 1.0, atol=1e-6)


def test_numpy_inference_matches_the_torch_net():
    torch.manual_seed(0)
    net = TrackNet(SPEC, hidden=(16, 16))
    track = arc_track(30, v=0.5, w=0.5)
    velocity = np.tile([0.5, 0.5], (30, 1))
    with torch.no_grad():
        for buffer in (net.in_mean, net.out_mean):
            buffer.normal_()
        for buffer in (net.in_std, net.out_std):
            buffer.uniform_(0.5, 2.0)
        x = torch.as_tensor(track_features(track, np.array([29]), velocity[-1:], SPEC, DT))
        expected = net(x)[0].numpy()
    poses = TrackPredictor(net).predict(track, velocity[-1], DT)
    np.testing.assert_allclose(poses[:, :2], expected[:, :2], atol=1e-5)
    np.testing.assert_allclose(poses[:, 2], np.arctan2(expected[:, 2], expected[:, 3]), atol=1e-5)


def test_checkpoint_round_trip_and_clear_errors(tmp_path):
    net = TrackNet(SPEC, hidden=(8,))
    path = tmp_path / "track.pt"
    save_track_model(net, path)
    loaded = load_track_model(path)
    assert loaded.spec == SPEC
    track = arc_track(30, 0.5, 0.2)
    np.testing.assert_allclose(
        loaded.predict(track, [0.5, 0.2], DT), TrackPredictor(net).predict(track, [0.5, 0.2], DT)
    )
    with pytest.raises(CheckpointError, match="not found"):
        load_track_model(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt is corrupt"):
        load_track_model(tmp_path / "junk.pt")
    torch.save({"format": "something else"}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="is not a fa_marl.track_model/1"):
        load_track_model(tmp_path / "foreign.pt")


ROBOT_SPEC = TrackSpec(history_s=2.0, sample_dt=0.5, horizon_s=1.5, robot_history=True)


def robot_block(features: np.ndarray, spec: TrackSpec = ROBOT_SPEC):
    """(x (N, K+1), y (N, K+1), sin (N,), cos (N,)) of the robot's part of the features."""
    k, first = spec.n_past, spec.n_person_features
    x = features[:, first : first + k + 1]
    y = features[:, first + k + 1 : first + 2 * k + 2]
    return x, y, features[:, first + 2 * k + 2], features[:, first + 2 * k + 3]


def test_robot_features_are_its_positions_in_the_person_frame_beside_the_person_ones():
    """The person walks north (heading pi/2) at v; the robot walks beside it 1 m to the east,
    facing north-east. In the person's current frame (x north, y west) the robot tau s ago
    stood at (-v tau, -1), its heading 45 degrees to the person's right."""
    v, n, now = 0.5, 40, 30
    t = DT * np.arange(n)
    person = np.column_stack((np.zeros(n), v * t, np.full(n, math.pi / 2)))
    robot = person + np.array([1.0, 0.0, -math.pi / 4])
    velocity = np.array([[v, 0.0]])
    f = track_features(person, np.array([now]), velocity, ROBOT_SPEC, DT, robot)
    assert ROBOT_SPEC.n_features == SPEC.n_features + 2 * (ROBOT_SPEC.n_past + 1) + 2 == f.shape[1]
    plain = track_features(person, np.array([now]), velocity, SPEC, DT)
    np.testing.assert_array_equal(f[:, : SPEC.n_features], plain)  # the person's part unchanged
    x, y, sin, cos = robot_block(f)
    np.testing.assert_allclose(x[0], -v * 0.5 * np.arange(5), atol=1e-6)
    np.testing.assert_allclose(y[0], -1.0, atol=1e-6)
    np.testing.assert_allclose([sin[0], cos[0]], [-math.sqrt(0.5), math.sqrt(0.5)], atol=1e-6)
    # 12 steps in: now, 0.5 and 1.0 s ago exist, 1.5 and 2.0 s ago do not (zeros)
    early = track_features(person, np.array([12]), velocity, ROBOT_SPEC, DT, robot)
    x, y, _, _ = robot_block(early)
    np.testing.assert_allclose(x[0], [0.0, -0.25, -0.5, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(y[0], [-1.0, -1.0, -1.0, 0.0, 0.0], atol=1e-6)


def test_a_robot_history_model_without_the_robot_poses_is_a_clear_error():
    track = arc_track(30, 0.5, 0.0)
    with pytest.raises(ValueError, match=r"reads the robot's poses too .*got None"):
        track_features(track, np.array([20]), np.zeros((1, 2)), ROBOT_SPEC, DT)
    with pytest.raises(ValueError, match=r"got \(29, 3\) for a track of \(30, 3\)"):
        track_features(track, np.array([20]), np.zeros((1, 2)), ROBOT_SPEC, DT, track[1:])
    tracks = [{"poses": track, "velocity": np.zeros((30, 2)), "route_type": 0}]
    with pytest.raises(ValueError, match="^1 of 1 tracks have no robot poses"):
        training_samples(tracks, ROBOT_SPEC, DT)
    assert len(training_samples(tracks, SPEC, DT)[0]) > 0  # a plain model needs none
    with pytest.raises(ValueError, match="robot_history must be true or false"):
        TrackSpec(robot_history="yes")


def test_mirrored_robot_features_are_those_of_the_reflected_scene():
    track = arc_track(60, v=0.5, w=0.4) + np.array([0.0, 0.0, 0.3])
    robot = arc_track(60, v=0.7, w=-0.2, start=(4.0, 0.5, 1.9))
    index, velocity = np.array([12, 25]), np.array([[0.5, 0.4], [0.45, 0.35]])
    flipped = velocity * np.array([1.0, -1.0])
    np.testing.assert_allclose(
        track_features(reflected(track), index, flipped, ROBOT_SPEC, DT, reflected(robot)),
        mirror_features(track_features(track, index, velocity, ROBOT_SPEC, DT, robot), ROBOT_SPEC),
        atol=1e-6,
    )


def test_a_robot_history_model_learns_a_person_that_turns_away_from_the_robot(tmp_path):
    """Each person walks straight, then turns away from the robot (robot on its left: a right
    turn at 0.6 rad/s, and the reverse) from the sample on. Its own track cannot tell which
    way; the robot's position can."""
    spec = TrackSpec(history_s=1.0, sample_dt=0.5, horizon_s=2.0, robot_history=True)
    plain_spec = TrackSpec(history_s=1.0, sample_dt=0.5, horizon_s=2.0)
    rng = np.random.default_rng(0)
    tracks = []
    for _ in range(160):
        side = rng.choice([-1.0, 1.0])  # the robot's side, +1 left
        straight = arc_track(15, 0.5, 0.0, start=(0.0, 0.0, 0.0))
        turn = arc_track(26, 0.5, -0.6 * side, start=tuple(straight[-1]))[1:]
        poses = np.concatenate((straight, turn))
        robot = poses + np.array([0.0, side, 0.0])
        velocity = np.column_stack((np.full(len(poses), 0.5), np.zeros(len(poses))))
        tracks.append({"poses": poses, "velocity": velocity, "robot_poses": robot, "route_type": 4})
    kwargs = dict(hidden=(32, 32), epochs=30, progress=False)
    _, plain = train_track_model(tracks, DT, plain_spec, **kwargs)
    net, aware = train_track_model(tracks, DT, spec, **kwargs)
    assert aware["val_error_m"]["all"][-1] < 0.5 * plain["val_error_m"]["all"][-1]
    save_track_model(net, tmp_path / "robot.pt")
    loaded = load_track_model(tmp_path / "robot.pt")
    assert loaded.spec == spec
    t = tracks[0]
    np.testing.assert_allclose(
        loaded.predict(t["poses"][:20], [0.5, 0.0], DT, t["robot_poses"][:20]),
        TrackPredictor(net).predict(t["poses"][:20], [0.5, 0.0], DT, t["robot_poses"][:20]),
    )


def reflected(track: np.ndarray) -> np.ndarray:
    """The walk reflected across the world's x axis: y and every heading negated."""
    return track * np.array([1.0, -1.0, -1.0])


def test_mirrored_features_and_targets_are_those_of_the_reflected_walk():
    """A reflection of the world is a reflection of every person frame: the features and
    targets of the reflected walk, computed from its poses, are the mirrored ones."""
    track = arc_track(60, v=0.5, w=0.4) + np.array([0.0, 0.0, 0.3])  # heading offset too
    index, velocity = np.array([12, 25]), np.array([[0.5, 0.4], [0.45, 0.35]])
    flipped = velocity * np.array([1.0, -1.0])
    np.testing.assert_allclose(
        track_features(reflected(track), index, flipped, SPEC, DT),
        mirror_features(track_features(track, index, velocity, SPEC, DT), SPEC),
        atol=1e-6,
    )
    np.testing.assert_allclose(
        track_targets(reflected(track), SPEC, DT, index),
        mirror_targets(track_targets(track, SPEC, DT, index)),
        atol=1e-6,
    )


def random_net(symmetric: bool) -> TrackNet:
    torch.manual_seed(1)
    net = TrackNet(SPEC, hidden=(16, 16), symmetric=symmetric)
    with torch.no_grad():
        for buffer in (net.in_mean, net.out_mean):
            buffer.normal_()
        for buffer in (net.in_std, net.out_std):
            buffer.uniform_(0.5, 2.0)
    return net


def test_a_symmetric_net_forecasts_the_reflected_walk_as_the_reflected_forecast():
    track = arc_track(30, v=0.5, w=0.5)
    v, w = 0.5, 0.5
    plain, symmetric = TrackPredictor(random_net(False)), TrackPredictor(random_net(True))
    for predictor, holds in ((plain, False), (symmetric, True)):
        forecast = predictor.predict(track, [v, w], DT)
        of_reflected = predictor.predict(reflected(track), [v, -w], DT)
        mirrored = forecast * np.array([1.0, -1.0, -1.0])  # (x, y, theta) in the person frame
        assert np.allclose(of_reflected, mirrored, atol=1e-9) == holds
    # It is the mean of the plain net's forecasts of the walk and, reflected, of its mirror.
    x = track_features(track, np.array([29]), np.array([[v, w]]), SPEC, DT)
    net = random_net(False)
    with torch.no_grad():
        expected = 0.5 * (
            net(torch.as_tensor(x)).numpy()
            + mirror_targets(net(torch.as_tensor(mirror_features(x, SPEC))).numpy())
        )
        got = random_net(True)(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-6)
    poses = symmetric.predict(track, [v, w], DT)
    np.testing.assert_allclose(poses[:, :2], expected[0, :, :2], atol=1e-5)


def test_mirror_training_ships_a_symmetric_net(tmp_path):
    rng = np.random.default_rng(0)
    tracks = []
    for _ in range(10):
        poses = zigzag_track(rng.uniform(3.0, 5.0), rng.uniform(0.0, 5.0), n=60)
        velocity = np.column_stack((np.full(len(poses), 0.5), np.zeros(len(poses))))
        tracks.append({"poses": poses, "velocity": velocity, "route_type": 3})
    plain, plain_report = train_track_model(tracks, DT, SPEC, hidden=(8,), epochs=1, progress=False)
    net, report = train_track_model(
        tracks, DT, SPEC, hidden=(8,), epochs=1, progress=False, mirror=True
    )
    assert not plain.symmetric and net.symmetric and report["mirror"]
    assert report["train_samples"] == plain_report["train_samples"]
    track = tracks[0]["poses"]
    forecast = TrackPredictor(net).predict(track, [0.5, 0.0], DT)
    of_reflected = TrackPredictor(net).predict(reflected(track), [0.5, 0.0], DT)
    np.testing.assert_allclose(of_reflected, forecast * np.array([1.0, -1.0, -1.0]), atol=1e-9)
    assert report["val_samples"] == plain_report["val_samples"]
    save_track_model(net, tmp_path / "sym.pt")
    assert load_track_model(tmp_path / "sym.pt").symmetric
    checkpoint = torch.load(tmp_path / "sym.pt", weights_only=False)
    del checkpoint["symmetric"]  # a checkpoint from before the flag: a plain net
    torch.save(checkpoint, tmp_path / "old.pt")
    assert not load_track_model(tmp_path / "old.pt").symmetric
    checkpoint["symmetric"] = "yes"
    torch.save(checkpoint, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="'symmetric' must be true or false"):
        load_track_model(tmp_path / "bad.pt")


def zigzag_track(leg_s: float, phase_s: float, n: int = 200, v: float = 0.5) -> np.ndarray:
    """A walk whose heading flips between +0.6 and -0.6 rad every ``leg_s`` seconds."""
    t = DT * np.arange(n) + phase_s
    heading = np.where((t // leg_s) % 2 == 0, 0.6, -0.6)
    xy = np.cumsum(v * DT * np.column_stack((np.cos(heading), np.sin(heading))), axis=0)
    return np.column_stack((xy, heading))


def test_it_learns_when_a_rhythmic_walk_turns_which_constant_velocity_cannot():
    """Zig-zags with legs of 3-5 s: 4 s of history shows the last flip and the leg's length,
    so the flip 1-2 s ahead is predictable; constant velocity misses it by about
    v t sin(1.2 rad) at the longest horizon."""
    spec = TrackSpec(history_s=8.0, sample_dt=0.5, horizon_s=2.0)
    rng = np.random.default_rng(0)
    tracks = []
    for _ in range(120):
        poses = zigzag_track(rng.uniform(3.0, 5.0), rng.uniform(0.0, 5.0))
        velocity = np.column_stack((np.full(len(poses), 0.5), np.zeros(len(poses))))
        tracks.append({"poses": poses, "velocity": velocity, "route_type": 3})
    _, report = train_track_model(tracks, DT, spec, hidden=(64, 64), epochs=15, progress=False)
    learned, cv = report["val_error_m"]["all"][-1], report["val_error_cv_m"]["all"][-1]
    assert learned < 0.5 * cv, (learned, cv)


def test_collection_resumes_to_the_same_tracks_and_names_a_corrupt_chunk(tmp_path):
    collect_tracks(tmp_path, 3, chunk=2, workers=1, progress=False)
    first = load_tracks(tmp_path)
    assert len(first) == 3
    assert [t["route_type"] for t in first] == [0, 1, 2]  # episode e walks ROUTE_TYPES[e % 5]
    from fa_marl.hinn.dataset import CollectSettings, episode_config

    for e, t in enumerate(first):  # the robot's poses: from its start, one per person pose
        scenario = episode_config(CollectSettings(seed=7), e)[1]
        assert t["robot_poses"].shape == t["poses"].shape
        np.testing.assert_allclose(t["robot_poses"][0], scenario.robot_start, atol=1e-9)
        np.testing.assert_allclose(t["poses"][0], scenario.person_start, atol=1e-9)
        assert np.linalg.norm(t["robot_poses"][-1, :2] - t["robot_poses"][0, :2]) > 0.5
    (tmp_path / "episodes_000002-000002.npz").unlink()
    assert collect_tracks(tmp_path, 3, chunk=2, workers=1, progress=False) > 0  # only episode 2
    again = load_tracks(tmp_path)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a["poses"], b["poses"])
        np.testing.assert_array_equal(a["robot_poses"], b["robot_poses"])
    collect_tracks(tmp_path, 3, chunk=1, workers=1, progress=False)  # another chunk size
    with pytest.raises(ValueError, match="two collections with different chunk sizes"):
        load_tracks(tmp_path)
    for path in tmp_path.glob("episodes_*-*.npz"):
        if path.name != "episodes_000000-000001.npz":
            path.unlink()
    (tmp_path / "episodes_000000-000001.npz").write_bytes(b"truncated")
    with pytest.raises(ValueError, match="episodes_000000-000001.npz is corrupt"):
        load_tracks(tmp_path)


def test_a_collection_walked_by_another_person_is_recorded_and_kept_apart(tmp_path, monkeypatch):
    """``person`` walks human_0 (here a person that stands still: its track never moves);
    ``collection.json`` names seed and person, and a folder collected otherwise is
    refused before anything is written."""
    import json

    from fa_marl.algos.people import PERSON_POLICIES

    class Standing:
        def __init__(self, config):
            pass

        def reset(self, seed=None):
            pass

        def act(self, observation, env=None):
            return np.array([-1.0, 0.0])  # the slowest speed the action maps to: 0 m/s

    monkeypatch.setitem(PERSON_POLICIES._classes, "standing-test", Standing)
    still = run_track_episode(7, 0, "standing-test")
    walking = run_track_episode(7, 0)
    np.testing.assert_allclose(still["poses"], still["poses"][:1].repeat(len(still["poses"]), 0))
    assert np.ptp(walking["poses"][:, 0]) + np.ptp(walking["poses"][:, 1]) > 1.0
    assert still["route_type"] == walking["route_type"] == 0

    collect_tracks(tmp_path, 1, seed=7, chunk=1, workers=1, progress=False)
    assert json.loads((tmp_path / "collection.json").read_text()) == {
        "seed": 7,
        "person": "scripted",
    }
    with pytest.raises(ValueError, match="collected with .*'person': 'scripted'.* not .*adversary"):
        collect_tracks(tmp_path, 2, seed=7, chunk=1, workers=1, progress=False, person="adversary")
    with pytest.raises(ValueError, match="collected with .*'seed': 7.* not .*'seed': 8"):
        collect_tracks(tmp_path, 2, seed=8, chunk=1, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "collection.json",
        "episodes_000000-000000.npz",
    ]
    # a folder from before collection.json holds the scripted person's tracks
    (tmp_path / "collection.json").unlink()
    with pytest.raises(ValueError, match="earlier collection without collection.json"):
        collect_tracks(tmp_path, 1, seed=7, chunk=1, workers=1, progress=False, person="x")
    assert collect_tracks(tmp_path, 1, seed=7, chunk=1, workers=1, progress=False) == 0
    assert (tmp_path / "collection.json").exists()


def test_the_forecaster_keeps_a_bounded_track_and_forgets_it_on_reset():
    config = EnvConfig(robot_action="goal")
    policy = make_policy("mcts", config, n_simulations=8)  # the track model by default
    env = FollowAheadEnv(config)
    obs, _ = env.reset(seed=3)
    policy.reset(seed=3)
    forecaster: PersonForecaster = policy.forecaster
    spec = forecaster.track_model.spec
    limit = spec.stride(config.dt) * spec.n_past + 1
    human = ScriptedHuman(config)
    for _ in range(limit + 10):
        assert env.agents
        obs, *_ = env.step(
            {"robot_0": policy.act(obs["robot_0"], env), "human_0": human(obs["human_0"])}
        )
    assert len(forecaster.track) == len(forecaster.robot_track) == limit
    np.testing.assert_allclose(forecaster.track[-1], env.history[1, -2])  # before the step
    np.testing.assert_allclose(forecaster.robot_track[-1], env.history[0, -2])
    forecast = forecaster(env, 20)
    np.testing.assert_allclose(forecast[0], env.world.poses()[1], atol=1e-9)
    policy.reset(seed=4)
    assert forecaster.track == [] and forecaster.robot_track == []


def test_unknown_person_model_is_a_clear_error():
    with pytest.raises(ConfigError, match="person_model must be one of"):
        make_policy("mcts", EnvConfig(robot_action="goal"), person_model="psychic")


@pytest.mark.parametrize("name", ["track_v1.pt", "track_mixed_v1.pt", "track_robot_v1.pt"])
def test_the_shipped_track_models_load_against_their_manifests(name):
    from fa_marl.common.manifest import manifest_path, read_manifest

    path = Path(fa_marl.__file__).parent / "checkpoints" / name
    manifest = read_manifest(manifest_path(path))
    assert manifest["checkpoint"] == name and manifest["method"] == "track_model"
    assert isinstance(load_track_model(path), TrackPredictor)  # sha256 and size checked


def test_the_forecaster_feeds_the_robots_own_track_to_a_model_that_reads_it():
    """``mcts-reactive`` plans with ``track_robot_v1``: its forecast moves when the recorded
    robot poses do; ``mcts``'s person-only ``track_v1`` does not."""
    config = EnvConfig(robot_action="goal")
    for name, model, reads_robot in (
        ("mcts-reactive", "track_robot_v1.pt", True),
        ("mcts", "track_v1.pt", False),
    ):
        policy = make_policy(name, config, n_simulations=8)
        assert policy.describe()["track_model"]["checkpoint"].endswith(model)
        env = FollowAheadEnv(config)
        obs, _ = env.reset(seed=5)
        policy.reset(seed=5)
        human = ScriptedHuman(config)
        for _ in range(30):
            obs, *_ = env.step(
                {"robot_0": policy.act(obs["robot_0"], env), "human_0": human(obs["human_0"])}
            )
        forecaster: PersonForecaster = policy.forecaster
        assert forecaster.track_model.spec.robot_history == reads_robot
        before = forecaster(env, 30)
        forecaster.robot_track = [
            pose + np.array([0.0, 2.0, 0.0]) for pose in forecaster.robot_track
        ]
        after = forecaster(env, 30)
        np.testing.assert_allclose(after[0], before[0], atol=1e-12)  # the person's pose now
        assert (np.abs(after - before).max() > 1e-3) == reads_robot
