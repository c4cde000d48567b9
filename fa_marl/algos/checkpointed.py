"""Policies that run a trained checkpoint: loading, verification and the env-fit checks, once.

A learned policy (TD3, World Model, a learned person, the HINN) subclasses
``CheckpointedPolicy`` and supplies only what is its own: how to turn the checkpoint's payload
into a model (``load_payload``) and how to act. The base class, at construction:

1. resolves the checkpoint (the ``checkpoint=PATH`` argument, else the class's shipped
   ``default_checkpoint``; ``--policy-arg checkpoint=PATH`` evaluates a user's own);
2. reads its manifest (``fa_marl.common.manifest``: same folder and stem, ``.json``) and checks
   the checkpoint's SHA-256 against it, so a corrupt or replaced file is refused;
3. checks that the checkpoint fits the env it is about to run in (``check_env``): the
   observation layout of its agent (size, field names and sizes, from
   ``fa_marl.envs.observation``) and, for the robot, the action mode
   (``EnvConfig.robot_action``), each refused with a message that names both sides;
4. reads the payload with ``torch.load(weights_only=True)`` (tensors and plain containers
   only: no code runs from a checkpoint) and hands it to ``load_payload``;
5. inside an evaluation worker process, limits torch to one intra-op thread (see
   ``limit_worker_threads``).

Errors: a missing, unreadable or foreign checkpoint raises ``CheckpointError``, a missing or
mismatching manifest ``ManifestError``; both are ``RuntimeError``\\ s naming the file and the
problem (the CLI maps them to exit status 1). A checkpoint that does not fit the env raises
``CheckpointMismatchError`` (also a ``CheckpointError``).

The layout a checkpoint expects is read from the manifest's ``layout`` entry when the learner
wrote one (``layout_record``, recommended: it survives later changes to the config class) and
otherwise derived from the manifest's ``env_config``.

A minimal subclass::

    @register_policy("td3")
    class TD3Policy(CheckpointedPolicy):
        action_mode = "velocity"
        method = "td3"
        default_checkpoint = SHIPPED / "td3_v1.pt"

        def load_payload(self, payload):
            self.actor = make_actor(self.config)
            self.actor.load_state_dict(payload["actor"])

        def act(self, observation, env=None):
            with torch.no_grad():
                return self.actor(torch.as_tensor(observation)).numpy()
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from pathlib import Path
from typing import Any, ClassVar

from fa_marl.algos.policies import Policy
from fa_marl.common.files import file_sha256
from fa_marl.common.manifest import (
    CheckpointError,
    ManifestError,
    manifest_path,
    read_manifest,
    read_torch_checkpoint,
    verify_checkpoint,
)
from fa_marl.config import ConfigError, EnvConfig
from fa_marl.envs.follow_ahead import HUMAN_AGENT, ROBOT_AGENT
from fa_marl.envs.observation import ObservationLayout, human_layout, robot_layout

#: where shipped checkpoints live (``fa_marl/checkpoints/``)
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "checkpoints"

#: config fields that decide each agent's observation size, named in mismatch messages
LAYOUT_FIELDS = {
    ROBOT_AGENT: ("lidar_rays", "history_len"),
    HUMAN_AGENT: ("lidar_rays", "guidance_waypoints"),
}

#: config fields that change what each agent's observation or action values MEAN without
#: changing their layout (normalisations, ranges, limits); a difference is allowed (a
#: generalisation test may want it) but warned about at loading and listed in
#: ``describe()["env_differences"]``. human_0's observation has no pose history, goal or
#: robot limits, so those fields do not concern a person checkpoint.
MEANING_FIELDS = {
    ROBOT_AGENT: (
        "dt",
        "lidar_range",
        "lidar_fov",
        "history_dt",
        "position_scale",
        "goal_range",
        "robot",
        "person",
    ),
    HUMAN_AGENT: ("dt", "lidar_range", "lidar_fov", "position_scale", "guidance_spacing", "person"),
}

#: the manifest entries that ``describe()`` repeats
DESCRIBED_MANIFEST_KEYS = (
    "method",
    "command",
    "seed",
    "env_steps",
    "wall_time_s",
    "code_version",
    "created",
)


class CheckpointMismatchError(CheckpointError):
    """A checkpoint trained for another observation layout or action mode than the env's."""


