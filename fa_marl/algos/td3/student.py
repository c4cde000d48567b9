"""A robot-view student of a privileged TD3 actor, distilled with DAgger:
``fa-marl train robust-student``.

The teacher is a TD3 actor trained with ``--actor-sees-person`` (``TD3PrivilegedPolicy``): it
reads human_0's observation beside robot_0's, so no robot can run it. The student reads only
what robot_0 sees, its observations at its last ``history`` decisions, and learns to act as
the teacher would (Ross, Gordon and Bagnell, "A Reduction of Imitation Learning and
Structured Prediction to No-Regret Online Learning", AISTATS 2011; the teacher-student set-up
of Chen et al., "Learning by Cheating", CoRL 2019):

- round 0: the teacher drives a round of episodes; every decision is recorded as (the
  student's input, the teacher's action);
- round r >= 1: the student of round r - 1 drives (no mixing with the teacher), every
  decision it meets is labelled with the teacher's action on the true observations (the
  teacher reads human_0's view from the live env), and a fresh student is fit by mean squared
  error to all labels so far, a tenth of the episodes held out for early stopping.

Behaviour cloning alone (round 0's student) fails once it drives: its small errors take it to
states the teacher never visited. DAgger's labels are on the student's own states.

A round is one suite (v1 re-drawn with seed ``suite_seed + 100 * seed + round``, never v1's
seeds) walked by each person in ``people``. Each episode is a pure function of (teacher,
student weights, spec, person), run in worker processes and returned in suite order, so a
round's data do not depend on the number of workers. The run folder holds every round's data
(``data/round_NN.npz``), the student of every round (``checkpoints/step_NNNNNNNNN.pt``, NN
the round, a ``td3-student`` policy file) and ``csv/scalars/*.csv``; it resumes at the next
round.

Units and frames: the input is robot_0's flat observation (``fa_marl.envs.observation``,
already normalised) at each of the last ``history`` decisions, oldest first, each in its own
person frame; the output is the goal action in [-1, 1]^2 (the env's goal mode, squashed into
the teacher's goal box).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import functools
import multiprocessing
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from fa_marl.algos.checkpointed import (
    SHIPPED_DIR,
    CheckpointError,
    layout_record,
)
from fa_marl.algos.policies import register_policy
from fa_marl.algos.td3.policy import _TD3Policy
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs.observation import robot_layout

STUDENT_FORMAT = "fa_marl.td3.student/1"
STACK = "observation_stack"  #: the student's input key
METHOD = "td3-student"


@dataclass(frozen=True)
class StudentConfig:
    """Everything a DAgger run depends on (recorded in the run folder's config.json)."""

    teacher: str = str(SHIPPED_DIR / "td3_privileged_v1.pt")
    """The privileged TD3 actor's policy file (``--actor-sees-person``, goal mode; default
    the shipped one, ``td3-robust``'s teacher)."""
    rounds: int = 10
    """DAgger rounds after round 0 (the teacher's). The exploration (experiments/adversary/
    README.md) saw the student recover from behaviour cloning's collapse within two."""
    seed: int = 0
    """Seeds the fits (initial weights, shuffles, the held-out episodes) and the suites."""
    history: int = 6
    """Decisions the student sees (its observation at each, oldest first): 6 x 0.5 s = 3 s
    at the teacher's action repeat of 5; robot_0's observation alone holds 1 s of track."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """The student MLP's hidden layers (ReLU; TD3's actor size)."""
    people: tuple[str, ...] = ("scripted", "adversary")
    """Who walks each round's suite (person policy names)."""
    suite: str = "v1"
    """The suite re-drawn for every round."""
    episodes: int | None = None
    """Only the first ``episodes`` of the suite per person and round (None: all; small
    values for tests)."""
    suite_seed: int = 5000
    """Round r of seed s runs ``suite`` re-drawn with seed ``suite_seed + 100 s + r`` (the
    tuning suite is seed 1000; no round comes near it)."""
    lr: float = 1e-3
    """Adam's step size for the fits."""
    batch_size: int = 256
    max_epochs: int = 40
    patience: int = 5
    """Early stopping: epochs without a better held-out error before a fit stops; the best
    held-out student is kept."""
    holdout: float = 0.1
    """The fraction of episodes (not rows) each fit holds out."""
    workers: int = 2
    """Processes running a round's episodes (the data do not depend on it)."""

    def __post_init__(self) -> None:
        for name in ("rounds", "history", "batch_size", "max_epochs", "patience", "workers"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 < self.holdout < 1.0:
            raise ConfigError(f"holdout must lie in (0, 1), got {self.holdout}")
        if not (np.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"lr must be a positive number, got {self.lr}")
        if self.episodes is not None and int(self.episodes) < 1:
            raise ConfigError(f"episodes must be >= 1 or None, got {self.episodes}")
        if not self.people:
            raise ConfigError("people must name at least one person policy")
        if any(int(h) < 1 for h in self.hidden_sizes):
            raise ConfigError(f"hidden sizes must be >= 1, got {self.hidden_sizes}")

    def round_seed(self, round_index: int) -> int:
        return self.suite_seed + 100 * self.seed + round_index


# -- the student ----------------------------------------------------------------------------
def make_student(env_config: EnvConfig, history: int, hidden_sizes, goal_box):
    """observation_stack (history x robot observation) -> MLP -> tanh into the goal box:
    TD3's actor (``factories.make_actor``) on a longer input."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.modules import MLP, TanhModule

    from fa_marl.algos.td3.factories import ACTION, action_spec

    spec = action_spec(env_config, goal_box)
    net = MLP(
        in_features=history * robot_layout(env_config).size,
        out_features=spec.shape[-1],
        num_cells=list(hidden_sizes),
        activation_class=torch.nn.ReLU,
    )
    return TensorDictSequential(
        TensorDictModule(net, in_keys=[STACK], out_keys=["param"]),
        TanhModule(in_keys=["param"], out_keys=[ACTION], spec=spec),
    )


def student_action(student, stack: np.ndarray) -> np.ndarray:
    """The student's action(s) for one stack (H * obs,) or a batch (N, H * obs)."""
    from fa_marl.algos.td3.factories import ACTION

    with torch.no_grad():
        out = student(**{STACK: torch.as_tensor(np.asarray(stack, dtype=np.float32))})
    return out[student.out_keys.index(ACTION)].numpy().astype(np.float64)


class DecisionStack:
    """robot_0's observations at its last ``history`` decisions, flat, oldest first; at an
    episode's start the first observation fills the missing places."""

    def __init__(self, history: int) -> None:
        self.history = int(history)
        self.frames: list[np.ndarray] = []

    def reset(self) -> None:
        self.frames = []

    def push(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        self.frames = (self.frames + [obs])[-self.history :]
        padding = [self.frames[0]] * (self.history - len(self.frames))
        return np.concatenate(padding + self.frames)


def student_payload(student, env_config: EnvConfig, cfg: StudentConfig, teacher) -> dict:
    """What the ``td3-student`` policy loads (plain tensors and containers)."""
    return {
        "format": STUDENT_FORMAT,
        "mode": "goal",
        "history": cfg.history,
        "hidden_sizes": list(cfg.hidden_sizes),
        "goal_box": None if teacher.goal_box is None else list(teacher.goal_box),
        "action_repeat": teacher.action_repeat,
        "student": {k: v.detach().clone() for k, v in student.state_dict().items()},
    }


class _StudentPolicy(_TD3Policy):
    """A DAgger student of a privileged TD3 actor: reads robot_0's observations at its last
    ``history`` decisions, decides every ``action_repeat`` steps (the teacher's) and holds
    its goal in between (``_TD3Policy.act``; only the actor's input differs)."""

    action_mode = "goal"
    method = METHOD
    train_hint: ClassVar[str] = "train one with `fa-marl train robust-student`"

    def load_payload(self, payload: Any) -> None:
        if not isinstance(payload, dict) or payload.get("format") != STUDENT_FORMAT:
            raise CheckpointError(
                f"checkpoint {self.checkpoint or ''} is not a TD3 student ({STUDENT_FORMAT})"
            )
        box = payload.get("goal_box")
        self.actor = make_student(
            self.config,
            int(payload["history"]),
            payload["hidden_sizes"],
            None if box is None else tuple(box),
        )
        try:
            self.actor.load_state_dict(payload["student"])
        except RuntimeError as err:
            raise CheckpointError(f"student weights do not fit: {err}") from None
        self.actor.eval()
        self.action_repeat = int(payload["action_repeat"])
        self._stack = DecisionStack(int(payload["history"]))
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._stack.reset()

    def _actor_inputs(self, observation: np.ndarray) -> dict[str, torch.Tensor]:
        """Called on decision steps only: the observation joins the stack."""
        return {STACK: torch.as_tensor(self._stack.push(observation))}

    def act_batch(self, observations: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
        """``act`` for N envs at once (the batched envs' robots): ``steps`` is each env's
        step count in its episode (0 at a reset, which empties that env's stack); an env
        decides where ``steps % action_repeat == 0`` and holds its goal elsewhere."""
        obs = np.asarray(observations, dtype=np.float32).reshape(len(observations), -1)
        if steps is None:
            raise ValueError(
                "the student keeps each env's last decisions and holds its goals: act_batch "
                "needs each env's step count (steps=...)"
            )
        steps = np.asarray(steps).reshape(-1).astype(int)
        history = self._stack.history
        frames = getattr(self, "_batch_frames", None)
        if frames is None or frames.shape[0] != len(obs):
            frames = np.repeat(obs[:, None], history, axis=1)
            self._batch_held = np.zeros((len(obs), 2))
        start, decide = steps == 0, steps % self.action_repeat == 0
        frames[start] = obs[start, None]  # a fresh stack: the first observation everywhere
        later = decide & ~start
        frames[later] = np.concatenate([frames[later, 1:], obs[later, None]], axis=1)
        self._batch_frames = frames
        if decide.any():
            stacks = frames[decide].reshape(int(decide.sum()), -1)
            self._batch_held[decide] = student_action(self.actor, stacks)
        return self._batch_held.copy()


@register_policy("td3-student")
class StudentPolicy(_StudentPolicy):
    """A robot-view DAgger student of a privileged TD3 actor (``fa-marl train
    robust-student``); no shipped checkpoint of its own: ``--policy-arg checkpoint=PATH``."""

    default_checkpoint = None


@register_policy("td3-robust")
class TD3RobustPolicy(_StudentPolicy):
    """The robot that holds up against the adversary: the DAgger student (v4) of the shipped
    privileged TD3 actor (``td3_privileged_v1``, trained against a mix of scripted and
    adversarial people with ``fa-marl train robust-robot --actor-sees-person``). The earlier
    ``td3-robust`` (v3, a TD3 actor on robot_0's view) still runs as ``--policy td3
    --policy-arg checkpoint=fa_marl/checkpoints/td3_robust_v3.pt``."""

    default_checkpoint = SHIPPED_DIR / "td3_robust_v4.pt"


def policy_for_mode(mode: str) -> type[_StudentPolicy]:
    """The student policy class of an action mode (students act in goal mode only)."""
    if mode != "goal":
        raise ValueError(f"TD3 students act in goal mode, not {mode!r}")
    return StudentPolicy


# -- DAgger's episodes ----------------------------------------------------------------------
class DaggerDriver:
    """The robot in a DAgger round: the student drives (the teacher in round 0), the teacher
    labels every decision. Privileged (the teacher reads human_0's view from the live env)."""

    privileged = True
    action_mode = "goal"

    def __init__(self, teacher, student, history: int) -> None:
        self.teacher, self.student = teacher, student
        self.stack = DecisionStack(history)
        self.inputs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset()
        self.teacher.reset(seed)
        self._held, self._steps = None, 0

    def act(self, observation: np.ndarray, env: Any = None) -> np.ndarray:
        if self._steps % self.teacher.action_repeat == 0:
            stack = self.stack.push(observation)
            label = self.teacher.decide(observation, env)  # it reads env's human_0 view
            self.inputs.append(stack)
            self.labels.append(label.astype(np.float32))
            self._held = label if self.student is None else student_action(self.student, stack)
        self._steps += 1
        return self._held.copy()


def _load_teacher(config: EnvConfig, path: str):
    from fa_marl.algos.td3.policy import TD3PrivilegedPolicy

    return TD3PrivilegedPolicy(config, checkpoint=path)


def _episode_job(job) -> dict[str, Any]:
    """One DAgger episode (top level, for "spawn" workers)."""
    from fa_marl.algos.people import PERSON_POLICIES
    from fa_marl.envs.follow_ahead import FollowAheadEnv
    from fa_marl.evaluation.episodes import run_episode
    from fa_marl.evaluation.suite import suite_scenario

    cfg, student_state, spec, person_name = job
    torch.set_num_threads(1)
    config, scenario = suite_scenario(spec, EnvConfig().replace(robot_action="goal"))
    teacher = _load_teacher(config, cfg.teacher)
    student = None
    if student_state is not None:
        student = make_student(config, cfg.history, cfg.hidden_sizes, teacher.goal_box)
        student.load_state_dict(student_state)
        student.eval()
    driver = DaggerDriver(teacher, student, cfg.history)
    env = FollowAheadEnv(config)
    try:
        result = run_episode(env, driver, scenario, spec, PERSON_POLICIES.make(person_name, config))
    finally:
        env.close()
    return {
        "inputs": np.asarray(driver.inputs, dtype=np.float32),
        "labels": np.asarray(driver.labels, dtype=np.float32),
        "front_zone": float(result.metrics["front_zone_frac"]),
        "return": float(result.metrics["return"]),
        "steps": int(result.metrics["length"]),
    }


def collect_round(
    cfg: StudentConfig, student_state: dict | None, round_index: int, progress=None
) -> dict[str, np.ndarray]:
    """One round's episodes (each person over the round's suite), in suite order: the
    inputs (rows, history * obs), labels (rows, 2), each row's episode id, and per episode
    the person's index, front zone, return and length."""
    from fa_marl.evaluation.suite import get_suite

    suite = get_suite(cfg.suite).reseeded(cfg.round_seed(round_index))
    specs = suite.episodes[: cfg.episodes]
    jobs = [(cfg, student_state, spec, p) for p in cfg.people for spec in specs]
    results = []
    with contextlib.ExitStack() as stack:
        run_jobs = map
        if cfg.workers > 1:
            ctx = multiprocessing.get_context("spawn")
            pool = stack.enter_context(
                concurrent.futures.ProcessPoolExecutor(cfg.workers, mp_context=ctx)
            )
            run_jobs = functools.partial(pool.map, chunksize=4)
        for result in run_jobs(_episode_job, jobs):  # in job order
            results.append(result)
            if progress is not None:
                progress.update(1)
    episode = np.concatenate(
        [np.full(len(r["labels"]), i, dtype=np.int64) for i, r in enumerate(results)]
    )
    return {
        "inputs": np.concatenate([r["inputs"] for r in results]),
        "labels": np.concatenate([r["labels"] for r in results]),
        "episode": episode,
        "person": np.array([cfg.people.index(j[3]) for j in jobs], dtype=np.int64),
        "front_zone": np.array([r["front_zone"] for r in results]),
        "return": np.array([r["return"] for r in results]),
        "steps": np.array([r["steps"] for r in results], dtype=np.int64),
    }


# -- the fit --------------------------------------------------------------------------------
def held_out_episodes(
    episode: np.ndarray, fraction: float, generator: torch.Generator
) -> np.ndarray:
    """The ids of ``fraction`` of the episodes in ``episode`` (each row's id; at least one),
    drawn with ``generator``: a fit holds out whole episodes, so held-out rows are never
    neighbours of training rows in time."""
    ids = np.unique(episode)
    n_held = max(1, int(fraction * len(ids)))
    return np.sort(ids[torch.randperm(len(ids), generator=generator).numpy()[:n_held]])


def fit_student(
    inputs: np.ndarray,
    labels: np.ndarray,
    episode: np.ndarray,
    env_config: EnvConfig,
    cfg: StudentConfig,
    goal_box,
    seed: int,
) -> tuple[Any, dict[str, float]]:
    """A fresh student fit to (inputs, labels) by mean squared error, ``cfg.holdout`` of the
    episodes held out; the student of the epoch with the lowest held-out error is returned
    with {train_mse, val_mse, epochs}."""
    from fa_marl.algos.td3.factories import ACTION

    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    student = make_student(env_config, cfg.history, cfg.hidden_sizes, goal_box)
    val_mask = np.isin(episode, held_out_episodes(episode, cfg.holdout, gen))
    x, y = torch.as_tensor(inputs), torch.as_tensor(labels)
    x_tr, y_tr = x[~val_mask], y[~val_mask]
    x_val, y_val = x[val_mask], y[val_mask]
    opt = torch.optim.Adam(student.parameters(), lr=cfg.lr)

    def mse(xb, yb):
        return ((student(**{STACK: xb})[student.out_keys.index(ACTION)] - yb) ** 2).mean()

    best, best_state, since, epochs, train = float("inf"), None, 0, 0, float("nan")
    for epochs in range(1, cfg.max_epochs + 1):
        student.train()
        total = 0.0
        for idx in torch.randperm(len(x_tr), generator=gen).split(cfg.batch_size):
            loss = mse(x_tr[idx], y_tr[idx])
            if not torch.isfinite(loss):
                raise FloatingPointError(f"the student's loss is {loss.item()} at epoch {epochs}")
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        train = total / len(x_tr)
        student.eval()
        with torch.no_grad():
            val = mse(x_val, y_val).item()
        if val < best:
            best, since = val, 0
            best_state = {k: v.detach().clone() for k, v in student.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    student.load_state_dict(best_state)
    student.eval()
    return student, {"train_mse": train, "val_mse": best, "epochs": float(epochs)}


# -- the run --------------------------------------------------------------------------------
def _save_round(path: Path, data: dict[str, np.ndarray]) -> None:
    from fa_marl.common.files import atomic_write_with

    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)

    atomic_write_with(path, write)


def _load_round(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    except Exception as err:  # noqa: BLE001 - numpy raises many types for a bad file
        raise CheckpointError(f"round data {path} cannot be read ({err}); --restart") from None


def train_student(
    cfg: StudentConfig, out: str | Path, *, restart: bool = False, progress: bool | None = None
) -> dict[str, Any]:
    """Run (or resume) DAgger in the run folder ``out``; returns the per-round records."""
    from fa_marl.evaluation.suite import get_suite
    from fa_marl.training.run import TrainingRun, progress_bar

    env_config = EnvConfig().replace(robot_action="goal")
    if not cfg.teacher:
        raise ConfigError("a teacher is needed (--teacher PATH: a TD3 --actor-sees-person actor)")
    teacher = _load_teacher(env_config, cfg.teacher)  # refuses a bad file before any work
    record = dataclasses.asdict(cfg)
    run = TrainingRun(
        out,
        method=METHOD,
        config=record,
        env_config=env_config.to_dict(),
        seed=cfg.seed,
        restart=restart,
        manifest_extra={"layout": layout_record(env_config), "teacher": cfg.teacher},
        config_defaults=record,
    )
    data_dir = run.dir / "data"
    state = run.load_latest() or {"round": -1, "rounds": []}
    rows = [_load_round(data_dir / f"round_{r:02d}.npz") for r in range(state["round"] + 1)]
    student = None
    if state["round"] >= 0:
        student = make_student(env_config, cfg.history, cfg.hidden_sizes, teacher.goal_box)
        student.load_state_dict(state["student"])
    n_episodes = len(cfg.people) * len(get_suite(cfg.suite).episodes[: cfg.episodes])
    for r in range(state["round"] + 1, cfg.rounds + 2):
        t0 = time.perf_counter()
        score_path = data_dir / f"score_{r:02d}.npz"
        if r == cfg.rounds + 1 and score_path.is_file():
            data = _load_round(score_path)  # a finished run run again: its score, read back
        else:
            hide = None if progress is None else not progress
            with progress_bar(n_episodes, desc=f"round {r}", unit="episode", disable=hide) as bar:
                driver_state = None if student is None else student.state_dict()
                data = collect_round(cfg, driver_state, r, bar)
        fronts = {
            p: float(data["front_zone"][data["person"] == i].mean())
            for i, p in enumerate(cfg.people)
        }
        record_r = {
            "round": r,
            "driver": "teacher" if r == 0 else f"student of round {r - 1}",
            **{f"front_zone_{p}": v for p, v in fronts.items()},
            "front_zone": float(data["front_zone"].mean()),
            "return": float(data["return"].mean()),
            "env_steps": int(data["steps"].sum()),
        }
        if r == cfg.rounds + 1:  # the last student's score; its labels are not used
            _save_round(score_path, data)
            state["rounds"].append(record_r)
            run.log(r, **{k: v for k, v in record_r.items() if isinstance(v, float)})
            print(_describe(record_r), flush=True)
            break
        _save_round(data_dir / f"round_{r:02d}.npz", data)
        rows.append(data)
        ep = np.concatenate([d["episode"] + 100_000 * i for i, d in enumerate(rows)])
        student, fit = fit_student(
            np.concatenate([d["inputs"] for d in rows]),
            np.concatenate([d["labels"] for d in rows]),
            ep,
            env_config,
            cfg,
            teacher.goal_box,
            seed=1000 * cfg.seed + r,
        )
        record_r.update(fit, rows=int(len(ep)), wall_s=round(time.perf_counter() - t0, 1))
        state = {
            "round": r,
            "rounds": state["rounds"] + [record_r],
            "student": student.state_dict(),
        }
        export = student_payload(student, env_config, cfg, teacher)
        steps = run.env_steps + record_r["env_steps"]
        run.save(state, r, steps, export=export, keep_export=True, evaluation=record_r)
        run.log(r, **{k: float(v) for k, v in record_r.items() if isinstance(v, (int, float))})
        print(_describe(record_r), flush=True)
    run.close()
    return {"rounds": state["rounds"], "run_dir": str(run.dir)}


def _describe(rec: dict[str, Any]) -> str:
    people = ", ".join(
        f"{k.removeprefix('front_zone_')} {v:.3f}"
        for k, v in rec.items()
        if k.startswith("front_zone_")
    )
    fit = ""
    if "val_mse" in rec:
        fit = (
            f"; held-out mse {rec['val_mse']:.4f} ({int(rec['epochs'])} epochs, {rec['rows']} rows)"
        )
    return f"round {rec['round']} ({rec['driver']} drives): front zone {people}{fit}"
