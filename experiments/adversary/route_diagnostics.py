"""What the privileged TD3 actor (``td3_privileged_v1``) reads in human_0's view, and how much
of it robot_0's view predicts. Suites: v1 re-drawn with seeds 7000-7102 (no tuning suite).

    # the actor with a part of human_0's view replaced (150 episodes, the adversary walking):
    python experiments/adversary/route_diagnostics.py ablate none|guidance|lidar|both
    # teacher-driven episodes (v1 @ 7100-7102, both people): robot_0's last 20 decisions
    # and human_0's route guidance at each decision, into runs/distill/guidance.npz
    python experiments/adversary/route_diagnostics.py collect
    # an MLP from robot_0's last H decisions to the route guidance: held-out R^2
    python experiments/adversary/route_diagnostics.py fit 1 6 20
    # the actor acting on the guidance predicted from the last H decisions
    python experiments/adversary/route_diagnostics.py predicted 20

"guidance" replaces the route guidance with a straight line ahead (the points 1-5 m ahead on
the person's heading), "lidar" the person's scan with an empty one (every ray at range).
"""

from __future__ import annotations

import multiprocessing
import sys
from pathlib import Path

import numpy as np
import torch

from fa_marl.algos.people import PERSON_POLICIES
from fa_marl.algos.td3.policy import TD3PrivilegedPolicy
from fa_marl.config import EnvConfig
from fa_marl.envs.follow_ahead import FollowAheadEnv
from fa_marl.envs.observation import human_layout, robot_layout
from fa_marl.evaluation.episodes import run_episode
from fa_marl.evaluation.runner import evaluate
from fa_marl.evaluation.suite import get_suite, suite_scenario

CONFIG = EnvConfig()
FIELDS = human_layout(CONFIG).slices
OBS = robot_layout(CONFIG).size
DATA = Path("runs/distill/guidance.npz")
LONGEST = 20  #: decisions recorded per row


def _stack(history: list[np.ndarray], h: int) -> np.ndarray:
    frames = history[-h:]
    return np.concatenate([frames[0]] * (h - len(frames)) + frames)


class Ablated(TD3PrivilegedPolicy):
    """The privileged actor with ``part`` of human_0's view replaced."""

    part = "none"

    def _actor_inputs(self, observation):
        inputs = super()._actor_inputs(observation)
        human = inputs["human_observation"].numpy().copy()
        if self.part in ("guidance", "both"):
            ahead = np.stack([np.arange(1, 6), np.zeros(5)], 1) * CONFIG.guidance_spacing
            human[FIELDS["route_guidance"]] = (ahead / CONFIG.position_scale).ravel()
        if self.part in ("lidar", "both"):
            human[FIELDS["lidar"]] = 1.0
        return {**inputs, "human_observation": torch.as_tensor(human)}


def _ablated(part: str) -> type:
    return type(f"Ablated_{part}", (Ablated,), {"part": part})


class Recorder(TD3PrivilegedPolicy):
    """The privileged actor, recording (robot_0's last decisions, route guidance) per decision."""

    def reset(self, seed=None):
        super().reset(seed)
        self.history, self.rows = [], []

    def _actor_inputs(self, observation):
        inputs = super()._actor_inputs(observation)
        self.history.append(inputs["observation"].numpy().copy())
        guidance = inputs["human_observation"].numpy()[FIELDS["route_guidance"]].copy()
        self.rows.append((_stack(self.history, LONGEST), guidance))
        return inputs


def _predictor(h: int) -> torch.nn.Module:
    n_out = FIELDS["route_guidance"].stop - FIELDS["route_guidance"].start
    return torch.nn.Sequential(
        torch.nn.Linear(h * OBS, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, n_out),
    )