def layout_record(config: EnvConfig, agent: str = ROBOT_AGENT) -> dict[str, Any]:
    """What a learner records in its manifest (``write_manifest(..., layout=...)``) so that
    ``CheckpointedPolicy`` can check the fit: the agent, its observation fields
    (``[name, size]`` in order), their total size, and the robot's action mode."""
    layout = agent_layout(config, agent)
    record: dict[str, Any] = {
        "agent": agent,
        "observation_size": layout.size,
        "observation_fields": [[f.name, f.size] for f in layout.fields],
        "action_mode": config.robot_action if agent == ROBOT_AGENT else "velocity",
    }
    record.update({key: getattr(config, key) for key in LAYOUT_FIELDS[agent]})
    return record


def agent_layout(config: EnvConfig, agent: str) -> ObservationLayout:
    if agent == ROBOT_AGENT:
        return robot_layout(config)
    if agent == HUMAN_AGENT:
        return human_layout(config)
    raise ValueError(f"agent must be {ROBOT_AGENT!r} or {HUMAN_AGENT!r}, got {agent!r}")


def in_worker_process() -> bool:
    """True inside a process started by ``multiprocessing`` (the evaluation runner's spawn
    workers, a collector's workers), False in the main process."""
    return multiprocessing.parent_process() is not None


def limit_worker_threads() -> bool:
    """In a worker process, set torch's intra-op threads to 1; return whether it did.

    Why: the evaluation runner starts one worker per core and each runs one episode at a
    time, so the cores are already used by processes; a per-step forward pass of a small net
    gains nothing from more threads, and N workers with N threads each oversubscribe the
    machine (the HINN's training measured 20x slower epochs with 2 threads on 2 shared
    cores). The main process is left alone: the CLI's in-process evaluation (``--workers 1``)
    and a user's notebook keep the thread count they chose.
    """
    if not in_worker_process():
        return False
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    return True


def display_path(path: Path) -> str:
    """``path`` relative to the repository root when it lies inside it (messages)."""
    root = SHIPPED_DIR.parents[1]
    try:
        return str(path.resolve().relative_to(root))
    except ValueError:
        return str(path)


