"""Fit MCTS's learned robot model (``fa_marl.algos.mcts.robot_mlp``) to the navigation stack,
and measure its open-loop position error beside the unicycle ``RobotModel``'s.

Collection: the episodes of v1 re-drawn with ``--seed`` (one seed or several, one suite after
the other; never v1's own seeds), the scripted
person walking (or standing, in 15% of the segments), the robot in goal mode driven to
goals drawn per segment (``draw_segment``: MCTS's goal set, the heuristic's goal, or one
anywhere within 3 m of the person), each held for 3-15 steps, so the data holds the
stack's transients after a goal switch as well as its steady pursuit. Every step gives one sample:
the features before the step (the goal placed around the person's pose before and after
it) and the change of the robot's command over it; with ``--sectors K`` also the K obstacle
sectors (``robot_mlp.obstacle_sectors``) of the lidar points seen at the segment's start
(``models.stack_points``, held as the search holds a decision's points) and the person's
pose before the step. The last ``--val-frac`` of the episodes are held out for the one-step
R^2.

Open loop (as ``calibrate_robot_model.py``): on ``--eval-episodes`` episodes of v1 re-drawn
with ``--eval-seed``, every 25 steps a copy of the live env is rolled 2 s ahead under one
goal of the set held; each model drives its robot to the same goal around the person's true
poses; the mean position error at 0.5, 1 and 2 s, over all rollouts and over those whose
true path comes within ``NEAR`` m of an obstacle's surface (the robot's centre; true
geometry) and the rest.

    python experiments/mcts/train_robot_model.py --out fa_marl/checkpoints/robot_mlp_v1.pt \\
        --report experiments/mcts/results/robot_mlp_v1_report.json
    python experiments/mcts/train_robot_model.py --sectors 8 \\
        --out fa_marl/checkpoints/robot_mlp_v2.pt \\
        --report experiments/mcts/results/robot_mlp_v2_report.json
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from fa_marl.algos.mcts.config import MCTSConfig
from fa_marl.algos.mcts.models import RobotModel, stack_points
from fa_marl.algos.mcts.robot_mlp import (
    LearnedRobotModel,
    StackMLP,
    obstacle_sectors,
    save_robot_mlp,
    stack_features,
)
from fa_marl.common.files import atomic_write_json
from fa_marl.common.manifest import write_manifest
from fa_marl.envs import FollowAheadEnv
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.geometry import from_frame
from fa_marl.envs.scripted_human import ScriptedHuman
from fa_marl.evaluation.suite import get_suite, suite_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibrate_robot_model import roll_held_goal  # noqa: E402

HORIZON = 20  #: open-loop steps (2 s)
NEAR = 0.7  #: m: a rollout whose true path passes this close to an obstacle is "near"


def goal_set() -> np.ndarray:
    """MCTS's goals (person frame, m), the heuristic's default last."""
    settings = MCTSConfig()
    return np.array(settings.goals() + [settings.default_goal], dtype=float)


def episodes(seed: int, count: int):
    """(config, env, human, observations) for the first ``count`` episodes of v1 re-drawn."""
    for spec in list(get_suite("v1").reseeded(seed).episodes)[:count]:
        config, scenario = suite_scenario(spec, None, {"robot_action": "goal"})
        env = FollowAheadEnv(config)
        obs, _ = env.reset(seed=spec.seed, options={"scenario": scenario})
        yield config, env, ScriptedHuman(config), obs


def collect(seed: int, count: int, rng: np.random.Generator, sectors: int = 0):
    """Per episode: features (T, 9 + sectors) and command changes (T, 2); the env config."""
    goals = goal_set()
    out, config = [], None
    for config, env, human, obs in tqdm(episodes(seed, count), total=count, desc="collect"):
        feats, changes = [], []
        goal, left = goals[-1], 0
        stands = False
        while env.agents:
            if left == 0:
                goal, stands = draw_segment(goals, rng)
                left = int(rng.integers(3, 16))
                points = stack_points(env) if sectors else None
            left -= 1
            state = np.concatenate((env.world.poses()[0], env.world.command[0]))
            person = env.world.poses()[1].copy()
            walk = np.zeros(2) if stands else human(obs[HUMAN_AGENT])
            action = {ROBOT_AGENT: goal / config.goal_range, HUMAN_AGENT: walk}
            obs, *_ = env.step(action)
            g, g_next = from_frame(goal[None], person), from_frame(goal[None], env.world.poses()[1])
            row = stack_features(state[None], g, g_next, config.dt)[0]
            if sectors:
                near = obstacle_sectors(
                    state[None], points, person[:2], config.person.radius, sectors
                )
                row = np.concatenate((row, near[0]))
            feats.append(row)
            changes.append(env.world.command[0] - state[3:])
        out.append((np.array(feats), np.array(changes)))
    return out, config


def draw_segment(goals: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """One segment's goal (person frame, m) and whether the person stands still in it: a
    goal of MCTS's set (60%), the heuristic's (15%) or one drawn uniformly within 3 m of
    the person (25%: goals behind the robot, far away, beside it); the person stands for
    15% of the segments (a goal that does not move)."""
    u = rng.random()
    if u < 0.6:
        goal = goals[rng.integers(len(goals))]
    elif u < 0.75:
        goal = goals[-1]
    else:
        goal = rng.uniform(-3.0, 3.0, size=2)
    return goal, bool(rng.random() < 0.15)


def fit(
    x: np.ndarray, y: np.ndarray, epochs: int, seed: int, hidden: tuple[int, ...] = (64, 64)
) -> StackMLP:
    """Adam (2e-3, batches of 256) on the scaled squared error."""
    torch.manual_seed(seed)
    net = StackMLP(x.mean(0), x.std(0) + 1e-6, y.std(0) + 1e-9, hidden)
    xt, yt = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    opt = torch.optim.Adam(net.parameters(), 2e-3)
    g = torch.Generator().manual_seed(seed)
    for _ in tqdm(range(epochs), desc="fit"):
        order = torch.randperm(len(xt), generator=g)
        for start in range(0, len(xt), 256):
            i = order[start : start + 256]
            loss = ((net(xt[i]) - yt[i]) / net.out_scale).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return net.eval()


def open_loop(models: dict, seed: int, count: int, rng: np.random.Generator) -> dict:
    """Per model, the mean position error (m) at 0.5, 1 and 2 s and the rollout count: over
    all rollouts, and (``near``, ``far``) over those whose true path passes within ``NEAR``
    m of an obstacle and the rest."""
    clearance, errors = rollout_errors(models, seed, count, 25, rng)
    near = clearance < NEAR
    report = {}
    for name, rows in errors.items():
        report[name] = error_summary(rows)
        report[name]["near"] = error_summary(rows[near])
        report[name]["far"] = error_summary(rows[~near])
    return report


def rollout_errors(models: dict, seed: int, count: int, every: int, rng: np.random.Generator):
    """Every ``every`` steps of the first ``count`` episodes of v1 re-drawn with ``seed`` (the
    robot driving to the heuristic's goal), a copy of the env rolled ``HORIZON`` steps under
    a goal of the set drawn with ``rng`` and held, and each model driven from the same start
    to the same goals around the person's true poses, given the lidar points at the start.
    Returns the true path's least clearance (N,; m, true geometry, inf without obstacles)
    and per model the position errors (N, HORIZON), m."""
    goals = goal_set()
    errors: dict[str, list] = {name: [] for name in models}
    clearance = []
    for config, env, human, obs in tqdm(episodes(seed, count), total=count, desc="open loop"):
        while env.agents:
            if env.steps % every == 0:
                a = int(rng.integers(len(goals)))
                truth = roll_held_goal(env, goals[a] / config.goal_range, HORIZON)
                if truth is not None:
                    robot, person = truth
                    clearance.append(env.world.obstacle_geometry().clearance(robot[:, :2]).min())
                    points = stack_points(env)
                    for name, model in models.items():
                        state = np.concatenate((env.world.poses()[0], env.world.command[0]))[None]
                        error = []
                        for t in range(HORIZON):
                            g = from_frame(goals[a][None], person[t])
                            g_next = from_frame(goals[a][None], person[t + 1])
                            model.step(state, g, g_next, points, person[t, :2])
                            error.append(np.hypot(*(state[0, :2] - robot[t, :2])))
                        errors[name].append(error)
            action = {ROBOT_AGENT: goals[-1] / config.goal_range}
            obs, *_ = env.step({**action, HUMAN_AGENT: human(obs[HUMAN_AGENT])})
    return np.array(clearance), {name: np.array(rows) for name, rows in errors.items()}


def error_summary(rows: np.ndarray) -> dict:
    """Mean position error (m) at 0.5, 1 and 2 s over rollouts ``rows`` (N, HORIZON)."""
    if not len(rows):
        return {"rollouts": 0}
    mean = rows.mean(axis=0)
    return {"0.5s": mean[4], "1s": mean[9], "2s": mean[19], "rollouts": len(rows)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--seed", type=int, nargs="+", default=[2000], help="collection suite seeds"
    )
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--val-frac", type=float, default=0.15)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--hidden", type=int, nargs="+", default=[64, 64], help="layer widths")
    parser.add_argument(
        "--sectors", type=int, default=0, help="obstacle sectors the model reads (0: none)"
    )
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--eval-seed", type=int, default=2100)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--out", required=True, help="checkpoint path (.pt)")
    parser.add_argument("--report", default=None, help="JSON report path")
    args = parser.parse_args()
    if 0 in (*args.seed, args.eval_seed):
        parser.error("seed 0 is v1 itself: collect and evaluate on re-drawn suites")
    if args.sectors < 0:
        parser.error(f"--sectors must be >= 0, got {args.sectors}")
    torch.set_num_threads(1)
    start = time.time()
    rng = np.random.default_rng(args.seed[0])
    data = []
    for seed in args.seed:
        episodes_of_seed, config = collect(seed, args.episodes, rng, args.sectors)
        data += episodes_of_seed
    split = len(data) - max(1, round(args.val_frac * len(data)))
    x, y = (np.concatenate(part) for part in zip(*data[:split], strict=True))
    xv, yv = (np.concatenate(part) for part in zip(*data[split:], strict=True))
    net = fit(x, y, args.epochs, args.train_seed, tuple(args.hidden))
    model = LearnedRobotModel(net, config)
    r2 = 1 - ((model.change(xv) - yv) ** 2).mean(0) / yv.var(0)
    settings = MCTSConfig()
    unicycle = RobotModel(config, settings.turn_gain, settings.lead_time)
    errors = open_loop(
        {"unicycle": unicycle, "mlp": model},
        args.eval_seed,
        args.eval_episodes,
        np.random.default_rng(args.eval_seed),
    )
    evaluation = {
        "one_step_r2": {"dv": float(r2[0]), "dw": float(r2[1])},
        "open_loop_position_error_m": errors,
    }
    save_robot_mlp(net, args.out)
    steps = sum(len(f) for f, _ in data)
    write_manifest(
        args.out,
        method="mcts_robot_model",
        command="python " + shlex.join(sys.argv),
        seed=args.train_seed,
        env_config=config.to_dict(),
        env_steps=steps,
        wall_time_s=time.time() - start,
        evaluation=evaluation,
        collection={
            "seed": args.seed[0] if len(args.seed) == 1 else args.seed,
            "episodes": args.episodes,
            "train_samples": len(x),
        },
        **({"obstacle_sectors": args.sectors} if args.sectors else {}),
    )
    if args.report:
        atomic_write_json(args.report, evaluation)
    print(f"{steps} steps; one-step R^2 dv {r2[0]:.3f} dw {r2[1]:.3f}")
    for name, e in errors.items():
        for part, f in (
            ("all", e),
            (f"within {NEAR} m of an obstacle", e["near"]),
            ("the rest", e["far"]),
        ):
            if f["rollouts"]:
                print(
                    f"{name}, {part}: open-loop position error 0.5 s {f['0.5s']:.3f} m, "
                    f"1 s {f['1s']:.3f} m, 2 s {f['2s']:.3f} m ({f['rollouts']} rollouts)"
                )


if __name__ == "__main__":
    main()