class Predicted(TD3PrivilegedPolicy):
    """The privileged actor acting on route guidance predicted from robot_0's decisions."""

    h = 20

    def reset(self, seed=None):
        super().reset(seed)
        self.history = []
        if not hasattr(self, "predictor"):
            self.predictor = _predictor(self.h)
            self.predictor.load_state_dict(torch.load(DATA.with_name(f"guidance_h{self.h}.pt")))

    def _actor_inputs(self, observation):
        inputs = super()._actor_inputs(observation)
        self.history.append(inputs["observation"].numpy().copy())
        human = inputs["human_observation"].numpy().copy()
        with torch.no_grad():
            stack = torch.as_tensor(_stack(self.history, self.h))
            human[FIELDS["route_guidance"]] = self.predictor(stack).numpy()
        return {**inputs, "human_observation": torch.as_tensor(human)}


def _adversary_front_zone(policy: type) -> float:
    results = evaluate(
        policy, get_suite("v1").reseeded(7000), person="adversary", workers=1, progress=False
    )
    return float(np.mean([r.metrics["front_zone_frac"] for r in results]))


def _collect_job(job) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    seed, person, chunk = job
    torch.set_num_threads(1)
    xs, ys, episodes = [], [], []
    for spec in get_suite("v1").reseeded(seed).episodes[chunk::2]:
        config, scenario = suite_scenario(spec, CONFIG.replace(robot_action="goal"))
        env = FollowAheadEnv(config)
        recorder = Recorder(config)
        run_episode(env, recorder, scenario, spec, PERSON_POLICIES.make(person, config))
        env.close()
        episode_id = (seed * 2 + (person != "scripted")) * 1000 + spec.index
        for x, y in recorder.rows:
            xs.append(x)
            ys.append(y)
            episodes.append(episode_id)
    return np.array(xs), np.array(ys), np.array(episodes)


def collect() -> None:
    jobs = [
        (s, p, c) for s in (7100, 7101, 7102) for p in ("scripted", "adversary") for c in (0, 1)
    ]
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        out = pool.map(_collect_job, jobs)
    DATA.parent.mkdir(parents=True, exist_ok=True)
    x, y, e = (np.concatenate([o[i] for o in out]) for i in range(3))
    np.savez_compressed(DATA, X=x, Y=y, E=e)
    print(f"{len(x)} decisions from {len(np.unique(e))} episodes -> {DATA}")


def fit(histories: list[int]) -> None:
    data = np.load(DATA)
    x_all, y_all, episode = data["X"], data["Y"], data["E"]
    rng = np.random.default_rng(0)
    ids = np.unique(episode)
    held = np.isin(episode, rng.permutation(ids)[: len(ids) // 5])  # a fifth of the episodes
    variance = float(y_all[held].var(0).mean())
    for h in histories:
        torch.manual_seed(0)
        x, y = torch.as_tensor(x_all[:, -h * OBS :]), torch.as_tensor(y_all)
        net = _predictor(h)
        opt = torch.optim.Adam(net.parameters(), 1e-3)
        best = float("inf")
        for _ in range(40):
            for idx in torch.as_tensor(rng.permutation(np.where(~held)[0])).split(256):
                loss = ((net(x[idx]) - y[idx]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
            with torch.no_grad():
                mse = float(((net(x[held]) - y[held]) ** 2).mean())
            if mse < best:
                best = mse
                torch.save(net.state_dict(), DATA.with_name(f"guidance_h{h}.pt"))
        print(f"last {h} decisions: held-out mse {best:.4f}, R^2 {1 - best / variance:.3f}")


def main(argv: list[str]) -> None:
    what, args = argv[0], argv[1:]
    if what == "ablate":
        for part in args:
            front = _adversary_front_zone(_ablated(part))
            print(f"{part}: front zone against the adversary {front:.3f}")
    elif what == "collect":
        collect()
    elif what == "fit":
        fit([int(a) for a in args])
    elif what == "predicted":
        h = int(args[0])
        policy = type(f"Predicted_{h}", (Predicted,), {"h": h})
        print(f"guidance predicted from {h} decisions: {_adversary_front_zone(policy):.3f}")
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])