class CheckpointedPolicy(Policy):
    """Base class of policies that run a trained checkpoint (with its manifest).

    Class attributes a subclass sets:

    - ``default_checkpoint``: the shipped checkpoint (``SHIPPED_DIR / "x_v1.pt"``) or None;
    - ``method``: the manifest's ``method`` it accepts (None: any);
    - ``agent``: whose observation the checkpoint reads: ``"robot_0"`` (default) or
      ``"human_0"`` (a learned person: no robot action-mode checks);
    - ``train_hint``: how to produce a checkpoint, appended to the not-found message;
    - ``require_manifest``: refuse a checkpoint without a manifest (default True).

    Hooks: ``load_payload(payload)`` (build the model; raise ``CheckpointError`` for a bad
    payload), optionally ``read_payload(path)`` (a format other than a torch file) and
    ``check_env(manifest)`` (another fit check, e.g. the HINN's feature spec).

    Args:
        config: the env config the policy will act in.
        checkpoint: a checkpoint path (default: ``default_checkpoint``).
    """

    default_checkpoint: ClassVar[Path | None] = None
    method: ClassVar[str | None] = None
    agent: ClassVar[str] = ROBOT_AGENT
    train_hint: ClassVar[str] = ""
    require_manifest: ClassVar[bool] = True

    def __init__(self, config: EnvConfig, checkpoint: str | os.PathLike | None = None) -> None:
        self.init_unloaded(config)
        self.load(checkpoint)

    def init_unloaded(self, config: EnvConfig) -> None:
        """The ``Policy`` set-up without a checkpoint (for a subclass that can also run
        without one, e.g. the HINN policy on a physics predictor)."""
        if self.agent == ROBOT_AGENT:
            Policy.__init__(self, config)  # checks config.robot_action against action_mode
        else:
            self.config = config  # a person: always velocity actions
        self.checkpoint: Path | None = None
        self.checkpoint_sha256: str | None = None
        self.manifest: dict[str, Any] | None = None
        self.threads_limited = False

    # -- loading -----------------------------------------------------------------------
    @classmethod
    def available(cls) -> tuple[bool, str]:
        """Whether the shipped checkpoint exists (``fa-marl compare`` skips the policy
        otherwise), and why not."""
        if cls.default_checkpoint is None:
            return False, f"{cls.__name__} ships no checkpoint (pass checkpoint=PATH)"
        if not Path(cls.default_checkpoint).is_file():
            return False, f"no shipped checkpoint {display_path(Path(cls.default_checkpoint))}"
        return True, ""

    def resolve_checkpoint(self, checkpoint: str | os.PathLike | None) -> Path:
        if checkpoint is not None and str(checkpoint) != "":
            return Path(checkpoint)
        if self.default_checkpoint is None:
            raise CheckpointError(
                f"{type(self).__name__} has no shipped checkpoint: pass checkpoint=PATH "
                "(--policy-arg checkpoint=PATH)"
            )
        return Path(self.default_checkpoint)

    def load(self, checkpoint: str | os.PathLike | None = None) -> None:
        """Resolve, verify, fit-check and load ``checkpoint`` (see the module docstring)."""
        path = self.resolve_checkpoint(checkpoint)
        if not path.is_file():
            hint = f": {self.train_hint}" if self.train_hint else ""
            raise CheckpointError(f"checkpoint {path} not found{hint}")
        self.manifest = self.read_manifest(path)
        if self.manifest is not None:
            self.checkpoint_sha256 = verify_checkpoint(path, self.manifest)
            wanted = self.method
            if wanted is not None and self.manifest["method"] != wanted:
                raise CheckpointMismatchError(
                    f"checkpoint {path} was trained by method {self.manifest['method']!r}; "
                    f"{type(self).__name__} loads {wanted!r} checkpoints"
                )
            self.check_env(path, self.manifest)
            self.warn_env_differences(path)
        else:
            self.checkpoint_sha256 = file_sha256(path)
        self.checkpoint = path
        self.load_payload(self.read_payload(path))
        self.threads_limited = limit_worker_threads()

    def read_manifest(self, path: Path) -> dict[str, Any] | None:
        """The checkpoint's manifest; a missing one is a ``ManifestError`` unless
        ``require_manifest`` is False (then None)."""
        mpath = manifest_path(path)
        if not mpath.is_file():
            if not self.require_manifest:
                return None
            raise ManifestError(
                f"manifest {mpath} of checkpoint {path} does not exist: a checkpoint is loaded "
                "only with its manifest (fa_marl.common.manifest.write_manifest writes one)"
            )
        return read_manifest(mpath)

    def read_payload(self, path: Path) -> Any:
        """The checkpoint's content: ``torch.load(weights_only=True)`` on the CPU."""
        return read_torch_checkpoint(path)

    def load_payload(self, payload: Any) -> None:
        """Build the model from the checkpoint's content (subclasses)."""
        raise NotImplementedError

    # -- fit to the env ----------------------------------------------------------------
    def trained_config(self, path: Path, manifest: dict[str, Any]) -> EnvConfig:
        """The env config the checkpoint was trained on (from its manifest)."""
        try:
            return EnvConfig.from_dict(manifest["env_config"])
        except (ConfigError, TypeError, ValueError, KeyError) as err:
            raise ManifestError(
                f"manifest {manifest_path(path)} has an env_config this version cannot read: {err}"
            ) from None

    def check_env(self, path: Path, manifest: dict[str, Any]) -> None:
        """Refuse a checkpoint whose action mode or observation layout differs from the env's
        (``CheckpointMismatchError`` naming both sides)."""
        config = self.config
        record = manifest.get("layout")
        if not isinstance(record, dict):
            record = layout_record(self.trained_config(path, manifest), self.agent)
        if record.get("agent", self.agent) != self.agent:
            raise CheckpointMismatchError(
                f"checkpoint {path} is a policy for {record['agent']}, "
                f"{type(self).__name__} acts for {self.agent}"
            )
        want = layout_record(config, self.agent)
        if self.agent == ROBOT_AGENT and record["action_mode"] != want["action_mode"]:
            raise CheckpointMismatchError(
                f"checkpoint {path} was trained with robot_action={record['action_mode']!r} but "
                f"the env has {want['action_mode']!r}"
            )
        fields_ckpt = [tuple(f) for f in record["observation_fields"]]
        fields_env = [tuple(f) for f in want["observation_fields"]]
        if record["observation_size"] != want["observation_size"] or fields_ckpt != fields_env:
            keys = LAYOUT_FIELDS[self.agent]

            def why(r: dict[str, Any]) -> str:
                return ", ".join(f"{k}={r[k]}" for k in keys if k in r)

            differing = [
                f"{a[0]} {a[1]} vs {b[0]} {b[1]}" for a, b in zip(fields_ckpt, fields_env) if a != b
            ]
            if len(fields_ckpt) != len(fields_env):
                differing.append(f"{len(fields_ckpt)} fields vs {len(fields_env)}")
            raise CheckpointMismatchError(
                f"checkpoint {path} expects a {record['observation_size']}-value {self.agent} "
                f"observation ({why(record)}) but the env gives {want['observation_size']} "
                f"({why(want)}); fields differ: {'; '.join(differing)}"
            )

    def warn_env_differences(self, path: Path) -> None:
        """A ``RuntimeWarning`` naming the ``MEANING_FIELDS`` where the env differs from the
        checkpoint's training env (e.g. ``history_dt``: the same layout, another meaning),
        so that a mismatch a user did not intend is seen; an intended one (a generalisation
        test) runs as asked."""
        diff = self.env_differences()
        if diff:
            trained = self.manifest["env_config"]  # env_differences found fields there
            now = self.config.to_dict()
            sides = "; ".join(_differing(k, trained[k], now[k]) for k in diff)
            warnings.warn(
                f"checkpoint {display_path(path)} runs in an env that differs from its training "
                f"env ({sides}): its observations or actions mean something else here",
                RuntimeWarning,
                stacklevel=4,  # the code that built the policy
            )

    def env_differences(self) -> list[str]:
        """Config fields (``MEANING_FIELDS``) where the env differs from the training env."""
        if self.manifest is None:
            return []
        trained = self.manifest.get("env_config", {})
        now = self.config.to_dict()
        fields = MEANING_FIELDS[type(self).agent]  # a subclass may hold a model as .agent
        return [k for k in fields if k in trained and _plain(trained[k]) != _plain(now[k])]

    # -- identity ----------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """The checkpoint, its SHA-256 and what its manifest says about its making."""
        out: dict[str, Any] = {
            "checkpoint": str(self.checkpoint),
            "checkpoint_sha256": self.checkpoint_sha256,
            "manifest": None,
        }
        if self.manifest is not None:
            out["manifest"] = {k: self.manifest.get(k) for k in DESCRIBED_MANIFEST_KEYS}
            diff = self.env_differences()
            if diff:
                out["env_differences"] = diff
        return out


def _differing(name: str, trained: Any, now: Any) -> str:
    """``"robot.max_speed: trained 0.8, now 1.0"`` for each (sub-)field that differs."""
    if isinstance(trained, dict) and isinstance(now, dict):
        return "; ".join(
            _differing(f"{name}.{k}", trained[k], now.get(k))
            for k in trained
            if _plain(trained[k]) != _plain(now.get(k))
        )
    return f"{name}: trained {trained!r}, now {now!r}"


def _plain(value: Any) -> Any:
    """Tuples as lists (JSON round trips), for comparing config values."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
