"""The performance anchors' workloads and the machine speed read off them."""

import math

import pymunk
import pytest

from fa_marl.evaluation import anchors
from fa_marl.evaluation.anchors import ANCHORS, anchor_runs, machine_speed


def test_machine_speed_is_the_geometric_mean_of_measured_over_anchor():
    at = {name: rate for name, (rate, _) in ANCHORS.items()}
    assert machine_speed(at) == pytest.approx(1.0)
    assert machine_speed({name: rate / 2 for name, rate in at.items()}) == pytest.approx(0.5)
    pendulum, physics, lidar = ANCHORS["pendulum"][0], ANCHORS["pymunk_physics"][0], 3_400
    mixed = {"pendulum": 4 * pendulum, "pymunk_physics": physics / 2, "pymunk_lidar": lidar}
    assert machine_speed(mixed) == pytest.approx(math.cbrt(2.0))  # not the mean, 1.5
    with pytest.raises(ValueError, match="pymunk_lidar"):
        machine_speed({"pendulum": 1.0, "pymunk_physics": 1.0})


def test_the_lidar_anchor_casts_64_rays_per_agent_per_step_and_hits(monkeypatch):
    queries, hits = [], []
    query = pymunk.Space.segment_query_first

    def counted(self, start, end, radius, shape_filter):
        hit = query(self, start, end, radius, shape_filter)
        queries.append(shape_filter.group)
        hits.append(hit is not None)
        return hit

    monkeypatch.setattr(pymunk.Space, "segment_query_first", counted)
    runs = anchor_runs(scale=0.01)
    steps = {name: steps for name, (_, steps) in runs.items()}
    runs["pymunk_physics"][0]()
    assert not queries  # physics only
    runs["pymunk_lidar"][0]()
    assert len(queries) == steps["pymunk_lidar"] * 2 * anchors.RAYS
    assert set(queries) == {1, 2}  # each agent's rays skip its own body
    assert 0 < sum(hits) < len(hits)  # obstacles within 5 m, open directions too
